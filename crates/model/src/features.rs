//! Frozen-phi features: phi(image) computed once per distinct image and
//! looked up by the image's content hash, so that the rest of the network
//! can be trained with phi held fixed at a fraction of a full step's cost
//! (phi is about 95 % of a training step; see BENCHMARKS.md).
//!
//! A [`FeatureCache`] belongs to one phi: [`RpfModel::phi_hash`], a hash of
//! phi's parameter values, names it, and a cache is refused by a model whose
//! phi differs. [`RpfModel::prepare_cached`] builds a training batch whose
//! feature table comes from the cache instead of phi; gradients then reach
//! every parameter but phi's.
//!
//! On disk (see [`FeatureCache::write_file`]) a cache file holds the
//! features of the images of one data shard:
//!
//! ```text
//! "rpf-features v1\n"     16 bytes
//! phi hash               32 bytes
//! feature dim            u32 LE
//! entries                u64 LE
//! entries x (image blake3 32 bytes, dim x f32 LE)
//! blake3 of all the above 32 bytes
//! ```

use std::collections::HashMap;
use std::path::Path;

use burn::module::Module;
use burn::tensor::Tensor;
use rpf_core::{ContentHash, fsio};

use crate::batch::ImagePacker;
use crate::store::params_hash;
use crate::{ModelError, RpfModel};

/// Magic bytes at the start of a feature file.
const MAGIC: &[u8; 16] = b"rpf-features v1\n";

/// Images per phi call when filling a cache.
const ENCODE_CHUNK: usize = 256;

/// The key of an image in a cache: blake3 of its HWC bytes.
pub fn image_key(hwc: &[u8]) -> [u8; 32] {
    *blake3::hash(hwc).as_bytes()
}

/// phi's features of distinct images, by image content.
#[derive(Clone, Debug)]
pub struct FeatureCache {
    phi: ContentHash,
    dim: usize,
    rows: HashMap<[u8; 32], usize>,
    data: Vec<f32>,
}

fn file_err(path: &Path, message: impl Into<String>) -> ModelError {
    ModelError::Features {
        message: message.into(),
        path: path.to_path_buf(),
    }
}

impl FeatureCache {
    /// An empty cache for features of `dim` values from the phi hashed `phi`.
    pub fn new(phi: ContentHash, dim: usize) -> Self {
        Self {
            phi,
            dim,
            rows: HashMap::new(),
            data: Vec::new(),
        }
    }

    /// The phi these features are from.
    pub fn phi(&self) -> ContentHash {
        self.phi
    }

    /// Values per feature vector.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of images.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether the cache holds no image.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The features of the image with key `key`.
    pub fn get(&self, key: &[u8; 32]) -> Option<&[f32]> {
        self.rows
            .get(key)
            .map(|&r| &self.data[r * self.dim..(r + 1) * self.dim])
    }

    /// Whether the image with key `key` is in the cache.
    pub fn contains(&self, key: &[u8; 32]) -> bool {
        self.rows.contains_key(key)
    }

    /// Add (or keep) the features of one image.
    pub fn insert(&mut self, key: [u8; 32], features: &[f32]) -> Result<(), ModelError> {
        if features.len() != self.dim {
            return Err(ModelError::Batch(format!(
                "{} feature values for a cache of dimension {}",
                features.len(),
                self.dim
            )));
        }
        if !self.rows.contains_key(&key) {
            self.rows.insert(key, self.rows.len());
            self.data.extend_from_slice(features);
        }
        Ok(())
    }

    /// Add every entry of `other` (same phi and dimension).
    pub fn merge(&mut self, other: &FeatureCache) -> Result<(), ModelError> {
        if other.phi != self.phi || other.dim != self.dim {
            return Err(ModelError::Batch(format!(
                "merging features of phi {} (dim {}) into a cache of phi {} (dim {})",
                other.phi.short(12),
                other.dim,
                self.phi.short(12),
                self.dim
            )));
        }
        for (key, &r) in &other.rows {
            self.insert(*key, &other.data[r * other.dim..(r + 1) * other.dim])?;
        }
        Ok(())
    }

    /// The file's bytes (entries in key order, so equal caches give equal
    /// bytes).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut keys: Vec<(&[u8; 32], &usize)> = self.rows.iter().collect();
        keys.sort();
        let mut out =
            Vec::with_capacity(MAGIC.len() + 32 + 4 + 8 + keys.len() * (32 + 4 * self.dim) + 32);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&self.phi.0);
        out.extend_from_slice(&(self.dim as u32).to_le_bytes());
        out.extend_from_slice(&(keys.len() as u64).to_le_bytes());
        for (key, &r) in keys {
            out.extend_from_slice(key);
            for v in &self.data[r * self.dim..(r + 1) * self.dim] {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        let check = blake3::hash(&out);
        out.extend_from_slice(check.as_bytes());
        out
    }

    /// Write the cache to `path` atomically.
    pub fn write_file(&self, path: &Path) -> Result<(), ModelError> {
        Ok(fsio::atomic_write(path, &self.to_bytes())?)
    }

    /// Read a cache file, checking its checksum, and that it holds features
    /// of `phi` with `dim` values.
    pub fn read_file(path: &Path, phi: ContentHash, dim: usize) -> Result<Self, ModelError> {
        let bytes = std::fs::read(path).map_err(|e| file_err(path, format!("reading: {e}")))?;
        let head = MAGIC.len() + 32 + 4 + 8;
        if bytes.len() < head + 32 || &bytes[..MAGIC.len()] != MAGIC {
            return Err(file_err(path, "not an rpf feature file (bad header)"));
        }
        let (body, check) = bytes.split_at(bytes.len() - 32);
        if blake3::hash(body).as_bytes() != check {
            return Err(file_err(path, "checksum mismatch (truncated or corrupted)"));
        }
        let mut at = MAGIC.len();
        let mut file_phi = [0u8; 32];
        file_phi.copy_from_slice(&body[at..at + 32]);
        at += 32;
        let file_dim = u32::from_le_bytes(body[at..at + 4].try_into().expect("4 bytes")) as usize;
        at += 4;
        let n = u64::from_le_bytes(body[at..at + 8].try_into().expect("8 bytes")) as usize;
        at += 8;
        if ContentHash(file_phi) != phi || file_dim != dim {
            return Err(file_err(
                path,
                format!(
                    "features of phi {} (dim {file_dim}), expected phi {} (dim {dim})",
                    ContentHash(file_phi).short(12),
                    phi.short(12)
                ),
            ));
        }
        let entry = 32 + 4 * dim;
        if body.len() != at + n * entry {
            return Err(file_err(
                path,
                format!("{} bytes of entries for {n} entries", body.len() - at),
            ));
        }
        let mut cache = Self::new(phi, dim);
        let mut values = vec![0.0f32; dim];
        for e in body[at..].chunks_exact(entry) {
            let mut key = [0u8; 32];
            key.copy_from_slice(&e[..32]);
            for (v, b) in values.iter_mut().zip(e[32..].chunks_exact(4)) {
                *v = f32::from_le_bytes(b.try_into().expect("4 bytes"));
            }
            cache.insert(key, &values)?;
        }
        Ok(cache)
    }
}

impl RpfModel {
    /// blake3 of phi's parameter values (path, shape and f32 data of each,
    /// as in the model's weights hash): the name of a [`FeatureCache`].
    pub fn phi_hash(&self) -> Result<ContentHash, ModelError> {
        params_hash("rpf phi weights v1", self.phi())
    }

    /// This model with phi's weights replaced by `other`'s (which must have
    /// the same phi: conv widths, image size, fc_hidden and feature_dim;
    /// the variants may differ).
    pub fn with_phi_from(mut self, other: &RpfModel) -> Result<Self, ModelError> {
        let (a, b) = (self.config(), other.config());
        if (
            a.conv_widths.as_slice(),
            a.image_height,
            a.image_width,
            a.fc_hidden,
            a.feature_dim,
        ) != (
            b.conv_widths.as_slice(),
            b.image_height,
            b.image_width,
            b.fc_hidden,
            b.feature_dim,
        ) {
            return Err(ModelError::Config(format!(
                "phi of a {} model at {}x{} (fc {}, features {}) does not fit a {} model at {}x{} (fc {}, features {})",
                b.widths_label(),
                b.image_height,
                b.image_width,
                b.fc_hidden,
                b.feature_dim,
                a.widths_label(),
                a.image_height,
                a.image_width,
                a.fc_hidden,
                a.feature_dim
            )));
        }
        self.phi = other.phi().clone();
        Ok(self)
    }

    /// phi of `images` (`n` HWC images of the model's resolution, back to
    /// back), without gradients: `n x feature_dim` values, row-major.
    pub fn encode_images(&self, images: &[u8], n: usize) -> Result<Vec<f32>, ModelError> {
        let c = self.config();
        let (h, w) = (c.image_height, c.image_width);
        let il = h * w * 3;
        if images.len() != n * il {
            return Err(ModelError::Batch(format!(
                "{} image bytes for {n} images of {h}x{w}, expected {}",
                images.len(),
                n * il
            )));
        }
        let model = self.valid();
        let device = model.device();
        let mut out = Vec::with_capacity(n * c.feature_dim);
        for chunk in images.chunks(ENCODE_CHUNK * il) {
            let mut packer = ImagePacker::new(h, w, chunk.len() / il);
            for img in chunk.chunks_exact(il) {
                packer.push(img);
            }
            let x = packer.finish(h, w, &device).expect("a non-empty chunk");
            let f: Tensor<2> = model.phi().forward(x);
            out.extend(
                f.into_data()
                    .try_into_vec::<f32>()
                    .map_err(|e| ModelError::Data(format!("{e:?}")))?,
            );
        }
        Ok(out)
    }

    /// Add phi's features of every image of `images` (HWC, back to back)
    /// that `cache` does not hold yet. The cache must be this phi's.
    pub fn fill_cache(&self, cache: &mut FeatureCache, images: &[u8]) -> Result<(), ModelError> {
        self.check_cache(cache)?;
        let c = self.config();
        let il = c.image_height * c.image_width * 3;
        if !images.len().is_multiple_of(il) {
            return Err(ModelError::Batch(format!(
                "{} image bytes are not whole {}x{} images",
                images.len(),
                c.image_height,
                c.image_width
            )));
        }
        let mut keys = Vec::new();
        let mut seen = std::collections::HashSet::new();
        let mut todo = Vec::new();
        for img in images.chunks_exact(il) {
            let key = image_key(img);
            if !cache.contains(&key) && seen.insert(key) {
                keys.push(key);
                todo.extend_from_slice(img);
            }
        }
        let features = self.encode_images(&todo, keys.len())?;
        for (key, f) in keys.into_iter().zip(features.chunks_exact(c.feature_dim)) {
            cache.insert(key, f)?;
        }
        Ok(())
    }

    /// Refuse a cache of another phi or feature size.
    pub fn check_cache(&self, cache: &FeatureCache) -> Result<(), ModelError> {
        let phi = self.phi_hash()?;
        if cache.phi() != phi || cache.dim() != self.config().feature_dim {
            return Err(ModelError::Batch(format!(
                "feature cache of phi {} (dim {}) used with a model whose phi is {} (dim {})",
                cache.phi().short(12),
                cache.dim(),
                phi.short(12),
                self.config().feature_dim
            )));
        }
        Ok(())
    }

    /// Like [`RpfModel::prepare`], with the feature table taken from
    /// `cache` instead of computed by phi (so phi gets no gradients). Every
    /// image of the batch must be in the cache. The caller keeps the cache
    /// to this model's phi (see [`RpfModel::check_cache`]; not re-hashed
    /// here at every step).
    pub fn prepare_cached(
        &self,
        batch: &crate::EpisodeBatch,
        cache: &FeatureCache,
    ) -> Result<crate::BatchTensors, ModelError> {
        self.check_resolution(batch.memory.height, batch.memory.width)?;
        if cache.dim() != self.config().feature_dim {
            return Err(ModelError::Batch(format!(
                "feature cache of dimension {} for a model of feature_dim {}",
                cache.dim(),
                self.config().feature_dim
            )));
        }
        crate::batch::batch_tensors_with(
            batch,
            crate::batch::Inputs::of(self.config()),
            Some(cache),
            &self.device(),
        )
    }
}
