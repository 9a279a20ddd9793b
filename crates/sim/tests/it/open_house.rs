//! Episodes in a house as home-design tools export it (front door and
//! terrace doors to the outside, a stairwell hole, an open terrace edge):
//! every seed samples, and no path leaves the floor.

use rpf_scenes::load_scene;
use rpf_scenes::testing::write_open_house;
use rpf_sim::{EpisodeConfig, Sampler, Task, World};

#[test]
fn episodes_sample_on_every_seed_and_stay_on_the_floor() {
    let t = tempfile::tempdir().unwrap();
    write_open_house(t.path(), "open-house", true).unwrap();
    let scene = load_scene(t.path()).unwrap();
    let world = World::build(&scene, 0.5);
    for task in [Task::Follow, Task::Home] {
        let mut sampler = Sampler::new(&world, &world, EpisodeConfig::base(task)).unwrap();
        for seed in 0..24 {
            let (ep, _) = sampler
                .sample(seed)
                .unwrap_or_else(|e| panic!("{task:?} seed {seed}: {e}"));
            for p in ep.reference.poses.iter().chain([&ep.start, &ep.goal]) {
                assert!(world.grid.is_free(p.x, p.y), "{task:?} seed {seed}: {p:?}");
                let (cx, cy) = world.grid.cell_of(p.x, p.y).unwrap();
                assert!(world.grid.is_floor_cell(cx, cy));
                // Inside the walls or on the terrace, never in the garden.
                let house = p.x > 0.0 && p.x < 8.0 && p.y > 0.0 && p.y < 6.0;
                let terrace = p.x >= 8.0 && p.x < 10.5 && p.y > 0.5 && p.y < 3.5;
                assert!(house || terrace, "{task:?} seed {seed}: {p:?}");
            }
        }
    }
}
