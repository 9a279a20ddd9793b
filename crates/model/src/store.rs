//! Saving and loading: a burn record (burnpack) of the weights plus a small
//! JSON model card.
//!
//! A saved model is a directory holding
//!
//! - [`WEIGHTS_FILE`]: the burn [`ModuleRecord`] of every parameter;
//! - [`CARD_FILE`]: the [`ModelCard`] (variant, widths, resolution, the whole
//!   config, parameter count, and the blake3 of the weights).
//!
//! The card's `weights_blake3` is a hash of the parameter *values* (each
//! parameter's path, shape and little-endian f32 data, in module order), so
//! equal weights have equal hashes whatever the file encoding; `file_blake3`
//! is the hash of the weights file's bytes, checked before the file is
//! decoded. Both files are written atomically.

use std::path::Path;

use burn::module::{Module, ModuleVisitor, Param};
use burn::store::ModuleRecord;
use burn::tensor::{Bytes, Device, Tensor};
use rpf_core::{ContentHash, fsio};
use serde::{Deserialize, Serialize};

use crate::{ModelConfig, ModelError, RpfModel, Variant};

/// Name of the weights file in a saved model directory.
pub const WEIGHTS_FILE: &str = "weights.bpk";
/// Name of the model card in a saved model directory.
pub const CARD_FILE: &str = "model.json";
/// Format tag written in every card.
pub const CARD_FORMAT: &str = "rpf-model v1";

/// The JSON card saved beside the weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelCard {
    /// Always [`CARD_FORMAT`].
    pub format: String,
    /// The variant (also in `config`, repeated for readers of the card).
    pub variant: Variant,
    /// Conv widths joined by dashes.
    pub widths: String,
    /// `[height, width]` of the images the model takes.
    pub resolution: [usize; 2],
    /// Number of scalar parameters.
    pub parameters: usize,
    /// blake3 of the parameter values (see the module docs).
    pub weights_blake3: ContentHash,
    /// blake3 of the weights file's bytes.
    pub file_blake3: ContentHash,
    /// The full configuration.
    pub config: ModelConfig,
}

/// A float parameter: its path in the module, its shape and its values.
pub(crate) struct NamedParam {
    pub(crate) name: String,
    pub(crate) dims: Vec<usize>,
    pub(crate) values: Vec<f32>,
}

/// Collects float parameters in visiting order.
#[derive(Default)]
struct Collect {
    path: Vec<String>,
    params: Vec<NamedParam>,
    error: Option<String>,
}

impl ModuleVisitor for Collect {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }

    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }

    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let tensor = param.val();
        let name = self.path.join(".");
        let dims = tensor.dims().to_vec();
        match tensor.into_data().try_into_vec::<f32>() {
            Ok(values) => self.params.push(NamedParam { name, dims, values }),
            Err(e) => {
                self.error.get_or_insert(format!("{name}: {e:?}"));
            }
        }
    }
}

/// Every float parameter of `module`, in visiting order.
pub(crate) fn float_params<M: Module>(module: &M) -> Result<Vec<NamedParam>, ModelError> {
    let mut c = Collect::default();
    module.visit(&mut c);
    match c.error {
        Some(e) => Err(ModelError::Data(e)),
        None => Ok(c.params),
    }
}

/// The hash of parameters keyed by `context`: each one's path, shape and
/// f32 LE values, in order.
pub(crate) fn params_hash<M: Module>(context: &str, module: &M) -> Result<ContentHash, ModelError> {
    let mut hasher = blake3::Hasher::new_derive_key(context);
    for p in float_params(module)? {
        hasher.update(&(p.name.len() as u64).to_le_bytes());
        hasher.update(p.name.as_bytes());
        for d in &p.dims {
            hasher.update(&(*d as u64).to_le_bytes());
        }
        for v in p.values {
            hasher.update(&v.to_le_bytes());
        }
    }
    Ok(ContentHash(*hasher.finalize().as_bytes()))
}

fn record_err(path: &Path) -> impl FnOnce(burn::store::RecordError) -> ModelError + '_ {
    move |e| ModelError::Record {
        message: e.to_string(),
        path: path.to_path_buf(),
    }
}

impl RpfModel {
    /// Number of scalar parameters.
    pub fn parameter_count(&self) -> usize {
        self.num_params()
    }

    /// blake3 of the parameter values (see the module docs of `store`).
    pub fn weights_hash(&self) -> Result<ContentHash, ModelError> {
        params_hash("rpf model weights v1", self)
    }

    /// The card that [`RpfModel::save`] would write for the current weights,
    /// without writing anything (the record is encoded to hash it).
    pub fn card(&self) -> Result<ModelCard, ModelError> {
        let bytes = self
            .clone()
            .into_record()
            .into_bytes()
            .map_err(|e| ModelError::Data(format!("encoding the weights record: {e}")))?;
        let bytes: &[u8] = &bytes;
        self.card_with(ContentHash::of_bytes(bytes))
    }

    /// The card describing this model's current weights and a weights file
    /// of hash `file_blake3`.
    fn card_with(&self, file_blake3: ContentHash) -> Result<ModelCard, ModelError> {
        let c = self.config();
        Ok(ModelCard {
            format: CARD_FORMAT.to_string(),
            variant: c.variant,
            widths: c.widths_label(),
            resolution: [c.image_height, c.image_width],
            parameters: self.parameter_count(),
            weights_blake3: self.weights_hash()?,
            file_blake3,
            config: c.clone(),
        })
    }

    /// Save the weights and the card into directory `dir` (created if
    /// needed). The weights are written first, the card last, so a directory
    /// with a card always has complete weights.
    pub fn save(&self, dir: &Path) -> Result<ModelCard, ModelError> {
        let weights_path = dir.join(WEIGHTS_FILE);
        let bytes = self
            .clone()
            .into_record()
            .into_bytes()
            .map_err(record_err(&weights_path))?;
        let bytes: &[u8] = &bytes;
        fsio::atomic_write(&weights_path, bytes)?;
        let card = self.card_with(ContentHash::of_bytes(bytes))?;
        let card_path = dir.join(CARD_FILE);
        let mut json = serde_json::to_vec_pretty(&card).map_err(|e| ModelError::Card {
            message: e.to_string(),
            path: card_path.clone(),
        })?;
        json.push(b'\n');
        fsio::atomic_write(&card_path, &json)?;
        Ok(card)
    }

    /// Read the card of a saved model.
    pub fn read_card(dir: &Path) -> Result<ModelCard, ModelError> {
        let card_path = dir.join(CARD_FILE);
        let text = fsio::read(&card_path)?;
        let card: ModelCard = serde_json::from_slice(&text).map_err(|e| ModelError::Card {
            message: e.to_string(),
            path: card_path.clone(),
        })?;
        if card.format != CARD_FORMAT {
            return Err(ModelError::Card {
                message: format!("format {:?}, expected {CARD_FORMAT:?}", card.format),
                path: card_path,
            });
        }
        Ok(card)
    }

    /// Load a model saved with [`RpfModel::save`] onto `device`: the card
    /// gives the config, the weights file is checked against the card's
    /// file hash, decoded, applied, and the loaded values are checked
    /// against the card's weights hash.
    pub fn load(dir: &Path, device: &Device) -> Result<Self, ModelError> {
        let card = Self::read_card(dir)?;
        let weights_path = dir.join(WEIGHTS_FILE);
        let bytes = fsio::read_verified(&weights_path, &card.file_blake3)?;
        let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(bytes))
            .map_err(record_err(&weights_path))?;
        let model = Self::new(&card.config, device)?
            .try_load_record(record)
            .map_err(record_err(&weights_path))?;
        let found = model.weights_hash()?;
        if found != card.weights_blake3 {
            return Err(ModelError::WeightsMismatch {
                expected: card.weights_blake3,
                found,
                path: weights_path,
            });
        }
        Ok(model)
    }
}
