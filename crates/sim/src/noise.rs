//! Actuation noise (docs/DESIGN.md section 3).
//!
//! N_t(mu, sigma, d) is a normal of mean mu and standard deviation sigma
//! truncated to the open interval (mu - d, mu + d). With noise factor n:
//!
//! - rotate left / right: turn by N_t(+30 deg / -30 deg, 57.3 deg, n * 30 deg);
//! - forward: turn by N_t(0, 57.3 deg, n * 30 deg), then translate by
//!   N_t(0.40 m, 0.05 m, n * 0.40 m) along the new heading;
//! - stay: nothing moves and nothing is drawn.
//!
//! n = 0 is exactly noise-free: [`rpf_core::Stream::trunc_normal`] returns
//! its mean without drawing when the width is 0.
//!
//! **Random numbers.** Step `t` of an episode draws from its own stream,
//! [`actuation_stream`]`(noise_seed, t)` = `Stream::derive("rpf-sim actuation
//! v1", [noise_seed, t])`: xoshiro256** seeded through blake3, implemented in
//! `rpf-core` and frozen, so a noise seed replays the same motion in every
//! version. Because each step has its own stream, the noise of step t does
//! not depend on which actions were taken before it: two policies run on the
//! same episode meet the same noise at the same step whenever they choose
//! the same kind of action.
//!
//! **Draw order within a step** (fixed): a rotation draws its turn; a
//! forward draws its turn first and its translation second, both before the
//! collision check (so a collision does not shift later draws); stay draws
//! nothing.

use rpf_core::Stream;

use crate::action::{Action, STEP, TURN};
use crate::error::SimError;

/// Standard deviation of every turn: 57.3 degrees, in radians.
pub const TURN_SIGMA: f64 = 57.3 * std::f64::consts::PI / 180.0;

/// Standard deviation of the forward translation in metres.
pub const STEP_SIGMA: f64 = 0.05;

/// The noise factor of the base setting.
pub const DEFAULT_NOISE: f64 = 0.2;

/// Label of the per-step actuation streams.
pub const ACTUATION_STREAM: &str = "rpf-sim actuation v1";

/// The motion an action actually produces: a turn (radians, counter-
/// clockwise) followed, for forward, by a translation (metres) along the
/// new heading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Actuation {
    /// Turn in radians, applied first.
    pub turn: f64,
    /// Translation in metres along the heading after the turn.
    pub translation: f64,
}

impl Actuation {
    /// The noise-free motion of an action.
    pub fn nominal(action: Action) -> Actuation {
        match action {
            Action::Stay => Actuation {
                turn: 0.0,
                translation: 0.0,
            },
            Action::Left => Actuation {
                turn: TURN,
                translation: 0.0,
            },
            Action::Right => Actuation {
                turn: -TURN,
                translation: 0.0,
            },
            Action::Forward => Actuation {
                turn: 0.0,
                translation: STEP,
            },
        }
    }
}

/// The actuation noise model with factor `n` (0 = noise-free).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseModel {
    n: f64,
}

impl NoiseModel {
    /// A noise model; `n` must be finite and in [0, 1) so that a forward
    /// move always translates by a positive amount.
    pub fn new(n: f64) -> Result<NoiseModel, SimError> {
        if n.is_finite() && (0.0..1.0).contains(&n) {
            Ok(NoiseModel { n })
        } else {
            Err(SimError::BadNoise { n })
        }
    }

    /// No noise at all.
    pub const NONE: NoiseModel = NoiseModel { n: 0.0 };

    /// The noise factor.
    pub fn factor(&self) -> f64 {
        self.n
    }

    /// Half-width of the turn distribution (radians): n * 30 deg.
    pub fn turn_width(&self) -> f64 {
        self.n * TURN
    }

    /// Half-width of the translation distribution (m): n * 0.40 m.
    pub fn step_width(&self) -> f64 {
        self.n * STEP
    }

    /// Draw the motion of `action` from `rng` in the documented order.
    pub fn sample(&self, action: Action, rng: &mut Stream) -> Actuation {
        match action {
            Action::Stay => Actuation::nominal(Action::Stay),
            Action::Left => Actuation {
                turn: rng.trunc_normal(TURN, TURN_SIGMA, self.turn_width()),
                translation: 0.0,
            },
            Action::Right => Actuation {
                turn: rng.trunc_normal(-TURN, TURN_SIGMA, self.turn_width()),
                translation: 0.0,
            },
            Action::Forward => {
                let turn = rng.trunc_normal(0.0, TURN_SIGMA, self.turn_width());
                let translation = rng.trunc_normal(STEP, STEP_SIGMA, self.step_width());
                Actuation { turn, translation }
            }
        }
    }
}

/// The stream that step `t` of an episode with this noise seed draws from.
pub fn actuation_stream(noise_seed: u64, t: u64) -> Stream {
    Stream::derive(ACTUATION_STREAM, &[noise_seed, t])
}

/// Standard deviation of N_t(mu, sigma, d), a normal truncated
/// symmetrically to (mu - d, mu + d):
/// sigma * sqrt(1 - 2 a phi(a) / (2 Phi(a) - 1)) with a = d / sigma.
/// 0 when d = 0.
pub fn trunc_normal_std(sigma: f64, d: f64) -> f64 {
    if d <= 0.0 {
        return 0.0;
    }
    let a = d / sigma;
    let phi = libm::exp(-0.5 * a * a) / (2.0 * std::f64::consts::PI).sqrt();
    let mass = libm::erf(a / std::f64::consts::SQRT_2); // 2 Phi(a) - 1
    sigma * (1.0 - 2.0 * a * phi / mass).max(0.0).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_factors_are_refused() {
        assert!(NoiseModel::new(-0.1).is_err());
        assert!(NoiseModel::new(1.0).is_err());
        assert!(NoiseModel::new(f64::NAN).is_err());
        assert!(NoiseModel::new(0.5).is_ok());
    }

    #[test]
    fn trunc_std_limits() {
        // Very wide truncation: the plain normal's sigma.
        assert!((trunc_normal_std(1.0, 50.0) - 1.0).abs() < 1e-12);
        // Very narrow truncation: close to a uniform's d / sqrt(3).
        let d = 1e-3;
        assert!((trunc_normal_std(1.0, d) - d / 3f64.sqrt()).abs() < 1e-9);
        assert_eq!(trunc_normal_std(1.0, 0.0), 0.0);
    }

    #[test]
    fn streams_are_per_step() {
        let mut a = actuation_stream(5, 0);
        let mut b = actuation_stream(5, 1);
        assert_ne!(a.next_u64(), b.next_u64());
        let mut c = actuation_stream(5, 0);
        assert_eq!(actuation_stream(5, 0).next_u64(), c.next_u64());
    }
}
