//! Hand-built worlds and a generated house shared by the tests.

use std::sync::OnceLock;

use rpf_core::ContentHash;
use rpf_scenes::{NavConfig, NavGrid, Scene, Split, format, house};
use rpf_sim::World;

/// Cell size of the test grids (the default navigation grid's).
pub const CELL: f64 = 0.05;

/// A rectangular room `w` x `h` metres with a one-cell wall around it and
/// solid blocks `[x0, y0, x1, y1]` (metres) inside: every cell whose centre
/// lies in a block is an obstacle. The navigable space is inflated by the
/// default robot radius (0.15 m).
pub fn room(w: f64, h: f64, blocks: &[[f64; 4]]) -> World {
    let (nx, ny) = ((w / CELL).round() as usize, (h / CELL).round() as usize);
    let mut obstacle = vec![false; nx * ny];
    for cy in 0..ny {
        for cx in 0..nx {
            let (x, y) = ((cx as f64 + 0.5) * CELL, (cy as f64 + 0.5) * CELL);
            let border = cx == 0 || cy == 0 || cx + 1 == nx || cy + 1 == ny;
            let inside = blocks
                .iter()
                .any(|b| x >= b[0] && x <= b[2] && y >= b[1] && y <= b[3]);
            obstacle[cy * nx + cx] = border || inside;
        }
    }
    let grid = NavGrid::from_occupancy(obstacle, nx, ny, [0.0, 0.0], &NavConfig::default());
    World::from_grid("test-room", ContentHash::of_bytes(b"test-room"), 0.5, grid)
}

/// Generated house train-0000, loaded once.
pub fn house() -> &'static Scene {
    static SCENE: OnceLock<Scene> = OnceLock::new();
    SCENE.get_or_init(|| {
        let files = house::generate_house(Split::Train, 0).expect("house generation");
        format::load_from(&files).expect("house loads")
    })
}

/// World variant r of the generated house, built once per variant.
pub fn house_world(r: f64) -> &'static World {
    static WORLDS: OnceLock<Vec<(f64, World)>> = OnceLock::new();
    let worlds = WORLDS.get_or_init(|| {
        [0.1, 0.3, 0.5, 0.7, 0.9]
            .iter()
            .map(|&r| (r, World::build(house(), r)))
            .collect()
    });
    &worlds
        .iter()
        .find(|(v, _)| (v - r).abs() < 1e-9)
        .expect("variant built")
        .1
}
