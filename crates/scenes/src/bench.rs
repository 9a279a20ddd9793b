//! Benchmarks of this crate, printed by `rpf bench generate` and `rpf
//! bench render`: house generation and rendering throughput on generated
//! houses.

use std::fmt;
use std::time::Instant;

use crate::error::SceneError;
use crate::format::Split;
use crate::house;
use crate::nav::{NavConfig, NavGrid};
use crate::render::{Camera, Renderer, bench_render};

/// House generation throughput.
#[derive(Clone, Copy, Debug)]
pub struct GenerateBench {
    /// Houses generated.
    pub houses: u32,
    /// Seconds.
    pub seconds: f64,
    /// Triangles per house on average.
    pub triangles: f64,
    /// Bytes of files per house on average.
    pub bytes: f64,
}

/// Generate and load `count` training houses on one core.
pub fn generate(count: u32) -> Result<GenerateBench, SceneError> {
    let t = Instant::now();
    let (mut tris, mut bytes) = (0usize, 0usize);
    for i in 0..count {
        let files = house::generate_house(Split::Train, i)?;
        bytes += files.total_bytes();
        tris += crate::format::load_from(&files)?.triangles.len();
    }
    let n = f64::from(count.max(1));
    Ok(GenerateBench {
        houses: count,
        seconds: t.elapsed().as_secs_f64(),
        triangles: tris as f64 / n,
        bytes: bytes as f64 / n,
    })
}

impl fmt::Display for GenerateBench {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "generate: {:.1} houses/s on 1 core ({:.0} triangles, {:.0} kB per house)",
            f64::from(self.houses) / self.seconds,
            self.triangles,
            self.bytes / 1e3
        )
    }
}

/// Rendering throughput at several resolutions.
#[derive(Clone, Debug)]
pub struct RenderBench {
    /// Houses averaged over.
    pub houses: u32,
    /// Triangles per house on average.
    pub triangles: f64,
    /// (side in pixels, frames per second per core).
    pub rates: Vec<(u32, f64)>,
}

/// Render square views of 64 and 128 pixels at random free poses of
/// `houses` generated training houses (world variant r = 0.5), `seconds`
/// per house and resolution.
pub fn render(houses: u32, seconds: f64) -> Result<RenderBench, SceneError> {
    render_styled(houses, house::HouseStyle::Textured, seconds)
}

/// [`render`] on the training houses of a style.
pub fn render_styled(
    houses: u32,
    style: house::HouseStyle,
    seconds: f64,
) -> Result<RenderBench, SceneError> {
    let scenes = (0..houses)
        .map(|i| {
            crate::format::load_from(&house::generate_house_styled(
                Split::Train,
                i,
                house::HouseSize::Standard,
                style,
            )?)
        })
        .collect::<Result<Vec<_>, SceneError>>()?;
    let tris: usize = scenes.iter().map(|s| s.triangles.len()).sum();
    let mut rates = Vec::new();
    for size in [64u32, 128] {
        let camera = Camera {
            width: size,
            height: size,
            ..Camera::default()
        };
        let (mut frames, mut secs) = (0u64, 0.0);
        for s in &scenes {
            let mask = s.variant(0.5);
            let renderer = Renderer::new(s, &mask);
            let grid = NavGrid::build(s, &mask, &NavConfig::default());
            let mut rng = rpf_core::Stream::derive("rpf bench render", &[]);
            let poses: Vec<_> = (0..256)
                .filter_map(|_| grid.sample_pose(&mut rng, 0.2))
                .collect();
            let r = bench_render(&renderer, &poses, &camera, seconds);
            frames += r.frames;
            secs += r.seconds;
        }
        rates.push((size, frames as f64 / secs));
    }
    Ok(RenderBench {
        houses,
        triangles: tris as f64 / f64::from(houses.max(1)),
        rates,
    })
}

impl fmt::Display for RenderBench {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (size, rate) in &self.rates {
            writeln!(f, "render {size}x{size}: {rate:.0} frames/s per core")?;
        }
        write!(
            f,
            "({} generated train houses, world variant r = 0.5, {:.0} triangles on average, random free poses)",
            self.houses, self.triangles
        )
    }
}
