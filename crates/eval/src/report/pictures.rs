//! Top-down pictures over a world's map: noisy roll-outs of several
//! policies on one frozen episode (like the paper's Figure 4), and one
//! sampled episode with an expert and an open-loop run (`rpf scenes
//! episode --draw`). Both are drawn with the report's [`Canvas`].

use std::collections::BTreeMap;
use std::path::Path;

use rpf_core::Pose;
use rpf_scenes::{NavConfig, NavGrid, Scene};
use rpf_sim::SimError;
use rpf_sim::action::Action;
use rpf_sim::episode::Episode;
use rpf_sim::expert::{CostField, GOAL_RADIUS};
use rpf_sim::policy::Policy;
use rpf_sim::rollout::{ExpertPolicy, run_episode};
use rpf_sim::world::World;

use super::canvas::{Anchor, Canvas, Color};
use super::{legend_layout, policy_style};
use crate::error::EvalError;
use crate::manifest::EvalManifest;
use crate::run::noisy_rollouts;

/// `n` noisy roll-outs of each policy (those that support the episode) on
/// episode `index` of `m`, drawn over the execution world's map with the
/// path to walk and the goal, `px` pixels per grid cell.
pub fn trajectories(
    m: &EvalManifest,
    scenes: &BTreeMap<String, Scene>,
    index: usize,
    policies: &[&dyn Policy],
    n: usize,
    px: u32,
) -> Result<image::RgbImage, EvalError> {
    let e = m.episode(index)?;
    let mut runs = Vec::new();
    for p in policies {
        if p.supports(&e.episode) {
            runs.push((p.name(), noisy_rollouts(m, scenes, index, *p, n)?));
        }
    }
    let scene = scenes
        .get(&e.episode.scene_id)
        .ok_or_else(|| EvalError::MissingWorld {
            scene: e.episode.scene_id.clone(),
            r: e.episode.exec_r,
        })?;
    let grid = NavGrid::build(
        scene,
        &scene.variant(e.episode.exec_r),
        &NavConfig::default(),
    );
    let start = e.episode.start;
    let path: Vec<Pose> = e
        .episode
        .memory_spec()
        .path_poses
        .iter()
        .map(|p| start.compose(p))
        .chain(std::iter::once(e.episode.goal))
        .collect();
    Ok(trajectory_picture(&grid, &path, &runs, &e.episode.goal, px))
}

/// Roll-outs (world poses, per policy name) over the map: the reference
/// path dashed green, the start black, the goal amber, one colour per
/// policy, with a legend.
pub fn trajectory_picture(
    grid: &NavGrid,
    reference: &[Pose],
    runs: &[(String, Vec<Vec<Pose>>)],
    goal: &Pose,
    px: u32,
) -> image::RgbImage {
    let map = grid.map_image(px);
    let (w, h) = (map.width(), map.height());
    // The legend below the map, in as many lines as its width needs.
    let names: Vec<String> = runs.iter().map(|(n, _)| policy_style(n).0).collect();
    let (places, lines) = legend_layout(names.iter().map(String::as_str), 6.0, f64::from(w));
    let rows = u32::try_from(lines).unwrap_or(u32::MAX / 32);
    let mut c = Canvas::new(w, h + 24 + 20 * rows);
    c.image(0, 0, &map);
    let to = |p: &Pose| grid.map_pixel(p.x, p.y, px);
    let r: Vec<(f64, f64)> = reference.iter().map(to).collect();
    c.polyline(&r, [0, 140, 0], 2.0, true);
    for (name, rollouts) in runs {
        let (_, color, _) = policy_style(name);
        for ro in rollouts {
            let pts: Vec<(f64, f64)> = ro.iter().map(to).collect();
            c.polyline(&pts, color, 1.5, false);
            if let Some(&(x, y)) = pts.last() {
                c.circle(x, y, 2.5, color);
            }
        }
    }
    if let Some(s) = reference.first().map(to) {
        c.circle(s.0, s.1, 4.0, [0, 0, 0]);
    }
    let g = to(goal);
    c.circle(g.0, g.1, 5.0, [230, 170, 0]);
    for ((name, _), &(lx, line)) in runs.iter().zip(&places) {
        let (disp, color, _) = policy_style(name);
        let y = f64::from(h) + 20.0 * line as f64;
        c.rect(lx, y + 8.0, 14.0, 9.0, color, true);
        c.text(lx + 18.0, y + 17.0, &disp, 11.0, [0, 0, 0], Anchor::Start);
    }
    c.finish().1
}

/// One sampled episode on its execution world's map, `px` pixels per grid
/// cell: the reference path blue, one noisy expert run orange, one noisy
/// open-loop run of the memory's actions magenta, the start green with its
/// heading, the goal and its region red.
pub fn episode_picture(
    world: &World,
    episode: &Episode,
    field: &CostField,
    px: u32,
) -> Result<image::RgbImage, EvalError> {
    let expert = world.expert(field)?;
    let mut policy = ExpertPolicy::new(expert, episode.seed);
    let run = run_episode(world, episode, |_, s| {
        Ok::<_, SimError>(policy.act(&s.pose))
    })?;
    let memory = episode.memory_actions();
    let open = run_episode(world, episode, |t, _| {
        Ok::<_, SimError>(memory.get(t).copied().unwrap_or(Action::Stay))
    })?;
    let map = world.grid.map_image(px);
    let mut c = Canvas::new(map.width(), map.height());
    c.image(0, 0, &map);
    let to = |p: &Pose| world.grid.map_pixel(p.x, p.y, px);
    let mut path = |poses: &[Pose], color: Color| {
        let pts: Vec<(f64, f64)> = poses.iter().map(to).collect();
        c.polyline(&pts, color, 1.2, false);
        for p in &pts {
            c.circle(p.0, p.1, 1.2, color);
        }
    };
    path(&open.poses, [200, 0, 200]);
    path(&run.poses, [240, 140, 0]);
    path(&episode.reference.poses, [30, 70, 230]);
    let scale = f64::from(px) / world.grid.config.cell;
    let g = to(&episode.goal);
    let ring: Vec<(f64, f64)> = (0..=64)
        .map(|i| {
            let a = f64::from(i) / 64.0 * std::f64::consts::TAU;
            let r = GOAL_RADIUS * scale;
            (g.0 + r * a.cos(), g.1 + r * a.sin())
        })
        .collect();
    c.polyline(&ring, [220, 0, 0], 1.0, false);
    c.circle(g.0, g.1, 2.5, [220, 0, 0]);
    let s = episode.start;
    let start = to(&s);
    let tip = to(&Pose::new(
        s.x + 0.3 * s.theta.cos(),
        s.y + 0.3 * s.theta.sin(),
        s.theta,
    ));
    c.polyline(&[start, tip], [0, 160, 0], 1.5, false);
    c.circle(start.0, start.1, 2.5, [0, 160, 0]);
    Ok(c.finish().1)
}

/// Write an RGB picture as PNG, atomically.
pub fn write_png(path: &Path, img: &image::RgbImage) -> Result<(), EvalError> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| EvalError::Encode {
        what: "PNG",
        message: e.to_string(),
        path: path.to_path_buf(),
    })?;
    rpf_core::fsio::atomic_write(path, &bytes)?;
    Ok(())
}
