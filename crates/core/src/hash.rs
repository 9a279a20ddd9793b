//! blake3 content hashes.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A blake3 hash of some content, shown and serialised as 64 lowercase hex
/// digits.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ContentHash(pub [u8; 32]);

/// Errors from parsing or computing content hashes.
#[derive(Debug, thiserror::Error)]
pub enum HashError {
    /// The text is not 64 hex digits.
    #[error("invalid content hash {0:?}: expected 64 hex digits")]
    Invalid(String),
    /// A value could not be serialised canonically.
    #[error("cannot serialise value for hashing: {0}")]
    Serialise(#[from] serde_json::Error),
}

impl ContentHash {
    /// Hash of a byte string.
    pub fn of_bytes(bytes: &[u8]) -> Self {
        Self(*blake3::hash(bytes).as_bytes())
    }

    /// 64-digit lowercase hex form.
    pub fn to_hex(&self) -> String {
        let mut s = String::with_capacity(64);
        for b in self.0 {
            s.push(char::from_digit(u32::from(b >> 4), 16).unwrap_or('0'));
            s.push(char::from_digit(u32::from(b & 15), 16).unwrap_or('0'));
        }
        s
    }

    /// First `n` hex digits, for short display names.
    pub fn short(&self, n: usize) -> String {
        let mut s = self.to_hex();
        s.truncate(n.min(64));
        s
    }

    /// A number in [0, 1) read from the first 8 bytes (53 bits of mantissa).
    pub fn unit_f64(&self) -> f64 {
        let mut b = [0u8; 8];
        b.copy_from_slice(&self.0[..8]);
        (u64::from_le_bytes(b) >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

impl fmt::Display for ContentHash {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.to_hex())
    }
}

impl fmt::Debug for ContentHash {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "ContentHash({})", self.short(16))
    }
}

impl FromStr for ContentHash {
    type Err = HashError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bytes = s.as_bytes();
        if bytes.len() != 64 {
            return Err(HashError::Invalid(s.to_string()));
        }
        let mut out = [0u8; 32];
        for (i, pair) in bytes.chunks(2).enumerate() {
            let hi = (pair[0] as char).to_digit(16);
            let lo = (pair[1] as char).to_digit(16);
            match (hi, lo) {
                (Some(h), Some(l)) => out[i] = (h * 16 + l) as u8,
                _ => return Err(HashError::Invalid(s.to_string())),
            }
        }
        Ok(Self(out))
    }
}

impl Serialize for ContentHash {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(&self.to_hex())
    }
}

impl<'de> Deserialize<'de> for ContentHash {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let s = String::deserialize(deserializer)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// blake3 of the canonical serialisation of `value` under a domain label.
///
/// The canonical form is compact JSON of the value as serde writes it: struct
/// fields in declaration order, maps in their iteration order (use `BTreeMap`
/// so that it is sorted), floats in Rust's shortest round-trip form. The
/// domain label (e.g. `"rpf shard key v1"`) keeps keys of different kinds of
/// object apart even when their contents coincide.
pub fn canonical_hash<T: Serialize + ?Sized>(
    domain: &str,
    value: &T,
) -> Result<ContentHash, HashError> {
    let json = serde_json::to_vec(value)?;
    let mut h = blake3::Hasher::new_derive_key(domain);
    h.update(&json);
    Ok(ContentHash(*h.finalize().as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_round_trip() {
        let h = ContentHash::of_bytes(b"abc");
        // Published blake3 test value for "abc".
        assert_eq!(
            h.to_hex(),
            "6437b3ac38465133ffb63b75273a8db548c558465d79db03fd359c6cd5bd9d85"
        );
        let back: ContentHash = h.to_hex().parse().unwrap();
        assert_eq!(back, h);
        assert!("zz".parse::<ContentHash>().is_err());
        assert!("g".repeat(64).parse::<ContentHash>().is_err());
    }

    #[test]
    fn canonical_hash_depends_on_domain_and_value() {
        let a = canonical_hash("rpf test a", &(1u32, "x")).unwrap();
        let b = canonical_hash("rpf test b", &(1u32, "x")).unwrap();
        let c = canonical_hash("rpf test a", &(2u32, "x")).unwrap();
        assert_ne!(a, b);
        assert_ne!(a, c);
        assert_eq!(a, canonical_hash("rpf test a", &(1u32, "x")).unwrap());
    }

    #[test]
    fn unit_f64_in_range() {
        for i in 0..1000u32 {
            let u = ContentHash::of_bytes(&i.to_le_bytes()).unit_f64();
            assert!((0.0..1.0).contains(&u));
        }
    }
}
