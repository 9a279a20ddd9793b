//! Render the synthetic test house: frames per second on one thread, and
//! optionally a few PNG views.
//!
//! `cargo run -p rpf-scenes --release --example render_bench -- [SIZE] [SECONDS] [PNG_DIR]`
//! (a negative SECONDS renders that many frames, untimed).

use rpf_scenes::testing::{free_poses, synthetic_house};
use rpf_scenes::{Camera, Renderer, bench_render};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let size: u32 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(64);
    let seconds: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3.0);
    let scene = synthetic_house(0);
    let renderer = Renderer::new(&scene, &scene.all_objects());
    let poses = free_poses(&scene, 200, 0.25, 1);
    let camera = Camera {
        width: size,
        height: size,
        ..Camera::default()
    };
    if let Some(dir) = args.get(3) {
        let mut frame = rpf_scenes::Frame::for_camera(&camera);
        for (k, p) in poses.iter().take(8).enumerate() {
            renderer.render(p, &camera, &mut frame);
            let path = std::path::Path::new(dir).join(format!("view{k}.png"));
            if let Err(e) = frame.save_png(&path) {
                eprintln!("cannot write {}: {e}", path.display());
            }
        }
    }
    if seconds < 0.0 {
        // Fixed amount of work, e.g. for instruction counts under valgrind.
        let mut frame = rpf_scenes::Frame::for_camera(&camera);
        for k in 0..(-seconds) as usize {
            renderer.render(&poses[k % poses.len()], &camera, &mut frame);
            std::hint::black_box(&frame);
        }
        return;
    }
    // Best of many short windows: on a shared machine, the least disturbed
    // window approximates an idle core.
    let best = (0..20)
        .map(|_| bench_render(&renderer, &poses, &camera, 0.1).frames_per_second)
        .fold(0.0f64, f64::max);
    eprintln!("best of 20 windows of 0.1 s: {best:.0} frames/s");
    let cpu0 = thread_cpu_seconds();
    let r = bench_render(&renderer, &poses, &camera, seconds);
    let cpu = thread_cpu_seconds().zip(cpu0).map(|(b, a)| b - a);
    eprintln!(
        "{} triangles, {size}x{size}: {} frames in {:.3} s = {:.0} frames/s{}",
        renderer.triangle_count(),
        r.frames,
        r.seconds,
        r.frames_per_second,
        cpu.map_or(String::new(), |c| format!(
            " ({:.0} frames per CPU second, warm-up included)",
            (r.frames + poses.len() as u64) as f64 / c
        ))
    );
}

/// CPU time of the calling thread (Linux only), to be robust against a
/// loaded machine.
fn thread_cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}
