//! Host-side batches and their conversion to tensors.
//!
//! A batch is what the trainer fills from the Parquet shards (or what
//! evaluation builds from one demonstration): plain `Vec<u8>` / `Vec<f32>`
//! buffers with explicit dimensions, padded to the longest memory `J` and the
//! longest roll-out `T` of the batch.
//!
//! # Layout
//!
//! Images are RGB `u8`, row-major HWC (`[H, W, 3]`), concatenated.
//! Poses are `(x, y, theta)` in metres and radians.
//!
//! References (demonstrations) are stored once and shared by every roll-out
//! that uses them (`reference_index`): several DAgger or noise roll-outs of one
//! demonstration cost one pass of phi over its images.
//!
//! | field | shape | meaning |
//! | --- | --- | --- |
//! | `ref_images` | `[R, J, H, W, 3]` u8 | reference images I_1..I_J |
//! | `ref_poses` | `[R, J, 3]` f32 | pose of I_j relative to the reference start |
//! | `memory_mask` | `[R, J]` bool | true for real memory steps, false for padding |
//! | `reference_index` | `[B]` | which reference each episode uses |
//! | `path_actions` | `[B, J]` u8 | actions of the path to walk (0 stay, 1 left, 2 right, 3 forward) |
//! | `path_poses` | `[B, J, 3]` f32 | poses of the path to walk, relative to the walked start |
//! | `homing` | `[B]` bool | memory viewpoints differ from the path: synthesise features |
//! | `walk_start` | `[B, 3]` f32 | the walked start pose in the reference start frame |
//! | `observations` | `[B, T, H, W, 3]` u8 | observations O_1..O_T |
//! | `good_actions` | `[B, T]` u8 | bit `a` set iff action `a` is good at step t |
//! | `step_mask` | `[B, T]` bool | true for real steps, false for padding |
//!
//! For **following**, `path_actions`/`path_poses` are the reference's own
//! actions and poses, `homing` is false and `walk_start` is `(0, 0, 0)`.
//! For **homing**, the path to walk is the reverse one: `path_actions` are
//! the reversed reference actions with left and right swapped, `path_poses`
//! are the poses p~_j of the reversed path relative to the walked start (the
//! reference end turned by 180 degrees), and `walk_start` is that start
//! expressed in the reference start frame, so that the relative pose
//! delta(p_i, p~_j) between each reference image and each target step can be
//! computed. The memory's images stay the forward-walk views.
//!
//! A valid step whose good-action set is empty carries no training signal and
//! is left out of the loss and the accuracy.
//!
//! A **keyed** batch ([`EpisodeBatch::keyed`]) holds each image's content
//! key ([`image_key`], 32 bytes) in `ref_keys` / `observation_keys` instead
//! of its pixels (`ref_images` and `observations` stay empty): all a model
//! whose phi features come from a [`FeatureCache`] needs, and what a
//! frozen-phi run keeps of its shards in memory. Such a batch converts to
//! tensors only with the cache ([`crate::RpfModel::prepare_cached`]).

use burn::tensor::{Device, Int, Tensor, TensorData};
use rpf_core::Pose;

use crate::features::{FeatureCache, image_key};
use crate::{MemoryPoses, ModelConfig, ModelError};

/// Number of macro-actions: 0 stay, 1 rotate left, 2 rotate right, 3 forward.
pub const NUM_ACTIONS: usize = 4;

/// Positions enter the network in units of this many metres, so that the
/// pose features of a base-length path stay of order one.
pub const POSITION_SCALE_M: f32 = 4.0;

/// Features of a pose (or a relative pose): `(x / s, y / s, cos theta, sin theta)`
/// with s = [`POSITION_SCALE_M`].
pub fn pose_features(x: f32, y: f32, theta: f32) -> [f32; 4] {
    let (s, c) = theta.sin_cos();
    [x / POSITION_SCALE_M, y / POSITION_SCALE_M, c, s]
}

/// The content key of an image ([`image_key`] of its HWC bytes).
pub type ImageKey = [u8; 32];

/// One image of a batch: its pixels, or in a keyed batch its key.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ImageRef<'a> {
    Pixels(&'a [u8]),
    Key(&'a ImageKey),
}

/// The memory side of a batch: references and the paths to walk, without
/// observations. This is what the step-wise controller needs.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct MemoryBatch {
    /// Image height.
    pub height: usize,
    /// Image width.
    pub width: usize,
    /// Padded memory length J.
    pub memory_len: usize,
    /// Number of distinct references R.
    pub num_references: usize,
    /// `[R, J, H, W, 3]` reference images (empty in a keyed batch).
    pub ref_images: Vec<u8>,
    /// `[R, J]` content keys of the reference images, in a keyed batch
    /// (zero keys on padding); empty otherwise.
    pub ref_keys: Vec<ImageKey>,
    /// Whether the batch holds image keys instead of pixels.
    pub keyed: bool,
    /// `[R, J, 3]` reference poses relative to the reference start.
    pub ref_poses: Vec<f32>,
    /// `[R, J]` memory validity.
    pub memory_mask: Vec<bool>,
    /// Number of episodes B.
    pub num_episodes: usize,
    /// `[B]` index of each episode's reference.
    pub reference_index: Vec<usize>,
    /// `[B, J]` actions of the path to walk.
    pub path_actions: Vec<u8>,
    /// `[B, J, 3]` poses of the path to walk relative to the walked start.
    pub path_poses: Vec<f32>,
    /// `[B]` whether features are synthesised for the path (homing).
    pub homing: Vec<bool>,
    /// `[B, 3]` the walked start in the reference start frame.
    pub walk_start: Vec<f32>,
}

/// A training or evaluation batch: memory plus teacher-forced observations
/// and good-action labels.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct EpisodeBatch {
    /// References and paths.
    pub memory: MemoryBatch,
    /// Padded roll-out length T.
    pub steps: usize,
    /// `[B, T, H, W, 3]` observations (empty in a keyed batch).
    pub observations: Vec<u8>,
    /// `[B, T]` content keys of the observations in a keyed batch (zero
    /// keys on padding); empty otherwise.
    pub observation_keys: Vec<ImageKey>,
    /// `[B, T]` good-action bit masks.
    pub good_actions: Vec<u8>,
    /// `[B, T]` the action executed at each step (its code; 0 on padding):
    /// what a model with `previous_action` sees at the next step.
    pub actions: Vec<u8>,
    /// `[B, T]` step validity.
    pub step_mask: Vec<bool>,
}

/// Width of the controller's feedback input: the previous action one-hot
/// and the view-unchanged flag.
pub const FEEDBACK_DIM: usize = NUM_ACTIONS + 1;

/// The feedback input of one step: the one-hot of the action executed
/// before it (zeros at the first step) and 1 when the view is the same as
/// at the previous step (a blocked forward move or a stay).
pub fn feedback(previous: Option<u8>, unchanged: bool) -> [f32; FEEDBACK_DIM] {
    let mut v = [0.0; FEEDBACK_DIM];
    if let Some(a) = previous {
        v[usize::from(a).min(NUM_ACTIONS - 1)] = 1.0;
        v[NUM_ACTIONS] = f32::from(u8::from(unchanged));
    }
    v
}

/// The path an episode walks through its memory.
#[derive(Clone, Copy, Debug)]
pub struct PathSpec<'a> {
    /// Index of the reference (as returned by `push_reference`).
    pub reference: usize,
    /// Actions of the path to walk, one per memory step.
    pub actions: &'a [u8],
    /// Poses of the path to walk relative to the walked start, one per
    /// memory step.
    pub poses: &'a [[f32; 3]],
    /// For homing: the walked start in the reference start frame. `None`
    /// for following (the memory's viewpoints are the path's).
    pub homing_start: Option<[f32; 3]>,
}

fn err<T>(m: String) -> Result<T, ModelError> {
    Err(ModelError::Batch(m))
}

impl MemoryBatch {
    /// An empty batch of `height` x `width` images padded to `memory_len`.
    pub fn new(height: usize, width: usize, memory_len: usize) -> Self {
        Self {
            height,
            width,
            memory_len,
            ..Self::default()
        }
    }

    fn image_len(&self) -> usize {
        self.height * self.width * 3
    }

    /// A reference of `n` steps must have one and fit the memory length.
    fn check_reference_len(&self, n: usize) -> Result<(), ModelError> {
        if n == 0 || n > self.memory_len {
            return err(format!(
                "reference of {n} steps does not fit memory length {}",
                self.memory_len
            ));
        }
        Ok(())
    }

    /// Add a reference of `poses.len()` steps (at most `memory_len`);
    /// `images` holds as many HWC images. Returns its index.
    pub fn push_reference(
        &mut self,
        images: &[u8],
        poses: &[[f32; 3]],
    ) -> Result<usize, ModelError> {
        let n = poses.len();
        let il = self.image_len();
        self.check_reference_len(n)?;
        if images.len() != n * il {
            return err(format!(
                "reference of {n} steps has {} image bytes, expected {}",
                images.len(),
                n * il
            ));
        }
        if self.keyed {
            return err("a keyed batch takes image keys, not pixels".into());
        }
        let pad = self.memory_len - n;
        self.ref_images.extend_from_slice(images);
        self.ref_images.resize(self.ref_images.len() + pad * il, 0);
        Ok(self.push_reference_poses(poses))
    }

    /// [`Self::push_reference`] of a keyed batch: `keys` holds the content
    /// key of each of the reference's images.
    pub fn push_reference_keys(
        &mut self,
        keys: &[ImageKey],
        poses: &[[f32; 3]],
    ) -> Result<usize, ModelError> {
        let n = poses.len();
        self.check_reference_len(n)?;
        if keys.len() != n {
            return err(format!(
                "reference of {n} steps has {} image keys",
                keys.len()
            ));
        }
        if !self.keyed {
            return err("a batch of pixels takes images, not image keys".into());
        }
        self.ref_keys.extend_from_slice(keys);
        self.ref_keys
            .resize(self.ref_keys.len() + self.memory_len - n, [0; 32]);
        Ok(self.push_reference_poses(poses))
    }

    fn push_reference_poses(&mut self, poses: &[[f32; 3]]) -> usize {
        let n = poses.len();
        for p in poses {
            self.ref_poses.extend_from_slice(p);
        }
        self.ref_poses
            .resize(self.ref_poses.len() + (self.memory_len - n) * 3, 0.0);
        self.memory_mask.extend((0..self.memory_len).map(|j| j < n));
        self.num_references += 1;
        self.num_references - 1
    }

    /// Reference image `i` (of `[R * J]`).
    pub(crate) fn ref_image(&self, i: usize) -> ImageRef<'_> {
        if self.keyed {
            ImageRef::Key(&self.ref_keys[i])
        } else {
            let il = self.image_len();
            ImageRef::Pixels(&self.ref_images[i * il..(i + 1) * il])
        }
    }

    /// Add an episode walking `path` through one of the references.
    pub fn push_path(&mut self, path: PathSpec<'_>) -> Result<(), ModelError> {
        let j = self.memory_len;
        if path.reference >= self.num_references {
            return err(format!(
                "reference index {} out of range ({} references)",
                path.reference, self.num_references
            ));
        }
        let len = self.memory_mask[path.reference * j..(path.reference + 1) * j]
            .iter()
            .filter(|&&m| m)
            .count();
        if path.actions.len() != len || path.poses.len() != len {
            return err(format!(
                "path has {} actions and {} poses but its reference has {len} steps",
                path.actions.len(),
                path.poses.len()
            ));
        }
        if let Some(a) = path
            .actions
            .iter()
            .find(|&&a| usize::from(a) >= NUM_ACTIONS)
        {
            return err(format!("action {a} out of range"));
        }
        self.reference_index.push(path.reference);
        self.path_actions.extend_from_slice(path.actions);
        self.path_actions
            .resize(self.path_actions.len() + j - len, 0);
        for p in path.poses {
            self.path_poses.extend_from_slice(p);
        }
        self.path_poses
            .resize(self.path_poses.len() + (j - len) * 3, 0.0);
        self.homing.push(path.homing_start.is_some());
        self.walk_start
            .extend_from_slice(&path.homing_start.unwrap_or([0.0; 3]));
        self.num_episodes += 1;
        Ok(())
    }

    /// Check every buffer against the declared dimensions and every value
    /// against its range.
    pub fn validate(&self) -> Result<(), ModelError> {
        let (r, b, j) = (self.num_references, self.num_episodes, self.memory_len);
        if self.height == 0 || self.width == 0 || j == 0 {
            return err(format!(
                "empty dimensions: {}x{} images, memory length {j}",
                self.height, self.width
            ));
        }
        let (pixels, keys) = if self.keyed {
            (0, r * j)
        } else {
            (r * j * self.image_len(), 0)
        };
        let checks = [
            ("ref_images", self.ref_images.len(), pixels),
            ("ref_keys", self.ref_keys.len(), keys),
            ("ref_poses", self.ref_poses.len(), r * j * 3),
            ("memory_mask", self.memory_mask.len(), r * j),
            ("reference_index", self.reference_index.len(), b),
            ("path_actions", self.path_actions.len(), b * j),
            ("path_poses", self.path_poses.len(), b * j * 3),
            ("homing", self.homing.len(), b),
            ("walk_start", self.walk_start.len(), b * 3),
        ];
        for (name, got, want) in checks {
            if got != want {
                return err(format!("{name} has {got} values, expected {want}"));
            }
        }
        if let Some(i) = self.reference_index.iter().find(|&&i| i >= r) {
            return err(format!("reference index {i} out of range ({r} references)"));
        }
        if let Some(a) = self
            .path_actions
            .iter()
            .find(|&&a| usize::from(a) >= NUM_ACTIONS)
        {
            return err(format!("action {a} out of range"));
        }
        if self
            .ref_poses
            .iter()
            .chain(&self.path_poses)
            .chain(&self.walk_start)
            .any(|v| !v.is_finite())
        {
            return err("non-finite pose".into());
        }
        Ok(())
    }

    /// Number of valid memory steps of each episode's reference.
    pub fn memory_lengths(&self) -> Vec<usize> {
        let j = self.memory_len;
        self.reference_index
            .iter()
            .map(|&r| {
                self.memory_mask[r * j..(r + 1) * j]
                    .iter()
                    .filter(|&&m| m)
                    .count()
            })
            .collect()
    }
}

impl EpisodeBatch {
    /// An empty batch of `height` x `width` images padded to `memory_len`
    /// memory steps and `steps` roll-out steps.
    pub fn new(height: usize, width: usize, memory_len: usize, steps: usize) -> Self {
        Self {
            memory: MemoryBatch::new(height, width, memory_len),
            steps,
            ..Self::default()
        }
    }

    /// [`Self::new`] holding image keys instead of pixels (see the module
    /// documentation).
    pub fn keyed(height: usize, width: usize, memory_len: usize, steps: usize) -> Self {
        let mut b = Self::new(height, width, memory_len, steps);
        b.memory.keyed = true;
        b
    }

    /// Add a reference; see [`MemoryBatch::push_reference`].
    pub fn push_reference(
        &mut self,
        images: &[u8],
        poses: &[[f32; 3]],
    ) -> Result<usize, ModelError> {
        self.memory.push_reference(images, poses)
    }

    /// Add a reference by its images' keys; see
    /// [`MemoryBatch::push_reference_keys`].
    pub fn push_reference_keys(
        &mut self,
        keys: &[ImageKey],
        poses: &[[f32; 3]],
    ) -> Result<usize, ModelError> {
        self.memory.push_reference_keys(keys, poses)
    }

    /// Observation `i` (of `[B * T]`).
    pub(crate) fn observation(&self, i: usize) -> ImageRef<'_> {
        if self.memory.keyed {
            ImageRef::Key(&self.observation_keys[i])
        } else {
            let il = self.memory.image_len();
            ImageRef::Pixels(&self.observations[i * il..(i + 1) * il])
        }
    }

    /// Add an episode: its path through a reference, its `n <= steps`
    /// observations (HWC images), their good-action masks and the actions
    /// executed at them.
    pub fn push_episode(
        &mut self,
        path: PathSpec<'_>,
        observations: &[u8],
        good_actions: &[u8],
        actions: &[u8],
    ) -> Result<(), ModelError> {
        self.check_steps(good_actions, actions)?;
        let n = good_actions.len();
        let il = self.memory.image_len();
        if observations.len() != n * il {
            return err(format!(
                "episode of {n} steps has {} observation bytes, expected {}",
                observations.len(),
                n * il
            ));
        }
        if self.memory.keyed {
            return err("a keyed batch takes image keys, not pixels".into());
        }
        self.memory.push_path(path)?;
        let pad = self.steps - n;
        self.observations.extend_from_slice(observations);
        self.observations
            .resize(self.observations.len() + pad * il, 0);
        self.push_labels(good_actions, actions);
        Ok(())
    }

    /// [`Self::push_episode`] of a keyed batch: `observations` holds the
    /// content key of each observation.
    pub fn push_episode_keys(
        &mut self,
        path: PathSpec<'_>,
        observations: &[ImageKey],
        good_actions: &[u8],
        actions: &[u8],
    ) -> Result<(), ModelError> {
        let n = good_actions.len();
        if observations.len() != n {
            return err(format!(
                "episode of {n} steps has {} observation keys",
                observations.len()
            ));
        }
        if !self.memory.keyed {
            return err("a batch of pixels takes images, not image keys".into());
        }
        self.check_steps(good_actions, actions)?;
        self.memory.push_path(path)?;
        self.observation_keys.extend_from_slice(observations);
        self.observation_keys
            .resize(self.observation_keys.len() + self.steps - n, [0; 32]);
        self.push_labels(good_actions, actions);
        Ok(())
    }

    /// Check an episode's labels and executed actions (one per step, at
    /// most `steps`).
    fn check_steps(&self, good_actions: &[u8], actions: &[u8]) -> Result<(), ModelError> {
        let n = good_actions.len();
        if actions.len() != n {
            return err(format!(
                "episode of {n} steps has {} executed actions",
                actions.len()
            ));
        }
        if let Some(a) = actions.iter().find(|&&a| usize::from(a) >= NUM_ACTIONS) {
            return err(format!(
                "executed action code {a} (expected 0..{NUM_ACTIONS})"
            ));
        }
        if n == 0 || n > self.steps {
            return err(format!(
                "episode of {n} steps does not fit {} steps",
                self.steps
            ));
        }
        if let Some(g) = good_actions.iter().find(|&&g| g >= 1 << NUM_ACTIONS) {
            return err(format!(
                "good-action mask {g:#b} has bits beyond {NUM_ACTIONS} actions"
            ));
        }
        Ok(())
    }

    fn push_labels(&mut self, good_actions: &[u8], actions: &[u8]) {
        let n = good_actions.len();
        let pad = self.steps - n;
        self.good_actions.extend_from_slice(good_actions);
        self.good_actions.resize(self.good_actions.len() + pad, 0);
        self.actions.extend_from_slice(actions);
        self.actions.resize(self.actions.len() + pad, 0);
        self.step_mask.extend((0..self.steps).map(|t| t < n));
    }

    /// Number of episodes B.
    pub fn num_episodes(&self) -> usize {
        self.memory.num_episodes
    }

    /// Check every buffer against the declared dimensions and every value
    /// against its range.
    pub fn validate(&self) -> Result<(), ModelError> {
        self.memory.validate()?;
        let (b, t) = (self.memory.num_episodes, self.steps);
        if t == 0 {
            return err("zero steps".into());
        }
        let (pixels, keys) = if self.memory.keyed {
            (0, b * t)
        } else {
            (b * t * self.memory.image_len(), 0)
        };
        let checks = [
            ("observations", self.observations.len(), pixels),
            ("observation_keys", self.observation_keys.len(), keys),
            ("good_actions", self.good_actions.len(), b * t),
            ("actions", self.actions.len(), b * t),
            ("step_mask", self.step_mask.len(), b * t),
        ];
        for (name, got, want) in checks {
            if got != want {
                return err(format!("{name} has {got} values, expected {want}"));
            }
        }
        if let Some(g) = self.good_actions.iter().find(|&&g| g >= 1 << NUM_ACTIONS) {
            return err(format!(
                "good-action mask {g:#b} has bits beyond {NUM_ACTIONS} actions"
            ));
        }
        Ok(())
    }

    /// Whether step `t` of episode `b` counts in the loss: valid and with a
    /// non-empty good set.
    pub fn counts(&self, b: usize, t: usize) -> bool {
        let i = b * self.steps + t;
        self.step_mask[i] && self.good_actions[i] != 0
    }
}

/// u8 -> f32 lookup: pixel / 255 - 0.5.
fn pixel_table() -> [f32; 256] {
    let mut t = [0.0f32; 256];
    for (i, v) in t.iter_mut().enumerate() {
        *v = i as f32 / 255.0 - 0.5;
    }
    t
}

/// Packs selected HWC u8 images into one NHWC f32 buffer in a single pass.
pub(crate) struct ImagePacker {
    table: [f32; 256],
    image_len: usize,
    data: Vec<f32>,
    count: usize,
}

impl ImagePacker {
    pub(crate) fn new(height: usize, width: usize, capacity: usize) -> Self {
        Self {
            table: pixel_table(),
            image_len: height * width * 3,
            data: Vec::with_capacity(capacity * 3 * height * width),
            count: 0,
        }
    }

    /// Append one HWC image; returns its row.
    pub(crate) fn push(&mut self, hwc: &[u8]) -> usize {
        debug_assert_eq!(hwc.len(), self.image_len);
        self.data
            .extend(hwc.iter().map(|&v| self.table[usize::from(v)]));
        self.count += 1;
        self.count - 1
    }

    /// Number of packed images.
    pub(crate) fn len(&self) -> usize {
        self.count
    }

    /// The `[N, H, W, 3]` tensor of the packed images, None if empty.
    pub(crate) fn finish(self, height: usize, width: usize, device: &Device) -> Option<Tensor<4>> {
        let n = self.count;
        (n > 0).then(|| float_tensor(self.data, [n, height, width, 3], device))
    }
}

/// Packs the feature rows of selected images: their pixels for phi, or
/// their cached phi features.
pub(crate) enum Packer<'a> {
    /// Pixels, for phi.
    Images(Box<ImagePacker>),
    /// Cached features, looked up by image content.
    Features {
        cache: &'a FeatureCache,
        data: Vec<f32>,
        count: usize,
        /// Images not in the cache (zeros were packed for them).
        missing: usize,
    },
}

impl Packer<'_> {
    /// Append one image; returns its row. An image given by its key packs
    /// only into features (a keyed batch without a cache is refused before
    /// anything is packed; zeros stand for it here).
    pub(crate) fn push(&mut self, image: ImageRef<'_>) -> usize {
        match self {
            Packer::Images(p) => match image {
                ImageRef::Pixels(hwc) => p.push(hwc),
                ImageRef::Key(_) => p.push(&vec![0; p.image_len]),
            },
            Packer::Features {
                cache,
                data,
                count,
                missing,
            } => {
                let found = match image {
                    ImageRef::Pixels(hwc) => cache.get(&image_key(hwc)),
                    ImageRef::Key(k) => cache.get(k),
                };
                match found {
                    Some(f) => data.extend_from_slice(f),
                    None => {
                        *missing += 1;
                        data.resize(data.len() + cache.dim(), 0.0);
                    }
                }
                *count += 1;
                *count - 1
            }
        }
    }

    /// Number of packed images.
    pub(crate) fn len(&self) -> usize {
        match self {
            Packer::Images(p) => p.len(),
            Packer::Features { count, .. } => *count,
        }
    }
}

/// Device tensors of the homing episodes of a batch.
#[derive(Clone, Debug)]
pub(crate) struct HomingTensors {
    /// `[Bh]` rows of the homing episodes.
    pub rows: Tensor<1, Int>,
    /// `[Bh, J (target), J (source), 4]` features of delta(p_i, p~_j).
    pub delta: Tensor<4>,
    /// `[B * J]` rows into `cat(reference-view features [B*J], synthesised [Bh*J])`
    /// giving each episode's memory features.
    pub assemble: Tensor<1, Int>,
}

/// Device tensors of the memory side of a batch.
#[derive(Clone, Debug)]
pub(crate) struct MemoryTensors {
    pub batch: usize,
    pub memory_len: usize,
    /// `[B * J]` rows of each episode's reference images in the image-feature
    /// table (the table's last row is zeros, used for padding). `None`
    /// without visual memory.
    pub image_rows: Option<Tensor<1, Int>>,
    /// `[B, J, 4]` one-hot path actions.
    pub actions: Tensor<3>,
    /// `[B, J, 4]` path pose features.
    pub poses: Tensor<3>,
    /// `[B, J]` memory validity as 0/1.
    pub mask: Tensor<2>,
    /// Present when some episode is homing (and the model has visual memory).
    pub homing: Option<HomingTensors>,
}

/// A batch converted to device tensors, ready for [`crate::RpfModel::forward`].
#[derive(Clone, Debug)]
pub struct BatchTensors {
    /// `[N, H, W, 3]`: the valid reference images, then the valid
    /// observations (padding is never encoded). `None` if there are none
    /// or when `features` holds them.
    pub(crate) images: Option<Tensor<4>>,
    /// `[N, F]`: the same images' cached phi features (a batch made by
    /// [`crate::RpfModel::prepare_cached`]), instead of `images`.
    pub(crate) features: Option<Tensor<2>>,
    /// N, the number of rows of `images`; row N of the feature table is zeros.
    pub(crate) num_images: usize,
    pub(crate) memory: MemoryTensors,
    pub(crate) steps: usize,
    /// `[B * T]` rows of the observations in the feature table.
    pub(crate) obs_rows: Tensor<1, Int>,
    /// `[B, T, 4]` good actions as 0/1 (all ones on steps that do not count).
    pub(crate) good: Tensor<3>,
    /// `[B, T]` 1 where the step counts in the loss.
    pub(crate) counts: Tensor<2>,
    /// `[B, T, FEEDBACK_DIM]` the controller's feedback input (models
    /// with `previous_action`).
    pub(crate) feedback: Option<Tensor<3>>,
    /// Host copies for the accuracy: good masks and counting steps.
    pub(crate) good_host: Vec<u8>,
    pub(crate) counts_host: Vec<bool>,
}

impl BatchTensors {
    /// Number of episodes B.
    pub fn num_episodes(&self) -> usize {
        self.memory.batch
    }

    /// Padded roll-out length T.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Padded memory length J.
    pub fn memory_len(&self) -> usize {
        self.memory.memory_len
    }

    /// Number of steps that count in the loss.
    pub fn counted_steps(&self) -> usize {
        self.counts_host.iter().filter(|&&c| c).count()
    }

    /// Number of images phi encodes for this batch.
    pub fn num_images(&self) -> usize {
        self.num_images
    }
}

fn int_tensor(values: Vec<i64>, device: &Device) -> Tensor<1, Int> {
    let n = values.len();
    Tensor::from_data(TensorData::new(values, [n]), device)
}

fn float_tensor<const D: usize>(values: Vec<f32>, shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::from_data(TensorData::new(values, shape), device)
}

/// What a model reads of a batch, from its config.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Inputs {
    /// Reference images (the variant has visual memory).
    pub visual: bool,
    /// The previous action and view-unchanged feedback.
    pub feedback: bool,
    /// Memory poses relative to the entry before, not the walked start.
    pub step_poses: bool,
}

impl Inputs {
    pub(crate) fn of(c: &ModelConfig) -> Self {
        Self {
            visual: c.variant.uses_visual_memory(),
            feedback: c.previous_action,
            step_poses: c.memory_poses == MemoryPoses::Step,
        }
    }
}

fn pose_at(p: &[f32]) -> Pose {
    Pose::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
}

/// Build the memory tensors, packing the needed reference images into
/// `packer` (each distinct valid reference image once).
///
/// The memory rows are returned on the host with -1 for padding, to be
/// pointed at the feature table's zero row once the number of packed images
/// is known (see [`resolve_rows`]); `image_rows` is left `None`.
pub(crate) fn memory_tensors(
    m: &MemoryBatch,
    inputs: Inputs,
    packer: &mut Packer<'_>,
    device: &Device,
) -> (MemoryTensors, Option<Vec<i64>>) {
    let visual = inputs.visual;
    let (b, j) = (m.num_episodes, m.memory_len);

    // Reference images: only those of referenced, valid steps, once each.
    let image_rows = if visual {
        let mut ref_row = vec![usize::MAX; m.num_references * j];
        for &r in &m.reference_index {
            for k in 0..j {
                let i = r * j + k;
                if m.memory_mask[i] && ref_row[i] == usize::MAX {
                    ref_row[i] = packer.push(m.ref_image(i));
                }
            }
        }
        let mut rows = Vec::with_capacity(b * j);
        for &r in &m.reference_index {
            for k in 0..j {
                let row = ref_row[r * j + k];
                // usize::MAX marks padding: resolved to the zero row later.
                rows.push(if row == usize::MAX { -1 } else { row as i64 });
            }
        }
        Some(rows)
    } else {
        None
    };

    let mut actions = vec![0.0f32; b * j * NUM_ACTIONS];
    let mut poses = vec![0.0f32; b * j * 4];
    let mut mask = vec![0.0f32; b * j];
    for e in 0..b {
        let r = m.reference_index[e];
        for k in 0..j {
            let i = e * j + k;
            if !m.memory_mask[r * j + k] {
                continue;
            }
            mask[i] = 1.0;
            actions[i * NUM_ACTIONS + usize::from(m.path_actions[i])] = 1.0;
            let p = &m.path_poses[i * 3..i * 3 + 3];
            let f = if inputs.step_poses {
                if k == 0 || !m.memory_mask[r * j + k - 1] {
                    pose_features(0.0, 0.0, 0.0)
                } else {
                    let d = pose_at(p).relative_to(&pose_at(&m.path_poses[(i - 1) * 3..i * 3]));
                    pose_features(d.x as f32, d.y as f32, d.theta as f32)
                }
            } else {
                pose_features(p[0], p[1], p[2])
            };
            poses[i * 4..i * 4 + 4].copy_from_slice(&f);
        }
    }

    let homing_rows: Vec<usize> = (0..b).filter(|&e| m.homing[e]).collect();
    let homing = if visual && !homing_rows.is_empty() {
        let bh = homing_rows.len();
        let mut delta = vec![0.0f32; bh * j * j * 4];
        for (h, &e) in homing_rows.iter().enumerate() {
            let r = m.reference_index[e];
            let ws = &m.walk_start[e * 3..e * 3 + 3];
            let walk_start = pose_at(ws);
            // Reference viewpoints p_i in the walked-start frame.
            let sources: Vec<Pose> = (0..j)
                .map(|i| {
                    pose_at(&m.ref_poses[(r * j + i) * 3..(r * j + i) * 3 + 3])
                        .relative_to(&walk_start)
                })
                .collect();
            for tj in 0..j {
                if !m.memory_mask[r * j + tj] {
                    continue;
                }
                let target = pose_at(&m.path_poses[(e * j + tj) * 3..(e * j + tj) * 3 + 3]);
                for (si, s) in sources.iter().enumerate() {
                    if !m.memory_mask[r * j + si] {
                        continue;
                    }
                    let d = s.relative_to(&target);
                    let o = ((h * j + tj) * j + si) * 4;
                    delta[o..o + 4].copy_from_slice(&pose_features(
                        d.x as f32,
                        d.y as f32,
                        d.theta as f32,
                    ));
                }
            }
        }
        let mut assemble: Vec<i64> = (0..(b * j) as i64).collect();
        for (h, &e) in homing_rows.iter().enumerate() {
            for k in 0..j {
                assemble[e * j + k] = (b * j + h * j + k) as i64;
            }
        }
        Some(HomingTensors {
            rows: int_tensor(homing_rows.iter().map(|&e| e as i64).collect(), device),
            delta: float_tensor(delta, [bh, j, j, 4], device),
            assemble: int_tensor(assemble, device),
        })
    } else {
        None
    };

    let tensors = MemoryTensors {
        batch: b,
        memory_len: j,
        image_rows: None,
        actions: float_tensor(actions, [b, j, NUM_ACTIONS], device),
        poses: float_tensor(poses, [b, j, 4], device),
        mask: float_tensor(mask, [b, j], device),
        homing,
    };
    (tensors, image_rows)
}

/// Point padding rows (-1) at the zero row `n` of the feature table.
pub(crate) fn resolve_rows(rows: Vec<i64>, n: usize, device: &Device) -> Tensor<1, Int> {
    int_tensor(
        rows.into_iter()
            .map(|r| if r < 0 { n as i64 } else { r })
            .collect(),
        device,
    )
}

/// Convert a whole batch (memory and observations) to device tensors.
pub(crate) fn batch_tensors(
    batch: &EpisodeBatch,
    inputs: Inputs,
    device: &Device,
) -> Result<BatchTensors, ModelError> {
    batch_tensors_with(batch, inputs, None, device)
}

/// [`batch_tensors`], with the images' features from `cache` when given.
pub(crate) fn batch_tensors_with(
    batch: &EpisodeBatch,
    inputs: Inputs,
    cache: Option<&FeatureCache>,
    device: &Device,
) -> Result<BatchTensors, ModelError> {
    batch.validate()?;
    let (visual, with_feedback) = (inputs.visual, inputs.feedback);
    let m = &batch.memory;
    let (b, t, j) = (m.num_episodes, batch.steps, m.memory_len);
    if b == 0 {
        return err("no episodes".into());
    }
    if m.keyed && cache.is_none() {
        return err("a batch of image keys needs phi's feature cache (prepare_cached)".into());
    }
    let capacity = if visual { m.num_references * j } else { 0 } + b * t;
    let mut packer = match cache {
        Some(cache) => Packer::Features {
            cache,
            data: Vec::with_capacity(capacity * cache.dim()),
            count: 0,
            missing: 0,
        },
        None => Packer::Images(Box::new(ImagePacker::new(m.height, m.width, capacity))),
    };
    let (mut memory, mem_rows) = memory_tensors(m, inputs, &mut packer, device);

    let mut obs_rows = Vec::with_capacity(b * t);
    for i in 0..b * t {
        obs_rows.push(if batch.step_mask[i] {
            packer.push(batch.observation(i)) as i64
        } else {
            -1
        });
    }
    let n = packer.len();
    let (images, features) = match packer {
        Packer::Images(p) => ((*p).finish(m.height, m.width, device), None),
        Packer::Features {
            cache,
            data,
            missing,
            ..
        } => {
            if missing > 0 {
                return err(format!(
                    "{missing} of the batch's {n} images are not in the feature cache"
                ));
            }
            let f = (n > 0).then(|| float_tensor(data, [n, cache.dim()], device));
            (None, f)
        }
    };
    memory.image_rows = mem_rows.map(|rows| resolve_rows(rows, n, device));

    let mut good = vec![1.0f32; b * t * NUM_ACTIONS];
    let mut counts = vec![0.0f32; b * t];
    let mut counts_host = vec![false; b * t];
    for e in 0..b {
        for s in 0..t {
            let i = e * t + s;
            if batch.counts(e, s) {
                counts[i] = 1.0;
                counts_host[i] = true;
                for a in 0..NUM_ACTIONS {
                    good[i * NUM_ACTIONS + a] = f32::from((batch.good_actions[i] >> a) & 1);
                }
            }
        }
    }
    let feedback = with_feedback.then(|| {
        let mut v = Vec::with_capacity(b * t * FEEDBACK_DIM);
        for e in 0..b {
            for s in 0..t {
                let i = e * t + s;
                let f = if s > 0 && batch.step_mask[i] {
                    let unchanged = batch.observation(i) == batch.observation(i - 1);
                    feedback(Some(batch.actions[i - 1]), unchanged)
                } else {
                    feedback(None, false)
                };
                v.extend_from_slice(&f);
            }
        }
        float_tensor(v, [b, t, FEEDBACK_DIM], device)
    });
    Ok(BatchTensors {
        images,
        features,
        num_images: n,
        memory,
        steps: t,
        feedback,
        obs_rows: resolve_rows(obs_rows, n, device),
        good: float_tensor(good, [b, t, NUM_ACTIONS], device),
        counts: float_tensor(counts, [b, t], device),
        good_host: batch.good_actions.clone(),
        counts_host,
    })
}

/// Convert observations of one step (`[B, H, W, 3]`) to f32 `[B, H, W, 3]`.
pub(crate) fn observation_tensor(
    observations: &[u8],
    batch: usize,
    height: usize,
    width: usize,
    device: &Device,
) -> Result<Tensor<4>, ModelError> {
    let il = height * width * 3;
    if observations.len() != batch * il {
        return err(format!(
            "{} observation bytes for {batch} episodes of {height}x{width} images, expected {}",
            observations.len(),
            batch * il
        ));
    }
    let mut packer = ImagePacker::new(height, width, batch);
    for img in observations.chunks_exact(il) {
        packer.push(img);
    }
    Ok(float_tensor(packer.data, [batch, height, width, 3], device))
}
