//! Occupancy, clearance, collision queries and free-space sampling.

mod common;

use rpf_core::Stream;
use rpf_scenes::{NavConfig, NavGrid, Split, format, house, load_scene};

fn room_grid(r: f64) -> NavGrid {
    let t = tempfile::tempdir().unwrap();
    common::write_room(t.path());
    let s = load_scene(t.path()).unwrap();
    NavGrid::build(&s, &s.variant(r), &NavConfig::default())
}

#[test]
fn occupancy_of_a_hand_built_room() {
    let g = room_grid(1.0);
    // Inside the crate and the walls: obstacles.
    let (cx, cy) = g.cell_of(3.0, 1.5).unwrap();
    assert!(g.is_obstacle_cell(cx, cy));
    let (cx, cy) = g.cell_of(0.05, 1.5).unwrap();
    assert!(g.is_obstacle_cell(cx, cy));
    // Clearance at (1.0, 1.5): the west wall's face at x = 0.1 is 0.9 m away.
    assert!(
        (g.clearance(1.0, 1.5) - 0.9).abs() <= 0.05,
        "{}",
        g.clearance(1.0, 1.5)
    );
    assert!(
        (g.clearance(2.0, 0.5) - 0.4).abs() <= 0.05,
        "{}",
        g.clearance(2.0, 0.5)
    );
    // Free space keeps the robot radius (0.15 m) from every face.
    assert!(g.is_free(1.0, 1.5));
    assert!(g.is_free(2.3, 1.5));
    assert!(!g.is_free(2.42, 1.5));
    assert!(!g.is_free(0.2, 1.5));
    // Outside the house is not navigable.
    assert!(!g.is_free(4.3, 1.5));
    // Free area: 3.8 x 2.8 shrunk by the radius, minus the grown crate.
    let area = g.free_count() as f64 * 0.05 * 0.05;
    let expected =
        (3.8 - 0.3) * (2.8 - 0.3) - (1.0 + 4.0 * 0.15 + std::f64::consts::PI * 0.15 * 0.15);
    assert!(
        (area - expected).abs() < 0.06 * expected,
        "area {area} vs {expected}"
    );
}

#[test]
fn segment_queries() {
    let g = room_grid(1.0);
    assert!(!g.segment_free((1.0, 1.5), (3.0, 1.5)), "through the crate");
    assert!(g.segment_free((1.0, 0.5), (3.5, 0.5)), "below the crate");
    assert!(
        !g.segment_free((1.0, 0.5), (1.0, -0.5)),
        "through the south wall"
    );
    assert!(
        g.segment_free((0.5, 0.5), (2.0, 2.45)),
        "diagonal in the open"
    );
    assert!(g.segment_free((1.0, 1.0), (1.0, 1.0)), "a point");
    // Removing the crate (it is removable, absent at r = 0) opens the way.
    let g0 = room_grid(0.0);
    assert!(g0.segment_free((1.0, 1.5), (3.0, 1.5)));
    assert!(g0.is_free(3.0, 1.5));
}

#[test]
fn closed_objects_are_solid_even_when_taller_than_the_robot() {
    // A 2 m tall hollow column (no top or bottom face) in the open.
    let t = tempfile::tempdir().unwrap();
    common::write_room(t.path());
    let mut base = 49;
    let mut col = common::box_obj(
        "column",
        "white",
        [1.0, 1.0, 0.0],
        [1.6, 1.6, 2.0],
        &mut base,
    );
    // Drop its top and bottom faces: the last two `f` lines.
    let lines: Vec<&str> = col.lines().collect();
    col = lines[..lines.len() - 2].join("\n") + "\n";
    std::fs::write(t.path().join("scene.obj"), common::room_obj() + &col).unwrap();
    let s = load_scene(t.path()).unwrap();
    let g = NavGrid::build(&s, &s.all_objects(), &NavConfig::default());
    let (cx, cy) = g.cell_of(1.3, 1.3).unwrap();
    assert!(
        g.is_obstacle_cell(cx, cy),
        "inside of a closed column is an obstacle"
    );
    assert_eq!(g.open_components(0.0).len(), 1);
}

#[test]
fn generated_houses_have_one_free_area_in_every_variant() {
    for (split, i) in [
        (Split::Train, 0),
        (Split::Train, 7),
        (Split::Val, 2),
        (Split::Test, 5),
    ] {
        let s = format::load_from(&house::generate_house(split, i).unwrap()).unwrap();
        for r in house::CHECKED_VARIANTS {
            let g = NavGrid::build(&s, &s.variant(r), &NavConfig::default());
            assert_eq!(g.open_components(0.02).len(), 1, "{} r = {r}", s.meta.id);
            assert!(
                g.free_count() > 2_000,
                "{} has {} free cells",
                s.meta.id,
                g.free_count()
            );
        }
    }
}

#[test]
fn sampling_is_deterministic_and_respects_clearance() {
    let s = format::load_from(&house::generate_house(Split::Train, 2).unwrap()).unwrap();
    let g = NavGrid::build(&s, &s.variant(0.5), &NavConfig::default());
    let draw = || {
        let mut rng = Stream::derive("test sampling", &[1]);
        (0..200)
            .map(|_| g.sample_free(&mut rng, 0.5).unwrap())
            .collect::<Vec<_>>()
    };
    let a = draw();
    assert_eq!(a, draw());
    for &(x, y) in &a {
        assert!(g.is_free(x, y));
        assert!(g.clearance(x, y) >= 0.5);
    }
    let mut rng = Stream::derive("test sampling", &[2]);
    assert!(
        g.sample_free(&mut rng, 50.0).is_none(),
        "no point has 50 m of clearance"
    );
}

#[test]
fn map_image_has_the_grid_size() {
    let g = room_grid(1.0);
    let img = g.map_image(2);
    assert_eq!(
        (img.width() as usize, img.height() as usize),
        (g.width * 2, g.height * 2)
    );
    // The crate centre is drawn black, a free point light.
    let (px, py) = g.map_pixel(3.0, 1.5, 2);
    assert_eq!(img.get_pixel(px as u32, py as u32).0, [20, 20, 20]);
    let (px, py) = g.map_pixel(1.0, 1.5, 2);
    assert!(img.get_pixel(px as u32, py as u32).0[0] > 190);
}

#[test]
fn cutting_to_the_floor_leaves_generated_houses_grids_as_they_were() {
    // Generated houses are closed and floored wall to wall, door openings
    // included: the floor only turns the outside into obstacles, so the
    // navigable cells and their clearance stay what they were.
    let off = NavConfig {
        use_floor: false,
        ..NavConfig::default()
    };
    for (split, i) in [(Split::Train, 0), (Split::Train, 3), (Split::Test, 1)] {
        let s = format::load_from(&house::generate_house(split, i).unwrap()).unwrap();
        for r in [0.0, 1.0] {
            let new = NavGrid::build(&s, &s.variant(r), &NavConfig::default());
            let old = NavGrid::build(&s, &s.variant(r), &off);
            assert!(new.has_floor() && !old.has_floor(), "{}", s.meta.id);
            assert_eq!(new.free_cells(), old.free_cells(), "{} r = {r}", s.meta.id);
            for &c in new.free_cells() {
                let (cx, cy) = (c as usize % new.width, c as usize / new.width);
                assert_eq!(new.clearance_cell(cx, cy), old.clearance_cell(cx, cy));
            }
            // The outside has no floor and is an obstacle.
            assert!(new.is_obstacle_cell(0, 0) && !new.is_floor_cell(0, 0));
            assert!(!old.is_obstacle_cell(0, 0));
        }
    }
}
