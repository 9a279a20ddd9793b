//! Parquet shards: one row per episode.
//!
//! The schema is documented in `docs/FORMAT.md`. Images are raw RGB bytes,
//! row-major HWC with row 0 at the top; all images of an episode's
//! reference (`ref_images`, `[J, H, W, 3]`) or roll-out (`obs_images`,
//! `[T, H, W, 3]`) are concatenated into one binary value, so a reader can
//! hand them to a network with one copy.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, BinaryArray, BooleanArray, FixedSizeListArray, Float32Array, Float64Array,
    ListArray, RecordBatch, StringArray, UInt8Array, UInt16Array, UInt64Array,
};
use arrow::buffer::{OffsetBuffer, ScalarBuffer};
use arrow::datatypes::{DataType, Field, FieldRef, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::schema::types::ColumnPath;

use crate::error::ShardError;

/// Version of the shard schema; part of every shard key.
pub const SCHEMA_VERSION: u32 = 1;

/// Key-value metadata keys written into every shard's footer.
pub mod meta_keys {
    /// Schema version.
    pub const SCHEMA: &str = "rpf.schema_version";
    /// Shard key (hex).
    pub const KEY: &str = "rpf.shard_key";
    /// The resolved datagen config as JSON.
    pub const CONFIG: &str = "rpf.config";
    /// Crate version of the writer.
    pub const WRITER: &str = "rpf.writer";
    /// Description of the image layout.
    pub const IMAGE_LAYOUT: &str = "rpf.image_layout";
}

/// Text of the image layout metadata.
pub const IMAGE_LAYOUT: &str =
    "RGB u8, row-major HWC, row 0 at the top; ref_images = [J, H, W, 3], obs_images = [T, H, W, 3]";

/// One episode: its memory (what the policy is shown) and one roll-out of
/// a behaviour policy with expert labels at every visited pose.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeRecord {
    /// Index of the episode in its dataset.
    pub episode: u64,
    /// Scene id.
    pub scene_id: String,
    /// Scene content hash (hex).
    pub scene_hash: String,
    /// `follow` or `home`.
    pub task: String,
    /// Seed of the episode (sampling and noise streams derive from it).
    pub seed: u64,
    /// Actuation noise factor n.
    pub noise: f32,
    /// World variant of the demonstration.
    pub demo_r: f32,
    /// World variant of the execution.
    pub exec_r: f32,
    /// Clearance bucket of the reference path (0 = far from obstacles).
    pub bucket: u8,
    /// Image height H.
    pub height: u16,
    /// Image width W.
    pub width: u16,
    /// Reference actions a_1..a_J (0 stay, 1 left, 2 right, 3 forward).
    pub ref_actions: Vec<u8>,
    /// Pose of reference image j relative to the reference start, J poses.
    pub ref_poses: Vec<[f32; 3]>,
    /// J reference images, `[J, H, W, 3]`.
    pub ref_images: Vec<u8>,
    /// Actions of the path to walk (for homing: reversed, left/right swapped).
    pub path_actions: Vec<u8>,
    /// Poses of the path to walk relative to the walked start, J poses.
    pub path_poses: Vec<[f32; 3]>,
    /// Memory viewpoints differ from the walked path (homing).
    pub homing: bool,
    /// The walked start in the reference start frame.
    pub walk_start: [f32; 3],
    /// The walked start in world coordinates.
    pub start_world: [f64; 3],
    /// The goal in world coordinates.
    pub goal_world: [f64; 3],
    /// T observations, `[T, H, W, 3]`: the view before each action.
    pub obs_images: Vec<u8>,
    /// Executed actions, T.
    pub actions: Vec<u8>,
    /// Good-action masks at the true pose before each action (bit a set iff
    /// action a is good), T.
    pub good: Vec<u8>,
    /// True world poses: before each action, then the final pose (T + 1).
    pub poses: Vec<[f32; 3]>,
    /// Whether each executed action collided, T.
    pub collisions: Vec<bool>,
}

impl EpisodeRecord {
    /// Reference length J.
    pub fn ref_len(&self) -> usize {
        self.ref_actions.len()
    }

    /// Roll-out length T.
    pub fn steps(&self) -> usize {
        self.actions.len()
    }

    /// The size of the episode's images.
    pub fn image_size(&self) -> rpf_core::ImageSize {
        rpf_core::ImageSize::new(u32::from(self.width), u32::from(self.height))
    }

    /// Check internal consistency of lengths.
    pub fn check(&self) -> Result<(), String> {
        let j = self.ref_len();
        let t = self.steps();
        let img = usize::from(self.height) * usize::from(self.width) * 3;
        let checks = [
            (self.ref_poses.len(), j, "ref_poses"),
            (self.ref_images.len(), j * img, "ref_images bytes"),
            (self.path_actions.len(), j, "path_actions"),
            (self.path_poses.len(), j, "path_poses"),
            (self.obs_images.len(), t * img, "obs_images bytes"),
            (self.good.len(), t, "good"),
            (self.poses.len(), t + 1, "poses"),
            (self.collisions.len(), t, "collisions"),
        ];
        for (got, want, what) in checks {
            if got != want {
                return Err(format!(
                    "episode {}: {what} has length {got}, expected {want}",
                    self.episode
                ));
            }
        }
        Ok(())
    }
}

fn item(dt: DataType) -> FieldRef {
    Arc::new(Field::new("item", dt, false))
}

fn pose_type() -> DataType {
    DataType::FixedSizeList(item(DataType::Float32), 3)
}

fn list_of(dt: DataType) -> DataType {
    DataType::List(item(dt))
}

/// The Arrow schema of a shard.
pub fn schema() -> SchemaRef {
    let f = |name: &str, dt: DataType| Field::new(name, dt, false);
    Arc::new(Schema::new(vec![
        f("episode", DataType::UInt64),
        f("scene_id", DataType::Utf8),
        f("scene_hash", DataType::Utf8),
        f("task", DataType::Utf8),
        f("seed", DataType::UInt64),
        f("noise", DataType::Float32),
        f("demo_r", DataType::Float32),
        f("exec_r", DataType::Float32),
        f("bucket", DataType::UInt8),
        f("height", DataType::UInt16),
        f("width", DataType::UInt16),
        f("ref_actions", list_of(DataType::UInt8)),
        f("ref_poses", list_of(pose_type())),
        f("ref_images", DataType::Binary),
        f("path_actions", list_of(DataType::UInt8)),
        f("path_poses", list_of(pose_type())),
        f("homing", DataType::Boolean),
        f("walk_start", pose_type()),
        f(
            "start_world",
            DataType::FixedSizeList(item(DataType::Float64), 3),
        ),
        f(
            "goal_world",
            DataType::FixedSizeList(item(DataType::Float64), 3),
        ),
        f("obs_images", DataType::Binary),
        f("actions", list_of(DataType::UInt8)),
        f("good", list_of(DataType::UInt8)),
        f("poses", list_of(pose_type())),
        f("collisions", list_of(DataType::Boolean)),
    ]))
}

fn offsets(
    rows: &[EpisodeRecord],
    len: impl Fn(&EpisodeRecord) -> usize,
) -> Result<OffsetBuffer<i32>, ShardError> {
    let mut o = Vec::with_capacity(rows.len() + 1);
    let mut acc: i64 = 0;
    o.push(0i32);
    for r in rows {
        acc += len(r) as i64;
        let v = i32::try_from(acc).map_err(|_| {
            ShardError::Schema(
                "row group too large for 32-bit offsets; lower row_group_episodes".into(),
            )
        })?;
        o.push(v);
    }
    Ok(OffsetBuffer::new(ScalarBuffer::from(o)))
}

fn u8_list(
    rows: &[EpisodeRecord],
    get: impl Fn(&EpisodeRecord) -> &[u8],
) -> Result<ArrayRef, ShardError> {
    let off = offsets(rows, |r| get(r).len())?;
    let values: Vec<u8> = rows.iter().flat_map(|r| get(r).iter().copied()).collect();
    Ok(Arc::new(ListArray::new(
        item(DataType::UInt8),
        off,
        Arc::new(UInt8Array::from(values)),
        None,
    )))
}

fn pose_array(values: Vec<f32>) -> FixedSizeListArray {
    FixedSizeListArray::new(
        item(DataType::Float32),
        3,
        Arc::new(Float32Array::from(values)),
        None,
    )
}

fn pose_list(
    rows: &[EpisodeRecord],
    get: impl Fn(&EpisodeRecord) -> &[[f32; 3]],
) -> Result<ArrayRef, ShardError> {
    let off = offsets(rows, |r| get(r).len())?;
    let values: Vec<f32> = rows
        .iter()
        .flat_map(|r| get(r).iter().flatten().copied())
        .collect();
    Ok(Arc::new(ListArray::new(
        item(pose_type()),
        off,
        Arc::new(pose_array(values)),
        None,
    )))
}

fn binary(
    rows: &[EpisodeRecord],
    get: impl Fn(&EpisodeRecord) -> &[u8],
) -> Result<ArrayRef, ShardError> {
    let off = offsets(rows, |r| get(r).len())?;
    let mut values = Vec::with_capacity(off.last() as usize);
    for r in rows {
        values.extend_from_slice(get(r));
    }
    Ok(Arc::new(BinaryArray::new(off, values.into(), None)))
}

/// Build one record batch from episodes.
pub fn to_batch(rows: &[EpisodeRecord]) -> Result<RecordBatch, ShardError> {
    for r in rows {
        r.check().map_err(ShardError::Schema)?;
    }
    let f64x3 = |get: fn(&EpisodeRecord) -> [f64; 3]| -> ArrayRef {
        let v: Vec<f64> = rows.iter().flat_map(get).collect();
        Arc::new(FixedSizeListArray::new(
            item(DataType::Float64),
            3,
            Arc::new(Float64Array::from(v)),
            None,
        ))
    };
    let columns: Vec<ArrayRef> = vec![
        Arc::new(UInt64Array::from_iter_values(
            rows.iter().map(|r| r.episode),
        )),
        Arc::new(StringArray::from_iter_values(
            rows.iter().map(|r| r.scene_id.as_str()),
        )),
        Arc::new(StringArray::from_iter_values(
            rows.iter().map(|r| r.scene_hash.as_str()),
        )),
        Arc::new(StringArray::from_iter_values(
            rows.iter().map(|r| r.task.as_str()),
        )),
        Arc::new(UInt64Array::from_iter_values(rows.iter().map(|r| r.seed))),
        Arc::new(Float32Array::from_iter_values(rows.iter().map(|r| r.noise))),
        Arc::new(Float32Array::from_iter_values(
            rows.iter().map(|r| r.demo_r),
        )),
        Arc::new(Float32Array::from_iter_values(
            rows.iter().map(|r| r.exec_r),
        )),
        Arc::new(UInt8Array::from_iter_values(rows.iter().map(|r| r.bucket))),
        Arc::new(UInt16Array::from_iter_values(rows.iter().map(|r| r.height))),
        Arc::new(UInt16Array::from_iter_values(rows.iter().map(|r| r.width))),
        u8_list(rows, |r| &r.ref_actions)?,
        pose_list(rows, |r| &r.ref_poses)?,
        binary(rows, |r| &r.ref_images)?,
        u8_list(rows, |r| &r.path_actions)?,
        pose_list(rows, |r| &r.path_poses)?,
        Arc::new(BooleanArray::from(
            rows.iter().map(|r| r.homing).collect::<Vec<_>>(),
        )),
        Arc::new(pose_array(rows.iter().flat_map(|r| r.walk_start).collect())),
        f64x3(|r| r.start_world),
        f64x3(|r| r.goal_world),
        binary(rows, |r| &r.obs_images)?,
        u8_list(rows, |r| &r.actions)?,
        u8_list(rows, |r| &r.good)?,
        pose_list(rows, |r| &r.poses)?,
        {
            let off = offsets(rows, |r| r.collisions.len())?;
            let values: Vec<bool> = rows
                .iter()
                .flat_map(|r| r.collisions.iter().copied())
                .collect();
            Arc::new(ListArray::new(
                item(DataType::Boolean),
                off,
                Arc::new(BooleanArray::from(values)),
                None,
            ))
        },
    ];
    RecordBatch::try_new(schema(), columns).map_err(|e| ShardError::Schema(e.to_string()))
}

/// Options of the Parquet writer.
#[derive(Clone, Debug)]
pub struct WriteOptions {
    /// Episodes per row group (the unit a streaming reader decodes).
    pub row_group_episodes: usize,
    /// zstd level.
    pub zstd_level: i32,
    /// Footer key-value metadata (in addition to the schema version and
    /// image layout, which are always written).
    pub metadata: Vec<(String, String)>,
}

impl Default for WriteOptions {
    fn default() -> Self {
        Self {
            row_group_episodes: 16,
            zstd_level: 3,
            metadata: Vec::new(),
        }
    }
}

fn parquet_err(path: &Path) -> impl Fn(parquet::errors::ParquetError) -> ShardError + '_ {
    move |e| ShardError::Parquet {
        message: e.to_string(),
        path: path.to_path_buf(),
    }
}

/// Encode episodes as Parquet bytes (deterministic for the same input).
pub fn encode(
    rows: &[EpisodeRecord],
    opts: &WriteOptions,
    label: &Path,
) -> Result<Vec<u8>, ShardError> {
    let mut kv = vec![
        KeyValue::new(meta_keys::SCHEMA.to_string(), SCHEMA_VERSION.to_string()),
        KeyValue::new(
            meta_keys::IMAGE_LAYOUT.to_string(),
            IMAGE_LAYOUT.to_string(),
        ),
    ];
    kv.extend(
        opts.metadata
            .iter()
            .map(|(k, v)| KeyValue::new(k.clone(), v.clone())),
    );
    let mut props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(
            ZstdLevel::try_new(opts.zstd_level).map_err(parquet_err(label))?,
        ))
        .set_max_row_group_row_count(Some(opts.row_group_episodes.max(1)))
        .set_created_by(format!("rpf-datagen {}", env!("CARGO_PKG_VERSION")))
        .set_key_value_metadata(Some(kv));
    for col in ["ref_images", "obs_images"] {
        props = props
            .set_column_dictionary_enabled(ColumnPath::from(col), false)
            .set_column_statistics_enabled(ColumnPath::from(col), EnabledStatistics::None);
    }
    let mut out = Vec::new();
    {
        let mut w = ArrowWriter::try_new(&mut out, schema(), Some(props.build()))
            .map_err(parquet_err(label))?;
        for chunk in rows.chunks(opts.row_group_episodes.max(1)) {
            let batch = to_batch(chunk)?;
            w.write(&batch).map_err(parquet_err(label))?;
            w.flush().map_err(parquet_err(label))?;
        }
        w.close().map_err(parquet_err(label))?;
    }
    Ok(out)
}

fn col<'a, T: 'static>(
    batch: &'a RecordBatch,
    name: &str,
    path: &Path,
) -> Result<&'a T, ShardError> {
    batch
        .column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<T>())
        .ok_or_else(|| ShardError::Parquet {
            message: format!("column {name:?} is missing or has the wrong type"),
            path: path.to_path_buf(),
        })
}

/// The error of a value of column `name` whose items are not of the
/// schema's type.
fn item_err(name: &str, path: &Path) -> ShardError {
    ShardError::Parquet {
        message: format!("the items of column {name:?} have the wrong type"),
        path: path.to_path_buf(),
    }
}

fn list_u8(l: &ListArray, i: usize, name: &str, path: &Path) -> Result<Vec<u8>, ShardError> {
    let v = l.value(i);
    v.as_any()
        .downcast_ref::<UInt8Array>()
        .map(|a| a.values().to_vec())
        .ok_or_else(|| item_err(name, path))
}

fn list_bool(l: &ListArray, i: usize, name: &str, path: &Path) -> Result<Vec<bool>, ShardError> {
    let v = l.value(i);
    v.as_any()
        .downcast_ref::<BooleanArray>()
        .map(|b| (0..b.len()).map(|k| b.value(k)).collect())
        .ok_or_else(|| item_err(name, path))
}

fn list_pose(
    l: &ListArray,
    i: usize,
    name: &str,
    path: &Path,
) -> Result<Vec<[f32; 3]>, ShardError> {
    let v = l.value(i);
    let fsl = v
        .as_any()
        .downcast_ref::<FixedSizeListArray>()
        .ok_or_else(|| item_err(name, path))?;
    let vals = fsl.values();
    let f = vals
        .as_any()
        .downcast_ref::<Float32Array>()
        .ok_or_else(|| item_err(name, path))?;
    let off = fsl.offset() * 3;
    let s = &f.values()[off..off + fsl.len() * 3];
    Ok(s.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

fn fsl_f32(
    a: &FixedSizeListArray,
    i: usize,
    name: &str,
    path: &Path,
) -> Result<[f32; 3], ShardError> {
    let v = a.value(i);
    let f = v.as_any().downcast_ref::<Float32Array>();
    f.map(|f| [f.value(0), f.value(1), f.value(2)])
        .ok_or_else(|| item_err(name, path))
}

fn fsl_f64(
    a: &FixedSizeListArray,
    i: usize,
    name: &str,
    path: &Path,
) -> Result<[f64; 3], ShardError> {
    let v = a.value(i);
    let f = v.as_any().downcast_ref::<Float64Array>();
    f.map(|f| [f.value(0), f.value(1), f.value(2)])
        .ok_or_else(|| item_err(name, path))
}

/// Decode the episodes of one record batch.
pub fn from_batch(batch: &RecordBatch, path: &Path) -> Result<Vec<EpisodeRecord>, ShardError> {
    let episode = col::<UInt64Array>(batch, "episode", path)?;
    let scene_id = col::<StringArray>(batch, "scene_id", path)?;
    let scene_hash = col::<StringArray>(batch, "scene_hash", path)?;
    let task = col::<StringArray>(batch, "task", path)?;
    let seed = col::<UInt64Array>(batch, "seed", path)?;
    let noise = col::<Float32Array>(batch, "noise", path)?;
    let demo_r = col::<Float32Array>(batch, "demo_r", path)?;
    let exec_r = col::<Float32Array>(batch, "exec_r", path)?;
    let bucket = col::<UInt8Array>(batch, "bucket", path)?;
    let height = col::<UInt16Array>(batch, "height", path)?;
    let width = col::<UInt16Array>(batch, "width", path)?;
    let ref_actions = col::<ListArray>(batch, "ref_actions", path)?;
    let ref_poses = col::<ListArray>(batch, "ref_poses", path)?;
    let ref_images = col::<BinaryArray>(batch, "ref_images", path)?;
    let path_actions = col::<ListArray>(batch, "path_actions", path)?;
    let path_poses = col::<ListArray>(batch, "path_poses", path)?;
    let homing = col::<BooleanArray>(batch, "homing", path)?;
    let walk_start = col::<FixedSizeListArray>(batch, "walk_start", path)?;
    let start_world = col::<FixedSizeListArray>(batch, "start_world", path)?;
    let goal_world = col::<FixedSizeListArray>(batch, "goal_world", path)?;
    let obs_images = col::<BinaryArray>(batch, "obs_images", path)?;
    let actions = col::<ListArray>(batch, "actions", path)?;
    let good = col::<ListArray>(batch, "good", path)?;
    let poses = col::<ListArray>(batch, "poses", path)?;
    let collisions = col::<ListArray>(batch, "collisions", path)?;
    let mut out = Vec::with_capacity(batch.num_rows());
    for i in 0..batch.num_rows() {
        let r = EpisodeRecord {
            episode: episode.value(i),
            scene_id: scene_id.value(i).to_string(),
            scene_hash: scene_hash.value(i).to_string(),
            task: task.value(i).to_string(),
            seed: seed.value(i),
            noise: noise.value(i),
            demo_r: demo_r.value(i),
            exec_r: exec_r.value(i),
            bucket: bucket.value(i),
            height: height.value(i),
            width: width.value(i),
            ref_actions: list_u8(ref_actions, i, "ref_actions", path)?,
            ref_poses: list_pose(ref_poses, i, "ref_poses", path)?,
            ref_images: ref_images.value(i).to_vec(),
            path_actions: list_u8(path_actions, i, "path_actions", path)?,
            path_poses: list_pose(path_poses, i, "path_poses", path)?,
            homing: homing.value(i),
            walk_start: fsl_f32(walk_start, i, "walk_start", path)?,
            start_world: fsl_f64(start_world, i, "start_world", path)?,
            goal_world: fsl_f64(goal_world, i, "goal_world", path)?,
            obs_images: obs_images.value(i).to_vec(),
            actions: list_u8(actions, i, "actions", path)?,
            good: list_u8(good, i, "good", path)?,
            poses: list_pose(poses, i, "poses", path)?,
            collisions: list_bool(collisions, i, "collisions", path)?,
        };
        r.check().map_err(|m| ShardError::Parquet {
            message: m,
            path: path.to_path_buf(),
        })?;
        out.push(r);
    }
    Ok(out)
}

/// A streaming reader over a shard's row groups.
pub struct ShardReader {
    path: PathBuf,
    inner: parquet::arrow::arrow_reader::ParquetRecordBatchReader,
    /// Footer key-value metadata.
    pub metadata: Vec<(String, String)>,
    /// Number of episodes in the shard.
    pub rows: u64,
}

impl std::fmt::Debug for ShardReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ShardReader")
            .field("path", &self.path)
            .field("rows", &self.rows)
            .finish()
    }
}

impl ShardReader {
    /// Open a shard; checks the schema version.
    pub fn open(path: &Path) -> Result<Self, ShardError> {
        let file = File::open(path).map_err(rpf_core::fsio::io_error("opening shard", path))?;
        Self::from_file(file, path)
    }

    fn from_file(file: File, path: &Path) -> Result<Self, ShardError> {
        let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(parquet_err(path))?;
        let md = builder.metadata().clone();
        // Parquet's key-value metadata and each of its values are optional;
        // an absent one is no entry (the schema check below then refuses the file).
        let metadata: Vec<(String, String)> = md
            .file_metadata()
            .key_value_metadata()
            .into_iter()
            .flatten()
            .filter_map(|k| Some((k.key.clone(), k.value.clone()?)))
            .collect();
        let version = metadata
            .iter()
            .find(|(k, _)| k == meta_keys::SCHEMA)
            .map(|(_, v)| v.as_str());
        if version != Some(SCHEMA_VERSION.to_string().as_str()) {
            return Err(ShardError::Parquet {
                message: format!("schema version {version:?} is not {SCHEMA_VERSION}"),
                path: path.to_path_buf(),
            });
        }
        let rg = md
            .row_groups()
            .first()
            .map(|r| r.num_rows() as usize)
            .unwrap_or(1)
            .max(1);
        let rows = md.file_metadata().num_rows() as u64;
        let inner = builder
            .with_batch_size(rg)
            .build()
            .map_err(parquet_err(path))?;
        Ok(Self {
            path: path.to_path_buf(),
            inner,
            metadata,
            rows,
        })
    }

    /// Value of a footer metadata key.
    pub fn meta(&self, key: &str) -> Option<&str> {
        self.metadata
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }
}

impl Iterator for ShardReader {
    type Item = Result<Vec<EpisodeRecord>, ShardError>;

    fn next(&mut self) -> Option<Self::Item> {
        let batch = self.inner.next()?;
        Some(
            batch
                .map_err(|e| ShardError::Parquet {
                    message: e.to_string(),
                    path: self.path.clone(),
                })
                .and_then(|b| from_batch(&b, &self.path)),
        )
    }
}

/// Read every episode of a shard.
pub fn read_all(path: &Path) -> Result<Vec<EpisodeRecord>, ShardError> {
    let mut out = Vec::new();
    for chunk in ShardReader::open(path)? {
        out.extend(chunk?);
    }
    Ok(out)
}
