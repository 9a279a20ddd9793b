//! `rpf bench datagen`: end-to-end dataset making throughput of a config
//! on a few of its houses, in a scratch directory.

use std::fmt;

use crate::config::{DatagenConfig, Lengths};
use crate::error::DatagenError;
use crate::policy::Behaviour;
use crate::run::{self, RunOptions};

/// What one datagen benchmark measured.
#[derive(Clone, Debug)]
pub struct DatagenBench {
    /// Episodes made.
    pub episodes: u64,
    /// Bytes of shards written.
    pub bytes: u64,
    /// Seconds of episode making (house generation excluded).
    pub seconds: f64,
    /// Camera, reference length and steps of the config.
    pub config: DatagenConfig,
    /// Worker threads.
    pub threads: usize,
}

/// Make `houses` x `shards` shards of `cfg` with the expert behaviour in a
/// temporary directory (removed afterwards). Houses are generated first so
/// that only episode making is timed.
pub fn bench(
    mut cfg: DatagenConfig,
    houses: u32,
    shards: u32,
) -> Result<DatagenBench, DatagenError> {
    cfg.houses = houses.into();
    cfg.shards_per_house = shards;
    let tmp = std::env::temp_dir().join(format!("rpf-bench-datagen-{}", std::process::id()));
    cfg.scenes = tmp.join("scenes");
    let opts = RunOptions {
        datasets: tmp.join("datasets"),
        manifests: tmp.join("manifests"),
        ..RunOptions::default()
    };
    let behaviour = Behaviour::expert(cfg.behaviour.random_action_rate);
    let result =
        run::plan(&cfg, &behaviour).and_then(|_| run::run(&cfg, &behaviour, &opts, &|_| {}));
    // A scratch directory: failing to remove it loses nothing.
    let _ = std::fs::remove_dir_all(&tmp);
    let report = result?;
    Ok(DatagenBench {
        episodes: report.episodes,
        bytes: report.bytes,
        seconds: report.seconds,
        config: cfg,
        threads: rayon::current_num_threads(),
    })
}

impl fmt::Display for DatagenBench {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let c = &self.config;
        writeln!(
            f,
            "datagen: {:.1} episodes/s",
            self.episodes as f64 / self.seconds
        )?;
        write!(
            f,
            "  {:.1} MB/s written, {:.0} bytes per episode ({} episodes, {}x{}, J = {}, T = {}, {} threads)",
            self.bytes as f64 / 1e6 / self.seconds,
            self.bytes as f64 / self.episodes.max(1) as f64,
            self.episodes,
            c.camera.width,
            c.camera.height,
            c.episodes.j,
            match c.episodes.j {
                Lengths::One(j) => c.steps(j).to_string(),
                Lengths::Mix(_) => "ceil(4 J / 3)".to_string(),
            },
            self.threads
        )
    }
}
