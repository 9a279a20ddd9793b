//! Model configuration and the comparison variants.

use std::fmt;
use std::str::FromStr;

use rpf_core::ImageSize;
use serde::{Deserialize, Serialize};

use crate::ModelError;

/// Which network to build: the full RPF policy or one of the paper's
/// comparisons (section 4, "Ablations and Comparisons to Other Learning
/// Methods", and the "no visual memory" baseline of table 1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    /// The full model: memory tuples (action, pose, phi(I_j)), attention
    /// read-out around a learned pointer, GRU controller.
    #[default]
    Rpf,
    /// Memory tuples hold only the action and the pose (phi(I_j) dropped);
    /// the rest of the architecture is kept. No reference image is encoded.
    NoVisualMemory,
    /// pi is a feed-forward network of (mu_t, phi(O_t)) with no state; the
    /// pointer still moves by the learned increment.
    NoRecurrence,
    /// The pointer moves by exactly one memory step per time step
    /// (sigma = 1); the increment output is ignored.
    ConstantIncrement,
    /// A plain GRU without the sequential memory: a recurrent encoder reads
    /// the memory tuples first, and its final state is fed to the policy GRU
    /// at every step in place of mu_t. No pointer.
    PlainGru,
    /// Trained nearest neighbour: the actions of the reference steps are
    /// voted by a learned similarity between phi(O_t) and the reference
    /// features. No recurrence, no pointer.
    NearestNeighbour,
}

impl Variant {
    /// All variants, in a fixed order.
    pub const ALL: [Variant; 6] = [
        Variant::Rpf,
        Variant::NoVisualMemory,
        Variant::NoRecurrence,
        Variant::ConstantIncrement,
        Variant::PlainGru,
        Variant::NearestNeighbour,
    ];

    /// The kebab-case name used in configs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Rpf => "rpf",
            Variant::NoVisualMemory => "no-visual-memory",
            Variant::NoRecurrence => "no-recurrence",
            Variant::ConstantIncrement => "constant-increment",
            Variant::PlainGru => "plain-gru",
            Variant::NearestNeighbour => "nearest-neighbour",
        }
    }

    /// Whether reference images are encoded into the memory (and homing
    /// features synthesised).
    pub fn uses_visual_memory(self) -> bool {
        !matches!(self, Variant::NoVisualMemory)
    }

    /// Whether the model reads its memory through the moving pointer eta.
    pub fn uses_pointer(self) -> bool {
        matches!(
            self,
            Variant::Rpf
                | Variant::NoVisualMemory
                | Variant::NoRecurrence
                | Variant::ConstantIncrement
        )
    }

    /// Whether the policy has a recurrent state h.
    pub fn is_recurrent(self) -> bool {
        matches!(
            self,
            Variant::Rpf | Variant::NoVisualMemory | Variant::ConstantIncrement | Variant::PlainGru
        )
    }

    /// Whether the pointer increment is learned (1 + tanh(b)) rather than 1.
    pub fn learns_increment(self) -> bool {
        matches!(
            self,
            Variant::Rpf | Variant::NoVisualMemory | Variant::NoRecurrence
        )
    }
}

impl fmt::Display for Variant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Variant {
    type Err = ModelError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Variant::ALL
            .into_iter()
            .find(|v| v.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Variant::ALL.iter().map(|v| v.name()).collect();
                ModelError::UnknownVariant(s.to_string(), names.join(", "))
            })
    }
}

/// Everything that determines a model's architecture and initial weights.
///
/// Two presets: [`ModelConfig::default`] (small widths, trains on two CPU
/// cores) and [`ModelConfig::paper`] (the paper's 32-64-128-256-512).
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// Which network to build (default `rpf`).
    #[serde(default)]
    pub variant: Variant,
    /// Output channels of phi's 3x3 convolutions, each followed by a 2x2
    /// max-pool. The image height and width must be divisible by
    /// 2^len(conv_widths).
    pub conv_widths: Vec<usize>,
    /// Image height in pixels (observations and reference images).
    pub image_height: usize,
    /// Image width in pixels.
    pub image_width: usize,
    /// Width of phi's first fully connected layer.
    pub fc_hidden: usize,
    /// Output width of phi (the image feature), and of synthesised features.
    pub feature_dim: usize,
    /// Output width of psi (the memory read-out mu_t).
    pub memory_dim: usize,
    /// Hidden width of the two-layer MLPs psi and Omega, and of the
    /// feed-forward policy of the no-recurrence variant.
    pub mlp_hidden: usize,
    /// State size of the policy GRU.
    pub gru_hidden: usize,
    /// Seed of the initial weights (default 0; a train config's `[model]`
    /// leaves it out: the run's root seed seeds the model).
    #[serde(default)]
    pub seed: u64,
    /// Keep the pointer eta within the memory: after each step eta is at
    /// most the last valid memory index J - 1, so the read-out never fades
    /// out past the end of the memory. Off by default, and left out of the
    /// serialised config when off, so that models and configs made before
    /// the option keep their bytes and hashes.
    #[serde(default, skip_serializing_if = "is_false")]
    pub clamp_pointer: bool,
    /// Feed the controller what it just did: the previous executed action
    /// (one-hot, zero at the first step) and whether the view stayed the
    /// same since the last observation (a blocked forward move or a stay),
    /// computed from the policy's own images. One more input projection
    /// (`policy.feedback`); off by default and left out of the serialised
    /// config when off, like `clamp_pointer`.
    #[serde(default, skip_serializing_if = "is_false")]
    pub previous_action: bool,
    /// Localise the pointer by the view (not in the paper): at each step the
    /// pointer is the expected memory index under softmax_j(s(phi(O_t),
    /// phi(M_j)) - lambda |j - c_t|), a learned match between the
    /// observation and each memory entry plus a prior around the predicted
    /// position c_t (the last pointer plus the learned increment), and the
    /// read-out uses those weights. The pointer then waits where the view
    /// says the robot is instead of dead-reckoning one step per action.
    /// Needs a pointer variant with visual memory; off by default and left
    /// out of the serialised config when off, like `clamp_pointer`.
    #[serde(default, skip_serializing_if = "is_false")]
    pub localize: bool,
    /// The frame of the memory entries' poses that psi reads (not in the
    /// paper): `start` (the default, left out of the serialised config)
    /// gives each entry's pose relative to the walked start, so these inputs
    /// grow with the path's length; `step` gives each entry's pose relative
    /// to the entry before it (the first entry: the identity), so they are
    /// the same for a path however long, and however it is placed. The
    /// homing synthesis reads pairwise relative poses either way.
    #[serde(default, skip_serializing_if = "MemoryPoses::is_start")]
    pub memory_poses: MemoryPoses,
}

/// The frame of the memory poses psi reads ([`ModelConfig::memory_poses`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MemoryPoses {
    /// Relative to the walked start.
    #[default]
    Start,
    /// Relative to the entry before.
    Step,
}

impl MemoryPoses {
    fn is_start(&self) -> bool {
        *self == MemoryPoses::Start
    }
}

fn is_false(b: &bool) -> bool {
    !*b
}

impl Default for ModelConfig {
    /// The default preset: conv widths 16-32-64-128-128 at 64x64, chosen so
    /// that a training run on two CPU cores is practical (see BENCHMARKS.md).
    fn default() -> Self {
        Self {
            variant: Variant::Rpf,
            conv_widths: vec![16, 32, 64, 128, 128],
            image_height: 64,
            image_width: 64,
            fc_hidden: 256,
            feature_dim: 64,
            memory_dim: 64,
            mlp_hidden: 128,
            gru_hidden: 128,
            seed: 0,
            clamp_pointer: false,
            previous_action: false,
            localize: false,
            memory_poses: MemoryPoses::Start,
        }
    }
}

impl ModelConfig {
    /// The paper's widths (32-64-128-256-512) at the default resolution.
    pub fn paper() -> Self {
        Self {
            conv_widths: vec![32, 64, 128, 256, 512],
            fc_hidden: 512,
            ..Self::default()
        }
    }

    /// The same config with another variant.
    pub fn with_variant(mut self, variant: Variant) -> Self {
        self.variant = variant;
        self
    }

    /// The same config with another seed.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// The size of the images the model takes (sides beyond `u32` saturate,
    /// which no image has).
    pub fn image_size(&self) -> ImageSize {
        let side = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
        ImageSize::new(side(self.image_width), side(self.image_height))
    }

    /// Conv widths joined by dashes, e.g. `32-64-128-256-512`.
    pub fn widths_label(&self) -> String {
        let parts: Vec<String> = self.conv_widths.iter().map(|w| w.to_string()).collect();
        parts.join("-")
    }

    /// Spatial size (height, width) of phi's last feature map.
    pub fn final_map_size(&self) -> (usize, usize) {
        let f = 1usize << self.conv_widths.len();
        (self.image_height / f, self.image_width / f)
    }

    /// Check that the sizes fit together.
    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |m: String| Err(ModelError::Config(m));
        if self.conv_widths.is_empty() {
            return bad("conv_widths is empty".into());
        }
        if self.conv_widths.contains(&0) {
            return bad(format!("conv width 0 in {:?}", self.conv_widths));
        }
        if self.conv_widths.len() > 16 {
            return bad(format!(
                "{} conv layers is too many",
                self.conv_widths.len()
            ));
        }
        let f = 1usize << self.conv_widths.len();
        if self.image_height == 0
            || self.image_width == 0
            || !self.image_height.is_multiple_of(f)
            || !self.image_width.is_multiple_of(f)
        {
            return bad(format!(
                "image {}x{} is not divisible by 2^{} = {f} (one 2x2 pool per conv layer)",
                self.image_height,
                self.image_width,
                self.conv_widths.len()
            ));
        }
        for (name, v) in [
            ("fc_hidden", self.fc_hidden),
            ("feature_dim", self.feature_dim),
            ("memory_dim", self.memory_dim),
            ("mlp_hidden", self.mlp_hidden),
            ("gru_hidden", self.gru_hidden),
        ] {
            if v == 0 {
                return bad(format!("{name} is 0"));
            }
        }
        if self.previous_action && matches!(self.variant, Variant::NearestNeighbour) {
            return bad(
                "previous_action needs a controller; the nearest-neighbour variant has none".into(),
            );
        }
        if self.localize && !(self.variant.uses_pointer() && self.variant.uses_visual_memory()) {
            return bad(format!(
                "localize needs a pointer over visual memory; the {} variant has none",
                self.variant
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variant_names_round_trip() {
        for v in Variant::ALL {
            assert_eq!(v.name().parse::<Variant>().unwrap(), v);
            let json = serde_json::to_string(&v).unwrap();
            assert_eq!(json, format!("\"{}\"", v.name()));
        }
        assert!("gru".parse::<Variant>().is_err());
    }

    #[test]
    fn presets_validate() {
        ModelConfig::default().validate().unwrap();
        ModelConfig::paper().validate().unwrap();
        assert_eq!(ModelConfig::paper().widths_label(), "32-64-128-256-512");
        assert_eq!(ModelConfig::paper().final_map_size(), (2, 2));
        assert_eq!(ModelConfig::default().image_size(), ImageSize::square(64));
        let bad = ModelConfig {
            image_height: 48,
            ..ModelConfig::default()
        };
        assert!(bad.validate().is_err());
    }
}
