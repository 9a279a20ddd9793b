//! The size of the robot's images, the one type every crate uses for it.
//!
//! Persistent formats keep their own field names (a camera's `width` and
//! `height`, a model config's `image_width` and `image_height`, a shard
//! row's `width` and `height`) so that committed files stay readable; code
//! passes and compares sizes only as [`ImageSize`], through
//! [`ImageSize::expect`].

use std::fmt;

use serde::{Deserialize, Serialize};

/// Width and height of an RGB image in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ImageSize {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

/// Two image sizes that should agree do not.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{what} takes {expected} images but was given {found}")]
pub struct SizeMismatch {
    /// What imposes the expected size (e.g. "the model", "the memory").
    pub what: &'static str,
    /// The size it takes.
    pub expected: ImageSize,
    /// The size it was given.
    pub found: ImageSize,
}

impl ImageSize {
    /// A `width` x `height` image.
    pub const fn new(width: u32, height: u32) -> Self {
        Self { width, height }
    }

    /// A square image.
    pub const fn square(side: u32) -> Self {
        Self::new(side, side)
    }

    /// Pixels in one image.
    pub const fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Bytes of one RGB u8 image (`H x W x 3`).
    pub const fn rgb_len(&self) -> usize {
        self.pixels() * 3
    }

    /// Width as `usize`.
    pub const fn w(&self) -> usize {
        self.width as usize
    }

    /// Height as `usize`.
    pub const fn h(&self) -> usize {
        self.height as usize
    }

    /// `Ok` if `found` equals this size, which `what` imposes.
    pub fn expect(self, what: &'static str, found: ImageSize) -> Result<(), SizeMismatch> {
        if self == found {
            Ok(())
        } else {
            Err(SizeMismatch {
                what,
                expected: self,
                found,
            })
        }
    }
}

impl fmt::Display for ImageSize {
    /// `WxH`, e.g. `64x64`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}x{}", self.width, self.height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_compare_and_name_both_sides() {
        let a = ImageSize::new(64, 32);
        assert_eq!(a.rgb_len(), 64 * 32 * 3);
        assert_eq!(a.to_string(), "64x32");
        assert!(a.expect("the model", ImageSize::new(64, 32)).is_ok());
        let e = a.expect("the model", ImageSize::new(32, 64)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "the model takes 64x32 images but was given 32x64"
        );
    }
}
