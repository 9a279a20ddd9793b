//! A house as home-design tools export it (doors to the outside, a
//! stairwell hole, an open terrace, one floor polygon per room): floors
//! decide what is navigable.

use rpf_scenes::testing::{
    OPEN_HOUSE_FLOORS, OPEN_HOUSE_FURNITURE, OPEN_HOUSE_WALLS, write_open_house,
};
use rpf_scenes::{NavConfig, NavGrid, load_scene};

const RADIUS: f64 = 0.15;

/// Navigable area computed from the plan itself on a 1 cm lattice: points
/// on a floor rectangle or in an inner door opening (the strips between two
/// room floors), at least the robot radius from every wall or furniture box
/// in the robot's height band and from every point without floor.
fn plan_navigable_area() -> f64 {
    let mut floors: Vec<[f64; 4]> = OPEN_HOUSE_FLOORS
        .iter()
        .flat_map(|(_, r)| r.iter().map(|r| r.map(f64::from)))
        .collect();
    // Thresholds of the inner and the terrace doors join two floors.
    floors.push([4.0, 2.6, 4.1, 3.5]);
    floors.push([7.9, 1.0, 8.0, 3.0]);
    let on_floor = |x: f64, y: f64| {
        floors
            .iter()
            .any(|r| x >= r[0] && x <= r[2] && y >= r[1] && y <= r[3])
    };
    let solid: Vec<[f64; 4]> = OPEN_HOUSE_WALLS
        .iter()
        .chain(OPEN_HOUSE_FURNITURE)
        .filter(|(_, _, a, b)| a[2] < 1.4 && b[2] > 0.05)
        .map(|(_, _, a, b)| [a[0], a[1], b[0], b[1]].map(f64::from))
        .collect();
    let dist_box = |x: f64, y: f64, r: &[f64; 4]| {
        let dx = (r[0] - x).max(x - r[2]).max(0.0);
        let dy = (r[1] - y).max(y - r[3]).max(0.0);
        (dx * dx + dy * dy).sqrt()
    };
    let step = 0.01;
    let ring: Vec<(f64, f64)> = (0..32)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 32.0;
            (RADIUS * a.cos(), RADIUS * a.sin())
        })
        .collect();
    let mut count = 0usize;
    for i in 0..1200 {
        for j in 0..700 {
            let (x, y) = (i as f64 * step - 0.5, j as f64 * step - 0.5);
            if !on_floor(x, y) || solid.iter().any(|r| dist_box(x, y, r) < RADIUS) {
                continue;
            }
            if ring.iter().all(|(dx, dy)| on_floor(x + dx, y + dy)) {
                count += 1;
            }
        }
    }
    count as f64 * step * step
}

#[test]
fn the_outside_and_the_stairwell_are_not_navigable_and_the_floor_is() {
    let t = tempfile::tempdir().unwrap();
    write_open_house(t.path(), "open-house", true).unwrap();
    let s = load_scene(t.path()).unwrap();
    // `furniture_*` makes every piece removable.
    let removable: Vec<&str> = s
        .objects
        .iter()
        .filter(|o| o.removable)
        .map(|o| o.name.as_str())
        .collect();
    assert_eq!(removable.len(), OPEN_HOUSE_FURNITURE.len(), "{removable:?}");
    assert!(s.meta.spawn.is_none());
    let g = NavGrid::build(&s, &s.variant(1.0), &NavConfig::default());
    assert!(g.has_floor());
    // Every room and the terrace are one navigable space.
    for (x, y, what) in [
        (2.0, 1.0, "living room"),
        (3.5, 4.0, "living room"),
        (5.0, 4.0, "hall"),
        (7.4, 5.0, "hall beside the stairwell"),
        (9.2, 2.0, "terrace"),
        (4.05, 3.0, "inner door"),
        (7.95, 2.0, "terrace door"),
    ] {
        assert!(g.is_free(x, y), "{what} ({x}, {y}) is navigable");
    }
    assert_eq!(g.open_components(0.02).len(), 1);
    // Outside, in the front door opening, in the stairwell, past the
    // terrace's open edges: no floor, so obstacles.
    for (x, y, what) in [
        (2.0, -0.3, "in front of the front door"),
        (1.95, 0.05, "in the front door opening"),
        (6.4, 4.7, "in the stairwell hole"),
        (10.8, 2.0, "past the terrace edge"),
        (9.0, 3.8, "past the terrace edge"),
        (-0.3, 3.0, "outside the west wall"),
    ] {
        let (cx, cy) = g.cell_of(x, y).unwrap();
        assert!(!g.is_floor_cell(cx, cy), "{what} has no floor");
        assert!(g.is_obstacle_cell(cx, cy), "{what} is an obstacle");
        assert!(!g.is_free(x, y), "{what} is not navigable");
    }
    // The navigable area is the floor the robot fits on, as the plan says.
    let want = plan_navigable_area();
    let got = g.navigable_area();
    assert!(
        (got - want).abs() <= 0.04 * want,
        "navigable {got:.2} m^2, plan {want:.2} m^2"
    );
    let floor = g.floor_area().unwrap();
    assert!(got < floor && got > 0.6 * floor, "{got} of {floor}");
    // The map draws floorless cells in their own colour.
    let img = g.map_image(1);
    let (px, py) = g.map_pixel(6.4, 4.7, 1);
    assert_eq!(img.get_pixel(px as u32, py as u32).0, [40, 48, 90]);
}

#[test]
fn without_floors_the_robot_walks_out_of_the_house() {
    // The older rule (geometry only): the front door joins the inside to
    // the outside, so the navigable space is the house, the garden around
    // it and the stairwell hole (with an enclosed pocket anywhere in the
    // house, that pocket would have been chosen instead).
    let t = tempfile::tempdir().unwrap();
    write_open_house(t.path(), "open-house", true).unwrap();
    let s = load_scene(t.path()).unwrap();
    let old = NavConfig {
        use_floor: false,
        ..NavConfig::default()
    };
    let g = NavGrid::build(&s, &s.variant(1.0), &old);
    for (x, y) in [(2.0, 1.0), (2.0, -0.3), (10.8, 2.0), (6.4, 4.7)] {
        assert!(g.is_free(x, y), "({x}, {y})");
    }
    let new = NavGrid::build(&s, &s.variant(1.0), &NavConfig::default());
    assert!(g.navigable_area() > new.navigable_area() + 5.0);
}

#[test]
fn removed_furniture_frees_its_floor_and_a_rug_is_floor() {
    let t = tempfile::tempdir().unwrap();
    write_open_house(t.path(), "open-house", true).unwrap();
    let s = load_scene(t.path()).unwrap();
    let cfg = NavConfig::default();
    let full = NavGrid::build(&s, &s.variant(1.0), &cfg);
    let none = NavGrid::build(&s, &s.variant(0.0), &cfg);
    // The table's centre is blocked with furniture, free without.
    assert!(!full.is_free(2.1, 2.5));
    assert!(none.is_free(2.1, 2.5));
    // Around the rug (present in the full variant) the floor is walkable.
    assert!(full.is_free(1.0, 1.5));
    assert!(none.navigable_area() > full.navigable_area());
}

#[test]
fn a_wrong_up_axis_or_unit_is_named_in_a_warning() {
    let t = tempfile::tempdir().unwrap();
    write_open_house(t.path(), "open-house", true).unwrap();
    let sidecar = t.path().join("scene.toml");
    let base = std::fs::read_to_string(&sidecar).unwrap();
    assert!(
        rpf_scenes::diagnose(&load_scene(t.path()).unwrap(), 0.5)
            .warnings
            .is_empty()
    );
    std::fs::write(&sidecar, format!("{base}up = \"y\"\n")).unwrap();
    let d = rpf_scenes::diagnose(&load_scene(t.path()).unwrap(), 0.5);
    assert!(d.floor_m2.is_none());
    assert!(
        d.warnings.iter().any(|w| w.contains("check `up`")),
        "{:?}",
        d.warnings
    );
    std::fs::write(&sidecar, format!("{base}units = \"cm\"\n")).unwrap();
    let d = rpf_scenes::diagnose(&load_scene(t.path()).unwrap(), 0.5);
    assert!(
        d.warnings.iter().any(|w| w.contains("check `units`")),
        "{:?}",
        d.warnings
    );
}

#[test]
fn init_guesses_units_and_up_axis_and_never_overwrites() {
    // The same house exported in centimetres with y up: (x, y, z) ->
    // (x, z, -y) * 100.
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("cm-y-up");
    write_open_house(&dir, "unused", false).unwrap();
    let obj = std::fs::read_to_string(dir.join("house.obj")).unwrap();
    let converted: String = obj
        .lines()
        .map(|l| match l.strip_prefix("v ") {
            Some(rest) => {
                let v: Vec<f64> = rest
                    .split_whitespace()
                    .map(|x| x.parse().unwrap())
                    .collect();
                format!("v {} {} {}\n", v[0] * 100.0, v[2] * 100.0, -v[1] * 100.0)
            }
            None => format!("{l}\n"),
        })
        .collect();
    std::fs::write(dir.join("house.obj"), converted).unwrap();
    let (p, scene) = rpf_scenes::init::init(&dir, None, None, false).unwrap();
    assert_eq!(p.meta.units, rpf_scenes::format::Units::Centimetres);
    assert_eq!(p.meta.up, rpf_scenes::format::UpAxis::Y);
    assert_eq!(p.meta.id, "cm-y-up");
    assert_eq!(p.meta.removable, vec!["furniture_*".to_string()]);
    assert!(
        (scene.bounds.max[0] - 10.5).abs() < 1e-3,
        "{:?}",
        scene.bounds
    );
    let d = rpf_scenes::diagnose(&scene, 1.0);
    assert!(d.warnings.is_empty(), "{:?}", d.warnings);
    assert!(d.navigable_m2 > 30.0);
    // A sidecar exists now: kept unless forced.
    let before = std::fs::read(dir.join("scene.toml")).unwrap();
    let e = rpf_scenes::init::init(&dir, None, Some("other"), false).unwrap_err();
    assert!(e.to_string().contains("--force"), "{e}");
    assert_eq!(std::fs::read(dir.join("scene.toml")).unwrap(), before);
    let (p, _) = rpf_scenes::init::init(&dir, None, Some("other"), true).unwrap();
    assert_eq!(p.meta.id, "other");
    // No OBJ, or two: refused with the reason.
    let empty = t.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = rpf_scenes::init::propose(&empty, None, None).unwrap_err();
    assert!(e.to_string().contains("no .obj file"), "{e}");
}

#[test]
fn removable_and_floor_patterns_must_match_an_object() {
    let t = tempfile::tempdir().unwrap();
    write_open_house(t.path(), "open-house", true).unwrap();
    let sidecar = t.path().join("scene.toml");
    let base = std::fs::read_to_string(&sidecar).unwrap();
    std::fs::write(
        &sidecar,
        base.replace("[\"furniture_*\"]", "[\"furniture_sofa\", \"chair_*\"]"),
    )
    .unwrap();
    let e = load_scene(t.path()).unwrap_err().to_string();
    assert!(e.contains("chair_*") && e.contains("scene.toml"), "{e}");
    // Floor patterns restrict which objects are floor: without the
    // terrace's floor, the terrace is no longer navigable.
    std::fs::write(
        &sidecar,
        format!("{base}floor = [\"floor_living\", \"floor_hall\"]\n"),
    )
    .unwrap();
    let s = load_scene(t.path()).unwrap();
    let g = NavGrid::build(&s, &s.variant(1.0), &NavConfig::default());
    assert!(g.is_free(5.0, 4.0) && !g.is_free(9.2, 2.0));
    std::fs::write(&sidecar, format!("{base}floor = [\"parquet_*\"]\n")).unwrap();
    let e = load_scene(t.path()).unwrap_err().to_string();
    assert!(
        e.contains("parquet_*") && e.contains("matches no object"),
        "{e}"
    );
}

#[test]
fn glob_patterns() {
    use rpf_scenes::format::glob_match;
    for (p, n, want) in [
        ("furniture_*", "furniture_sofa", true),
        ("furniture_*", "furniture_", true),
        ("furniture_*", "wall_furniture_x", false),
        ("*floor*", "room2_floor_tiles", true),
        ("chair_?", "chair_3", true),
        ("chair_?", "chair_12", false),
        ("a*b*c", "axxbyyc", true),
        ("a*b*c", "axxbyy", false),
        ("sofa", "sofa", true),
        ("sofa", "sofa2", false),
        ("*", "", true),
    ] {
        assert_eq!(glob_match(p, n), want, "{p} vs {n}");
    }
}
