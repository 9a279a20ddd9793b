//! Streaming training data: a deterministic, resumable order over the
//! shards of a dataset manifest, read in a background thread with bounded
//! prefetch, and batches of episodes of varying J and T.
//!
//! # Order
//!
//! Epoch `e` visits the shards in a permutation drawn from
//! `Stream::derive("rpf-train shard order v1", [seed, e])`. Consecutive runs
//! of `window_shards` shards of that permutation form the windows of the
//! epoch; window `w` is loaded whole (every shard's content hash checked
//! against the manifest before it is decoded), and its episodes (in shard
//! order, then row order) are shuffled with
//! `Stream::derive("rpf-train window shuffle v1", [seed, e, w])`. The
//! training stream is the concatenation of the shuffled windows, epoch
//! after epoch; batches are consecutive runs of it, so a batch may span two
//! windows or two epochs.
//!
//! # Cursor and memory
//!
//! The [`Cursor`] `(epoch, window, position)` names the next episode.
//! Resuming reloads that window and skips `position` episodes: the stream
//! continues exactly. A background thread decodes the next window while
//! the current one is consumed and hands it over through a rendezvous
//! channel, so at most two windows of decoded episodes are held at any
//! time (the one being consumed, whose episodes are released as they are
//! batched, and the next), whatever the size of the dataset.
//!
//! A frozen-phi run needs no pixels, only the images' content keys that
//! its feature cache is indexed by. Its stream ([`EpisodeStream::keyed`])
//! reads each shard once (hash checked, decoded), replaces every image by
//! its key ([`ImageKeys`]) and keeps the shard so in memory for the rest of
//! the run, 32 bytes an image instead of its pixels (12 KB at 64x64, 70
//! images in an episode of J = 30, T = 40): later epochs neither
//! read, decompress nor hash again, and the batches are the same ones.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use rpf_core::fsio::FsError;
use rpf_core::{ContentHash, ImageSize, Pose, Stream};
use rpf_model::{EpisodeBatch, ImageKey, PathSpec, image_key};
use rpf_shards::{DatasetManifest, EpisodeRecord, ShardEntry, ShardError, ShardReader, shard_path};
use serde::{Deserialize, Serialize};

use crate::error::TrainError;

/// Label of the per-epoch shard permutation stream.
pub const SHARD_ORDER_STREAM: &str = "rpf-train shard order v1";
/// Label of the per-window episode shuffle stream.
pub const WINDOW_SHUFFLE_STREAM: &str = "rpf-train window shuffle v1";

/// Position of the next episode in the training stream.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cursor {
    /// Epoch (pass over the dataset).
    pub epoch: u64,
    /// Window within the epoch.
    pub window: u64,
    /// Episodes of the window already consumed.
    pub position: u64,
}

/// The data order of a dataset: which shards form each window of each
/// epoch, and how each window's episodes are shuffled.
#[derive(Clone, Debug)]
pub struct DataOrder {
    seed: u64,
    shards: Vec<ShardEntry>,
    window_shards: usize,
}

impl DataOrder {
    /// The order of `shards` (a manifest's, in manifest order) for `seed`
    /// with windows of `window_shards` shards.
    pub fn new(seed: u64, shards: Vec<ShardEntry>, window_shards: usize) -> Self {
        Self {
            seed,
            shards,
            window_shards: window_shards.max(1),
        }
    }

    /// Windows per epoch.
    pub fn windows(&self) -> u64 {
        self.shards.len().div_ceil(self.window_shards) as u64
    }

    /// The permutation of shard positions (indices into the manifest's
    /// shard list) of an epoch.
    pub fn shard_order(&self, epoch: u64) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.shards.len()).collect();
        Stream::derive(SHARD_ORDER_STREAM, &[self.seed, epoch]).shuffle(&mut order);
        order
    }

    /// The manifest entries of a window, in load order.
    pub fn window_entries(&self, epoch: u64, window: u64) -> Vec<ShardEntry> {
        let order = self.shard_order(epoch);
        let start = (window as usize).saturating_mul(self.window_shards);
        order
            .iter()
            .skip(start)
            .take(self.window_shards)
            .map(|&i| self.shards[i].clone())
            .collect()
    }

    /// The shuffle stream of a window (its state is what a checkpoint
    /// records as the data RNG state).
    pub fn shuffle_stream(&self, epoch: u64, window: u64) -> Stream {
        Stream::derive(WINDOW_SHUFFLE_STREAM, &[self.seed, epoch, window])
    }

    /// The order in which a window's `n` episodes are consumed.
    pub fn episode_order(&self, epoch: u64, window: u64, n: usize) -> Vec<usize> {
        let mut order: Vec<usize> = (0..n).collect();
        self.shuffle_stream(epoch, window).shuffle(&mut order);
        order
    }

    /// Episodes per epoch (from the manifest's row counts).
    pub fn episodes_per_epoch(&self) -> u64 {
        self.shards.iter().map(|s| s.rows).sum()
    }
}

/// Read one shard: check its content hash against the manifest entry,
/// decode its row groups, check the row count and image size.
pub fn read_shard(
    dataset_dir: &Path,
    dataset: &str,
    entry: &ShardEntry,
    image: ImageSize,
    stop: &AtomicBool,
) -> Result<Vec<EpisodeRecord>, TrainError> {
    let path = shard_path(dataset_dir, &entry.key);
    let shard_err = |source: ShardError| TrainError::Shard {
        dataset: dataset.to_string(),
        index: entry.index,
        source: Box::new(source),
    };
    let found = rpf_core::fsio::hash_file(&path).map_err(|e| shard_err(e.into()))?;
    if found != entry.file_hash {
        return Err(shard_err(
            FsError::HashMismatch {
                path,
                expected: entry.file_hash,
                found,
            }
            .into(),
        ));
    }
    let reader = ShardReader::open(&path).map_err(shard_err)?;
    let mut out = Vec::with_capacity(reader.rows as usize);
    for group in reader {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let group = group.map_err(shard_err)?;
        for r in &group {
            image
                .expect("the model", r.image_size())
                .map_err(|source| TrainError::Resolution {
                    dataset: dataset.to_string(),
                    source,
                    path: path.clone(),
                })?;
        }
        out.extend(group);
    }
    if !stop.load(Ordering::Relaxed) && out.len() as u64 != entry.rows {
        return Err(shard_err(ShardError::Parquet {
            message: format!("{} episodes, the manifest says {}", out.len(), entry.rows),
            path,
        }));
    }
    Ok(out)
}

/// The content keys of an episode's images ([`image_key`] of each), what a
/// frozen-phi stream keeps of them.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ImageKeys {
    /// One per reference image.
    pub reference: Vec<ImageKey>,
    /// One per observation.
    pub observations: Vec<ImageKey>,
}

impl ImageKeys {
    /// The keys of `record`'s images.
    pub fn of(record: &EpisodeRecord) -> Self {
        let il = (usize::from(record.height) * usize::from(record.width) * 3).max(1);
        let keys = |images: &[u8]| images.chunks_exact(il).map(image_key).collect();
        Self {
            reference: keys(&record.ref_images),
            observations: keys(&record.obs_images),
        }
    }
}

/// Replace the images of `record` by their keys.
pub fn keyed(mut record: EpisodeRecord) -> (EpisodeRecord, ImageKeys) {
    let keys = ImageKeys::of(&record);
    record.ref_images = Vec::new();
    record.obs_images = Vec::new();
    (record, keys)
}

/// Episodes from the stream: their records, and in a keyed stream their
/// images' keys (the records' image buffers are then empty).
#[derive(Clone, Debug)]
pub struct Episodes {
    /// The records.
    pub records: Vec<EpisodeRecord>,
    /// One per record, in a keyed stream.
    pub keys: Option<Vec<ImageKeys>>,
}

/// An episode of a window.
type Item = (EpisodeRecord, Option<ImageKeys>);

/// A loaded, shuffled window.
#[derive(Debug)]
struct Window {
    epoch: u64,
    window: u64,
    episodes: Vec<Item>,
}

/// The keyed shards read so far, by file hash.
type Memo = HashMap<ContentHash, Arc<Vec<(EpisodeRecord, ImageKeys)>>>;

/// Where the shards of a dataset are and what they must hold.
#[derive(Clone, Debug)]
pub struct DatasetSource {
    /// Dataset name (the manifest's).
    pub name: String,
    /// The root of datasets: a shard of dataset `d` is under `<datasets>/<d>`
    /// (`d` is the manifest's name, or the shard's own dataset in an
    /// aggregate manifest).
    pub datasets: PathBuf,
    /// The size of the images the model takes.
    pub image: ImageSize,
}

impl DatasetSource {
    /// The source of a manifest's shards under `datasets`.
    pub fn new(manifest: &DatasetManifest, datasets: &Path, image: ImageSize) -> Self {
        Self {
            name: manifest.name.clone(),
            datasets: datasets.to_path_buf(),
            image,
        }
    }

    /// The dataset name and directory holding `entry`.
    pub fn locate<'a>(&'a self, entry: &'a ShardEntry) -> (&'a str, PathBuf) {
        let name = entry.dataset_name(&self.name);
        (name, self.datasets.join(name))
    }
}

fn load_window(
    order: &DataOrder,
    source: &DatasetSource,
    epoch: u64,
    window: u64,
    stop: &AtomicBool,
    memo: Option<&mut Memo>,
) -> Result<Window, TrainError> {
    let mut all: Vec<Item> = Vec::new();
    match memo {
        None => {
            for entry in order.window_entries(epoch, window) {
                let (name, dir) = source.locate(&entry);
                let records = read_shard(&dir, name, &entry, source.image, stop)?;
                all.extend(records.into_iter().map(|r| (r, None)));
            }
        }
        Some(memo) => {
            for entry in order.window_entries(epoch, window) {
                let shard = match memo.get(&entry.file_hash) {
                    Some(shard) => shard.clone(),
                    None => {
                        let (name, dir) = source.locate(&entry);
                        let records = read_shard(&dir, name, &entry, source.image, stop)?;
                        let shard = Arc::new(records.into_iter().map(keyed).collect::<Vec<_>>());
                        // A shard cut short by a stop is not kept.
                        if !stop.load(Ordering::Relaxed) {
                            memo.insert(entry.file_hash, shard.clone());
                        }
                        shard
                    }
                };
                all.extend(shard.iter().map(|(r, k)| (r.clone(), Some(k.clone()))));
            }
        }
    }
    let mut slots: Vec<Option<Item>> = all.into_iter().map(Some).collect();
    let episodes = order
        .episode_order(epoch, window, slots.len())
        .into_iter()
        .filter_map(|i| slots[i].take())
        .collect();
    Ok(Window {
        epoch,
        window,
        episodes,
    })
}

fn producer(
    order: DataOrder,
    source: DatasetSource,
    start: Cursor,
    tx: SyncSender<Result<Window, TrainError>>,
    stop: Arc<AtomicBool>,
    keyed: bool,
) {
    let windows = order.windows();
    let (mut epoch, mut window) = (start.epoch, start.window);
    let mut memo = keyed.then(Memo::new);
    while !stop.load(Ordering::Relaxed) {
        if window >= windows {
            epoch += 1;
            window = 0;
            continue;
        }
        let w = load_window(&order, &source, epoch, window, &stop, memo.as_mut());
        let failed = w.is_err();
        if tx.send(w).is_err() || failed {
            return;
        }
        window += 1;
    }
}

/// The training stream: episodes in the data order from a cursor, with
/// the next window read in a background thread.
#[derive(Debug)]
pub struct EpisodeStream {
    order: DataOrder,
    rx: Option<Receiver<Result<Window, TrainError>>>,
    worker: Option<JoinHandle<()>>,
    stop: Arc<AtomicBool>,
    current: Option<Window>,
    /// Next episode.
    cursor: Cursor,
    skip: u64,
}

impl EpisodeStream {
    /// Start streaming at `cursor`. Fails if the dataset has no episodes.
    pub fn start(
        order: DataOrder,
        source: DatasetSource,
        cursor: Cursor,
    ) -> Result<Self, TrainError> {
        Self::start_with(order, source, cursor, false)
    }

    /// [`Self::start`] for a frozen-phi run: the episodes come with their
    /// images' keys instead of their pixels, and each shard is read once
    /// (see the module documentation). The same episodes in the same order.
    pub fn keyed(
        order: DataOrder,
        source: DatasetSource,
        cursor: Cursor,
    ) -> Result<Self, TrainError> {
        Self::start_with(order, source, cursor, true)
    }

    fn start_with(
        order: DataOrder,
        source: DatasetSource,
        cursor: Cursor,
        keyed: bool,
    ) -> Result<Self, TrainError> {
        if order.episodes_per_epoch() == 0 {
            return Err(TrainError::Invalid {
                what: "dataset manifest",
                message: format!("dataset {} has no episodes", source.name),
                path: source.datasets.join(&source.name),
            });
        }
        let (tx, rx) = sync_channel(0);
        let stop = Arc::new(AtomicBool::new(false));
        let worker = {
            let (order, stop) = (order.clone(), stop.clone());
            std::thread::Builder::new()
                .name("rpf-train-reader".into())
                .spawn(move || producer(order, source, cursor, tx, stop, keyed))
                .map_err(|e| TrainError::Reader(e.to_string()))?
        };
        Ok(Self {
            order,
            rx: Some(rx),
            worker: Some(worker),
            stop,
            current: None,
            cursor: Cursor {
                position: 0,
                ..cursor
            },
            skip: cursor.position,
        })
    }

    /// Position of the next episode.
    pub fn cursor(&self) -> Cursor {
        let mut c = self.cursor;
        c.position += self.skip;
        c
    }

    /// The data order.
    pub fn order(&self) -> &DataOrder {
        &self.order
    }

    fn next_window(&mut self) -> Result<(), TrainError> {
        // Release the finished window before taking the next one.
        self.current = None;
        let rx = self
            .rx
            .as_ref()
            .ok_or_else(|| TrainError::Reader("stream already failed".into()))?;
        let w = match rx.recv() {
            Ok(Ok(w)) => w,
            Ok(Err(e)) => {
                self.rx = None;
                return Err(e);
            }
            Err(_) => return Err(TrainError::Reader("no window was sent".into())),
        };
        self.cursor = Cursor {
            epoch: w.epoch,
            window: w.window,
            position: 0,
        };
        self.current = Some(w);
        Ok(())
    }

    /// The next episode of the stream (its images' keys in a keyed stream).
    fn next_item(&mut self) -> Result<Item, TrainError> {
        loop {
            let needs_window = match &self.current {
                None => true,
                Some(w) => self.cursor.position as usize >= w.episodes.len(),
            };
            if needs_window {
                self.next_window()?;
                continue;
            }
            let w = self
                .current
                .as_mut()
                .ok_or_else(|| TrainError::Reader("no window".into()))?;
            let i = self.cursor.position as usize;
            let ep = std::mem::replace(&mut w.episodes[i], (empty_record(), None));
            self.cursor.position += 1;
            if self.skip > 0 {
                self.skip -= 1;
                continue;
            }
            return Ok(ep);
        }
    }

    /// The next episode of the stream.
    pub fn next_episode(&mut self) -> Result<EpisodeRecord, TrainError> {
        Ok(self.next_item()?.0)
    }

    /// The next `n` episodes.
    pub fn next_episodes(&mut self, n: usize) -> Result<Episodes, TrainError> {
        let mut records = Vec::with_capacity(n);
        let mut keys = Vec::with_capacity(n);
        for _ in 0..n {
            let (r, k) = self.next_item()?;
            records.push(r);
            keys.extend(k);
        }
        let keys = (keys.len() == records.len() && !keys.is_empty()).then_some(keys);
        Ok(Episodes { records, keys })
    }
}

impl Drop for EpisodeStream {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        self.rx = None;
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

fn empty_record() -> EpisodeRecord {
    EpisodeRecord {
        episode: 0,
        scene_id: String::new(),
        scene_hash: String::new(),
        task: String::new(),
        seed: 0,
        noise: 0.0,
        demo_r: 0.0,
        exec_r: 0.0,
        bucket: 0,
        height: 0,
        width: 0,
        ref_actions: Vec::new(),
        ref_poses: Vec::new(),
        ref_images: Vec::new(),
        path_actions: Vec::new(),
        path_poses: Vec::new(),
        homing: false,
        walk_start: [0.0; 3],
        start_world: [0.0; 3],
        goal_world: [0.0; 3],
        obs_images: Vec::new(),
        actions: Vec::new(),
        good: Vec::new(),
        poses: Vec::new(),
        collisions: Vec::new(),
    }
}

/// A model batch of episodes, padded to their longest J and T. Episodes
/// with identical references (same images and poses, e.g. several
/// roll-outs of one demonstration) share one reference, so its images are
/// encoded once.
pub fn make_batch(records: &[EpisodeRecord]) -> Result<EpisodeBatch, TrainError> {
    make_batch_with(records, None)
}

/// [`make_batch`] of a keyed stream's episodes (see [`Episodes`]): a keyed
/// batch when `keys` are given, one per record.
pub fn make_batch_with(
    records: &[EpisodeRecord],
    keys: Option<&[ImageKeys]>,
) -> Result<EpisodeBatch, TrainError> {
    let first = records
        .first()
        .ok_or_else(|| TrainError::Reader("empty batch".into()))?;
    if keys.is_some_and(|k| k.len() != records.len()) {
        return Err(TrainError::Reader(format!(
            "{} episodes with {} sets of image keys",
            records.len(),
            keys.map_or(0, <[_]>::len)
        )));
    }
    let (h, w) = (usize::from(first.height), usize::from(first.width));
    let j = records.iter().map(|r| r.ref_len()).max().unwrap_or(1);
    let t = records.iter().map(|r| r.steps()).max().unwrap_or(1);
    let mut batch = match keys {
        Some(_) => EpisodeBatch::keyed(h, w, j, t),
        None => EpisodeBatch::new(h, w, j, t),
    };
    let mut refs: Vec<(ContentHash, usize)> = Vec::new();
    for (e, r) in records.iter().enumerate() {
        let k = keys.map(|k| &k[e]);
        let key = match k {
            Some(k) => keyed_reference_key(r, k),
            None => reference_key(r),
        };
        let reference = match refs.iter().find(|(k, _)| *k == key) {
            Some(&(_, i)) => i,
            None => {
                let i = match k {
                    Some(k) => batch.push_reference_keys(&k.reference, &r.ref_poses)?,
                    None => batch.push_reference(&r.ref_images, &r.ref_poses)?,
                };
                refs.push((key, i));
                i
            }
        };
        let path = PathSpec {
            reference,
            actions: &r.path_actions,
            poses: &r.path_poses,
            homing_start: r.homing.then_some(r.walk_start),
        };
        match k {
            Some(k) => batch.push_episode_keys(path, &k.observations, &r.good, &r.actions)?,
            None => batch.push_episode(path, &r.obs_images, &r.good, &r.actions)?,
        }
    }
    Ok(batch)
}

/// The key that identifies an episode's reference (its images and poses):
/// episodes with equal keys share one reference in a batch.
pub fn reference_key(r: &EpisodeRecord) -> ContentHash {
    reference_key_of(&r.ref_images, r)
}

/// [`reference_key`] of a keyed episode: its reference images' keys stand
/// for their pixels (equal keys, equal images).
fn keyed_reference_key(r: &EpisodeRecord, keys: &ImageKeys) -> ContentHash {
    reference_key_of(keys.reference.as_flattened(), r)
}

fn reference_key_of(images: &[u8], r: &EpisodeRecord) -> ContentHash {
    let mut bytes = Vec::with_capacity(images.len() + r.ref_poses.len() * 12);
    bytes.extend_from_slice(images);
    for p in &r.ref_poses {
        for v in p {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    ContentHash::of_bytes(&bytes)
}

/// True progress along the walked path at each step: the index j of the
/// path pose nearest the robot's true pose before action t (index J is the
/// goal), with distance measured in actions: metres / 0.40 m plus the
/// heading difference / 30 deg. Ties go to the lower index.
pub fn true_progress(r: &EpisodeRecord) -> Vec<f32> {
    let s = r.start_world;
    let start = Pose::new(s[0], s[1], s[2]);
    let mut targets: Vec<Pose> = r
        .path_poses
        .iter()
        .map(|p| {
            start.compose(&Pose::new(
                f64::from(p[0]),
                f64::from(p[1]),
                f64::from(p[2]),
            ))
        })
        .collect();
    let g = r.goal_world;
    let last_heading = targets.last().map_or(g[2], |p| p.theta);
    targets.push(Pose::new(g[0], g[1], last_heading));
    let step_m = 0.40;
    let step_rad = std::f64::consts::PI / 6.0;
    r.poses
        .iter()
        .take(r.steps())
        .map(|p| {
            let mut best = (f64::INFINITY, 0usize);
            for (j, q) in targets.iter().enumerate() {
                let dx = f64::from(p[0]) - q.x;
                let dy = f64::from(p[1]) - q.y;
                let dt = rpf_core::wrap_angle(f64::from(p[2]) - q.theta).abs();
                let d = (dx * dx + dy * dy).sqrt() / step_m + dt / step_rad;
                if d < best.0 {
                    best = (d, j);
                }
            }
            best.1 as f32
        })
        .collect()
}

/// [`true_progress`] of each episode laid out `[B * T]` like a batch of
/// `steps` padded steps (0 on the padding, which no loss counts).
pub fn progress_targets(records: &[EpisodeRecord], steps: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; records.len() * steps];
    for (b, r) in records.iter().enumerate() {
        for (t, p) in true_progress(r).into_iter().enumerate().take(steps) {
            out[b * steps + t] = p;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entries(n: usize) -> Vec<ShardEntry> {
        (0..n)
            .map(|i| ShardEntry {
                index: i as u32,
                key: ContentHash::of_bytes(&[i as u8]),
                file_hash: ContentHash::of_bytes(&[i as u8, 1]),
                rows: 4,
                bytes: 0,
                scenes: Vec::new(),
                dataset: None,
            })
            .collect()
    }

    #[test]
    fn windows_cover_every_shard_once_per_epoch() {
        let o = DataOrder::new(5, entries(7), 3);
        assert_eq!(o.windows(), 3);
        for epoch in 0..3 {
            let mut seen: Vec<u32> = (0..o.windows())
                .flat_map(|w| o.window_entries(epoch, w))
                .map(|e| e.index)
                .collect();
            seen.sort_unstable();
            assert_eq!(seen, (0..7).collect::<Vec<u32>>());
        }
        assert_ne!(o.shard_order(0), o.shard_order(1));
        assert_eq!(
            o.shard_order(1),
            DataOrder::new(5, entries(7), 3).shard_order(1)
        );
        assert_ne!(
            o.shard_order(0),
            DataOrder::new(6, entries(7), 3).shard_order(0)
        );
        let mut e = o.episode_order(0, 1, 10);
        e.sort_unstable();
        assert_eq!(e, (0..10).collect::<Vec<_>>());
    }
}
