//! The project's random number generator.
//!
//! Every random choice in rpf (scene layouts, episode sampling, actuation
//! noise, shuffling, weight initialisation seeds) comes from a [`Stream`]:
//! xoshiro256** (Blackman and Vigna, 2018) whose 256-bit state is the blake3
//! extendable output of a domain-separated key. The algorithm and the
//! distribution helpers below are implemented here, not taken from a crate,
//! so that their output cannot change when a dependency is upgraded: a seed
//! frozen in a manifest replays the same numbers in every version of rpf.
//! Transcendental functions come from `libm` (a pure-Rust port of musl's
//! libm), so results are also identical across platforms and C libraries.

use serde::{Deserialize, Serialize};

/// A seeded stream of random numbers (xoshiro256**).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Stream {
    s: [u64; 4],
}

impl Stream {
    /// A stream from raw state words (not all zero; zero state is replaced
    /// by a fixed non-zero constant).
    pub fn from_state(s: [u64; 4]) -> Self {
        if s == [0; 4] {
            return Self {
                s: [
                    0x9E37_79B9_7F4A_7C15,
                    0xBF58_476D_1CE4_E5B9,
                    0x94D0_49BB_1331_11EB,
                    1,
                ],
            };
        }
        Self { s }
    }

    /// The raw state, e.g. to checkpoint a stream and resume it later.
    pub fn state(&self) -> [u64; 4] {
        self.s
    }

    /// A stream derived from a label and a list of integers (a root seed,
    /// an episode index, ...). Different labels or parts give independent
    /// streams.
    pub fn derive(label: &str, parts: &[u64]) -> Self {
        let mut h = blake3::Hasher::new_derive_key("rpf rng stream v1");
        h.update(&(label.len() as u64).to_le_bytes());
        h.update(label.as_bytes());
        for p in parts {
            h.update(&p.to_le_bytes());
        }
        let mut bytes = [0u8; 32];
        h.finalize_xof().fill(&mut bytes);
        let mut s = [0u64; 4];
        for (i, w) in s.iter_mut().enumerate() {
            let mut b = [0u8; 8];
            b.copy_from_slice(&bytes[i * 8..i * 8 + 8]);
            *w = u64::from_le_bytes(b);
        }
        Self::from_state(s)
    }

    /// A child stream, independent of this one and of other children with
    /// other labels or parts; does not advance `self`.
    pub fn child(&self, label: &str, parts: &[u64]) -> Self {
        let mut all = Vec::with_capacity(parts.len() + 4);
        all.extend_from_slice(&self.s);
        all.extend_from_slice(parts);
        Self::derive(label, &all)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform integer in [0, n) without modulo bias; `n` must be > 0.
    pub fn below(&mut self, n: u64) -> u64 {
        assert!(n > 0, "Stream::below(0)");
        // Lemire's multiply-and-reject method.
        loop {
            let x = self.next_u64();
            let m = u128::from(x) * u128::from(n);
            let low = m as u64;
            if low >= n.wrapping_neg() % n {
                return (m >> 64) as u64;
            }
        }
    }

    /// Uniform index into a slice of length `n` (> 0).
    pub fn index(&mut self, n: usize) -> usize {
        self.below(n as u64) as usize
    }

    /// Uniform integer in [lo, hi] inclusive.
    pub fn int_in(&mut self, lo: i64, hi: i64) -> i64 {
        assert!(hi >= lo, "Stream::int_in: empty range");
        lo + self.below((hi - lo) as u64 + 1) as i64
    }

    /// True with probability `p`.
    pub fn bernoulli(&mut self, p: f64) -> bool {
        self.uniform() < p
    }

    /// Standard normal by the Box-Muller transform (one variate per call).
    pub fn normal(&mut self) -> f64 {
        // 1 - u is in (0, 1], so the logarithm is finite.
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(2.0 * std::f64::consts::PI * u2)
    }

    /// Normal of mean `mu` and standard deviation `sigma` truncated to the
    /// open interval (mu - d, mu + d). `d == 0` returns `mu` exactly and
    /// draws nothing.
    ///
    /// Sampling is exact rejection from a uniform proposal on the interval,
    /// accepted with probability exp(-(x - mu)^2 / (2 sigma^2)); for the
    /// truncation widths used by the noise model (d <= 4 sigma) at least a
    /// third of proposals are accepted.
    pub fn trunc_normal(&mut self, mu: f64, sigma: f64, d: f64) -> f64 {
        if d <= 0.0 {
            return mu;
        }
        loop {
            let x = (2.0 * self.uniform() - 1.0) * d;
            if x <= -d || x >= d {
                continue;
            }
            let z = x / sigma;
            if self.uniform() < libm::exp(-0.5 * z * z) {
                return mu + x;
            }
        }
    }

    /// Fisher-Yates shuffle.
    pub fn shuffle<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            let j = self.index(i + 1);
            items.swap(i, j);
        }
    }

    /// A uniformly chosen element (None for an empty slice).
    pub fn choose<'a, T>(&mut self, items: &'a [T]) -> Option<&'a T> {
        if items.is_empty() {
            None
        } else {
            Some(&items[self.index(items.len())])
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xoshiro256starstar_reference_vector() {
        // Reference output of xoshiro256** from state [1, 2, 3, 4].
        let mut s = Stream::from_state([1, 2, 3, 4]);
        let got: Vec<u64> = (0..4).map(|_| s.next_u64()).collect();
        assert_eq!(got, vec![11520, 0, 1509978240, 1215971899390074240]);
    }

    #[test]
    fn derive_is_stable_and_separated() {
        let a: Vec<u64> = {
            let mut s = Stream::derive("episode", &[7, 3]);
            (0..3).map(|_| s.next_u64()).collect()
        };
        let b: Vec<u64> = {
            let mut s = Stream::derive("episode", &[7, 3]);
            (0..3).map(|_| s.next_u64()).collect()
        };
        let c: Vec<u64> = {
            let mut s = Stream::derive("episode", &[7, 4]);
            (0..3).map(|_| s.next_u64()).collect()
        };
        let d: Vec<u64> = {
            let mut s = Stream::derive("noise", &[7, 3]);
            (0..3).map(|_| s.next_u64()).collect()
        };
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }

    #[test]
    fn below_is_unbiased_enough() {
        let mut s = Stream::derive("test below", &[]);
        let mut counts = [0u32; 6];
        for _ in 0..60_000 {
            counts[s.below(6) as usize] += 1;
        }
        for c in counts {
            assert!((9_500..10_500).contains(&c), "{counts:?}");
        }
    }

    #[test]
    fn normal_moments() {
        let mut s = Stream::derive("test normal", &[]);
        let n = 100_000;
        let xs: Vec<f64> = (0..n).map(|_| s.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.02, "{mean}");
        assert!((var - 1.0).abs() < 0.02, "{var}");
    }

    #[test]
    fn trunc_normal_bounds_and_zero_width() {
        let mut s = Stream::derive("test trunc", &[]);
        for _ in 0..10_000 {
            let x = s.trunc_normal(0.4, 0.05, 0.08);
            assert!(x > 0.32 && x < 0.48);
        }
        let before = s.clone();
        assert_eq!(s.trunc_normal(0.4, 0.05, 0.0), 0.4);
        assert_eq!(s, before, "zero width must not draw");
    }

    #[test]
    fn state_round_trip() {
        let mut s = Stream::derive("x", &[1]);
        s.next_u64();
        let mut t = Stream::from_state(s.state());
        assert_eq!(s.next_u64(), t.next_u64());
    }
}
