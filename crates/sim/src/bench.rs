//! The benchmark of this crate, printed by `rpf bench expert`: navigation
//! grid and lattice construction, expert searches, geodesic fields, good
//! action look-ups and episode sampling on generated houses.

use std::fmt;
use std::time::Instant;

use rayon::prelude::*;
use rpf_core::Pose;
use rpf_scenes::{NavConfig, NavGrid, Split, house};

use crate::action::Action;
use crate::episode::{ClearanceBucket, EpisodeConfig, Sampler, Task};
use crate::error::SimError;
use crate::expert::CostField;
use crate::geodesic::GeodesicField;
use crate::lattice::Lattice;
use crate::metrics::EpisodeMetrics;
use crate::rollout::{ExpertPolicy, Simulator};
use crate::world::World;

/// What to measure.
#[derive(Clone, Copy, Debug)]
pub struct ExpertBenchOptions {
    /// Houses (train split, from index 0).
    pub houses: u32,
    /// Episodes sampled per house.
    pub episodes: u64,
    /// Task of the sampled episodes.
    pub task: Task,
    /// Clearance bucket of the sampled episodes.
    pub bucket: ClearanceBucket,
}

/// The figures of one house.
#[derive(Clone, Debug)]
pub struct ExpertBenchRow {
    /// Scene id.
    pub house: String,
    /// Lattice cells and (cell, heading) states.
    pub cells: usize,
    /// Lattice states.
    pub states: usize,
    /// Milliseconds per navigation grid, lattice, full search, search
    /// bounded to 30 actions, geodesic field.
    pub grid_ms: f64,
    /// See `grid_ms`.
    pub lattice_ms: f64,
    /// See `grid_ms`.
    pub search_ms: f64,
    /// See `grid_ms`.
    pub bounded_ms: f64,
    /// See `grid_ms`.
    pub geodesic_ms: f64,
    /// Two geodesic distances of one goal (a far point and the goal), by
    /// the stopped search the metrics use.
    pub distances_ms: f64,
    /// Good-action look-ups per second on one core.
    pub labels_per_s: f64,
    /// Episodes sampled per second on one core and on every thread.
    pub episodes_per_s_1: f64,
    /// See `episodes_per_s_1`.
    pub episodes_per_s_n: f64,
    /// Milliseconds of an environment's episode apart from rendering, on
    /// one core: the episode sampled with a lazy execution field, T random
    /// actions executed with the episode's noise and labelled at each pose
    /// (the field extended as far as they need), the metrics' two
    /// geodesic distances.
    pub env_episode_ms: f64,
    /// Goals drawn and starts tried per sampled episode.
    pub goals_per_episode: f64,
    /// See `goals_per_episode`.
    pub starts_per_episode: f64,
}

/// The header line of [`ExpertBenchRow`]'s display with `threads` threads.
pub fn expert_header(threads: usize) -> String {
    format!(
        "house      cells  states   grid ms  lattice ms  search ms  bounded ms  geodesic ms  2 distances ms  \
         labels/s (1 core)  episodes/s (1 core)  episodes/s ({threads} threads)  env episode ms  goals/ep  starts/ep"
    )
}

fn ms(t: Instant, n: f64) -> f64 {
    t.elapsed().as_secs_f64() * 1e3 / n
}

/// Measure one generated training house.
pub fn expert_house(index: u32, o: &ExpertBenchOptions) -> Result<ExpertBenchRow, SimError> {
    let threads = rayon::current_num_threads();
    let files = house::generate_house(Split::Train, index)?;
    let scene = rpf_scenes::format::load_from(&files)?;
    let reps = 5;
    let t = Instant::now();
    for _ in 0..reps {
        std::hint::black_box(NavGrid::build(
            &scene,
            &scene.variant(0.5),
            &NavConfig::default(),
        ));
    }
    let grid_ms = ms(t, f64::from(reps));
    let world = World::build(&scene, 0.5);
    let t = Instant::now();
    for _ in 0..reps {
        std::hint::black_box(Lattice::build(&world.grid));
    }
    let lattice_ms = ms(t, f64::from(reps));
    let mut rng = rpf_core::Stream::derive("rpf bench expert", &[u64::from(index)]);
    let goals: Vec<(f64, f64)> = (0..20)
        .filter_map(|_| world.grid.sample_free(&mut rng, 0.3))
        .collect();
    let n = goals.len() as f64;
    let mut field = CostField::new();
    let t = Instant::now();
    for g in &goals {
        world.cost_field_into(*g, &mut field)?;
    }
    let search_ms = ms(t, n);
    let t = Instant::now();
    for g in &goals {
        world.cost_field_bounded_into(*g, 30, &mut field)?;
    }
    let bounded_ms = ms(t, n);
    let mut geo = GeodesicField::default();
    let t = Instant::now();
    for g in &goals {
        world.geodesic_field_into(*g, &mut geo)?;
    }
    let geodesic_ms = ms(t, n);
    // What the metrics pay instead: two distances (another goal, far
    // away, and the goal itself), the search stopped once they are known.
    let t = Instant::now();
    for (i, g) in goals.iter().enumerate() {
        let other = goals[(i + 1) % goals.len()];
        std::hint::black_box(world.geodesic_distances(*g, &[other, *g], &mut geo)?);
    }
    let distances_ms = ms(t, n);
    // Good-action look-ups at random navigable poses.
    let first = goals.first().copied().ok_or_else(|| SimError::BadConfig {
        message: "no free goal found".into(),
        scene: scene.meta.id.clone(),
    })?;
    world.cost_field_into(first, &mut field)?;
    let expert = world.expert(&field)?;
    let poses: Vec<Pose> = (0..100_000)
        .filter_map(|_| world.grid.sample_pose(&mut rng, 0.15))
        .collect();
    let t = Instant::now();
    let mut hits = 0u32;
    for p in &poses {
        hits += expert.good_actions(p).len();
    }
    std::hint::black_box(hits);
    let labels_per_s = poses.len() as f64 / t.elapsed().as_secs_f64();
    let mut config = EpisodeConfig::base(o.task);
    config.bucket = o.bucket;
    let t = Instant::now();
    let mut sampler = Sampler::new(&world, &world, config)?;
    let (mut goals_drawn, mut starts_tried) = (0u64, 0u64);
    for seed in 0..o.episodes {
        let (_, stats) = sampler.sample(seed)?;
        goals_drawn += u64::from(stats.goals);
        starts_tried += u64::from(stats.starts);
    }
    let episodes_per_s_1 = o.episodes as f64 / t.elapsed().as_secs_f64();
    let t = Instant::now();
    let chunk = o.episodes.div_ceil(threads as u64).max(1);
    let starts: Vec<u64> = (0..o.episodes).step_by(chunk as usize).collect();
    starts
        .into_par_iter()
        .try_for_each(|first| -> Result<(), SimError> {
            let mut sampler = Sampler::new(&world, &world, config)?;
            for seed in first..(first + chunk).min(o.episodes) {
                sampler.sample(seed)?;
            }
            Ok(())
        })?;
    let episodes_per_s_n = o.episodes as f64 / t.elapsed().as_secs_f64();
    let env_episode_ms = env_episodes(&world, config, o.episodes)?;
    Ok(ExpertBenchRow {
        house: scene.meta.id.clone(),
        cells: world.lattice.cell_count(),
        states: world.lattice.state_count(),
        grid_ms,
        lattice_ms,
        search_ms,
        bounded_ms,
        geodesic_ms,
        distances_ms,
        labels_per_s,
        episodes_per_s_1,
        episodes_per_s_n,
        env_episode_ms,
        goals_per_episode: goals_drawn as f64 / o.episodes as f64,
        starts_per_episode: starts_tried as f64 / o.episodes as f64,
    })
}

/// Mean milliseconds of `n` environment episodes without rendering (see
/// [`ExpertBenchRow::env_episode_ms`]), as the Python environment runs
/// them: one sampler and one field and geodesic buffer kept across
/// episodes.
fn env_episodes(world: &World, config: EpisodeConfig, n: u64) -> Result<f64, SimError> {
    let mut sampler = Sampler::new(world, world, config)?.with_lazy_exec_field(true);
    let mut geodesic = GeodesicField::default();
    let mut field = CostField::new();
    let mut actions = rpf_core::Stream::derive("rpf bench env episodes", &[]);
    let t = Instant::now();
    for seed in 0..n {
        let (episode, _) = sampler.sample(seed)?;
        sampler.swap_exec_field(&mut field);
        let mut run = Simulator::for_episode(world, &episode)?;
        world.ensure_expert_at(&mut field, &run.state().pose)?;
        let mut expert = ExpertPolicy::new(world.expert(&field)?, episode.noise_seed);
        std::hint::black_box(expert.act(&run.state().pose));
        let mut ties = expert.into_ties();
        for _ in 0..episode.t {
            run.step(Action::from_code(actions.index(4) as u8)?);
            world.ensure_expert_at(&mut field, &run.state().pose)?;
            let mut expert = ExpertPolicy::resume(world.expert(&field)?, ties);
            std::hint::black_box(expert.act(&run.state().pose));
            ties = expert.into_ties();
        }
        let goal = (episode.goal.x, episode.goal.y);
        std::hint::black_box(EpisodeMetrics::of_rollout_to(
            world,
            goal,
            &episode.start,
            run.rollout(),
            &mut geodesic,
        )?);
    }
    Ok(ms(t, n as f64))
}

impl fmt::Display for ExpertBenchRow {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:<10} {:>5}  {:>6}  {:>7.2}  {:>10.2}  {:>9.2}  {:>10.2}  {:>11.2}  {:>14.2}  {:>17.0}  {:>19.0}  {:>19.0}  {:>14.2}  {:>8.2}  {:>9.2}",
            self.house,
            self.cells,
            self.states,
            self.grid_ms,
            self.lattice_ms,
            self.search_ms,
            self.bounded_ms,
            self.geodesic_ms,
            self.distances_ms,
            self.labels_per_s,
            self.episodes_per_s_1,
            self.episodes_per_s_n,
            self.env_episode_ms,
            self.goals_per_episode,
            self.starts_per_episode
        )
    }
}
