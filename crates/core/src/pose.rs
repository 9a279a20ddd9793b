//! Planar poses.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

/// A robot pose on the floor: position in metres, heading in radians
/// counter-clockwise from +x. Serialised as `[x, y, theta]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(from = "[f64; 3]", into = "[f64; 3]")]
pub struct Pose {
    /// x in metres.
    pub x: f64,
    /// y in metres.
    pub y: f64,
    /// Heading in radians, counter-clockwise from +x.
    pub theta: f64,
}

impl From<[f64; 3]> for Pose {
    fn from(v: [f64; 3]) -> Self {
        Self::new(v[0], v[1], v[2])
    }
}

impl From<Pose> for [f64; 3] {
    fn from(p: Pose) -> Self {
        [p.x, p.y, p.theta]
    }
}

impl Pose {
    /// A new pose.
    pub const fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta }
    }

    /// This pose expressed in the frame of `origin` (heading wrapped to
    /// (-pi, pi]).
    pub fn relative_to(&self, origin: &Pose) -> Pose {
        let dx = self.x - origin.x;
        let dy = self.y - origin.y;
        let (s, c) = origin.theta.sin_cos();
        Pose::new(
            c * dx + s * dy,
            -s * dx + c * dy,
            wrap_angle(self.theta - origin.theta),
        )
    }

    /// Compose: `local` given in this pose's frame, returned in the world.
    pub fn compose(&self, local: &Pose) -> Pose {
        let (s, c) = self.theta.sin_cos();
        Pose::new(
            self.x + c * local.x - s * local.y,
            self.y + s * local.x + c * local.y,
            wrap_angle(self.theta + local.theta),
        )
    }

    /// Euclidean distance between positions.
    pub fn distance(&self, other: &Pose) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

/// Wrap an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let mut r = a % (2.0 * PI);
    if r <= -PI {
        r += 2.0 * PI;
    } else if r > PI {
        r -= 2.0 * PI;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_is_in_range() {
        for i in -100..100 {
            let a = wrap_angle(f64::from(i) * 0.37);
            assert!(a > -PI && a <= PI, "{a}");
        }
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
    }

    #[test]
    fn relative_and_compose_invert() {
        let o = Pose::new(1.0, -2.0, 0.7);
        let p = Pose::new(3.0, 0.5, -2.9);
        let r = p.relative_to(&o);
        let back = o.compose(&r);
        assert!((back.x - p.x).abs() < 1e-12);
        assert!((back.y - p.y).abs() < 1e-12);
        assert!(wrap_angle(back.theta - p.theta).abs() < 1e-12);
    }

    #[test]
    fn serde_as_array() {
        let p = Pose::new(1.5, 2.0, 0.25);
        assert_eq!(serde_json::to_string(&p).unwrap(), "[1.5,2.0,0.25]");
        let q: Pose = serde_json::from_str("[1.5,2.0,0.25]").unwrap();
        assert_eq!(p, q);
    }
}
