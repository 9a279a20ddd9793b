//! Geodesic distances against hand-computed values, and the stopped
//! search of the metrics against the full field.

use rpf_core::Stream;
use rpf_sim::GeodesicField;
use rpf_sim::geodesic::MAX_RELATIVE_ERROR;

use crate::common::{house_world, room};

#[test]
fn open_room_distances_are_euclidean_within_the_stencil_error() {
    let world = room(8.0, 6.0, &[]);
    let goal = (1.0, 1.0);
    let f = world.geodesic_field(goal).unwrap();
    // Visible points: exact straight-line distance.
    let d = f.distance(&world, 7.0, 5.0).unwrap();
    assert!((d - 6f64.hypot(4.0)).abs() < 1e-12);
    // The field itself (cell centres) overestimates by at most the stated
    // relative error plus a cell for the seeding.
    let grid = &world.grid;
    for &c in grid.free_cells().iter().step_by(13) {
        let (cx, cy) = (c as usize % grid.width, c as usize / grid.width);
        let (x, y) = grid.cell_center(cx, cy);
        let e = (x - goal.0).hypot(y - goal.1);
        let g = f.cell_distance(cx, cy).unwrap();
        assert!(g >= e - 1e-5, "underestimate at ({x}, {y}): {g} < {e}");
        assert!(
            g <= e * (1.0 + MAX_RELATIVE_ERROR) + 0.051,
            "({x}, {y}): {g} vs {e}"
        );
    }
}

#[test]
fn distances_go_round_walls() {
    // Wall x in [3.9, 4.1], y in [0, 4.5]: obstacle cell centres x in
    // {3.925 .. 4.075}, y up to 4.475. A navigable cell centre keeps
    // r = 0.175 m (robot radius + half a cell) from every obstacle centre, so
    // the shortest path from (2, 1.5) to (6, 1.5) is: a tangent to the
    // circle of radius r about the corner centre (3.925, 4.475), an arc up to
    // its top, 0.15 m along y = 4.65, and the mirror image down.
    let world = room(8.0, 6.0, &[[3.9, 0.0, 4.1, 4.5]]);
    let goal = (6.0, 1.5);
    let f = world.geodesic_field(goal).unwrap();
    let d = f.distance(&world, 2.0, 1.5).unwrap();
    let r: f64 = 0.175;
    let (cx, cy): (f64, f64) = (3.925, 4.475);
    let (dx, dy) = (2.0 - cx, 1.5 - cy);
    let dist = dx.hypot(dy);
    let tangent = (dist * dist - r * r).sqrt();
    // Angle of the tangent point on the circle, then the arc to the top.
    let touch = dy.atan2(dx) - (r / dist).acos() + 2.0 * std::f64::consts::PI;
    let arc = (touch - std::f64::consts::FRAC_PI_2) * r;
    let expected = 2.0 * (tangent + arc) + 0.15;
    assert!((expected - 7.594).abs() < 0.005, "hand value {expected}");
    assert!(d > expected - 0.03, "{d} < {expected}");
    assert!(
        d < expected * (1.0 + MAX_RELATIVE_ERROR) + 0.05,
        "{d} vs {expected}"
    );
}

#[test]
fn unreachable_or_blocked_points_have_no_distance() {
    let world = room(6.0, 6.0, &[]);
    assert!(world.geodesic_field((0.05, 0.05)).is_err());
    let f = world.geodesic_field((3.0, 3.0)).unwrap();
    assert_eq!(f.distance(&world, 0.05, 3.0), None);
    assert_eq!(f.distance(&world, -5.0, 3.0), None);
    assert!(f.distance(&world, 3.0, 3.0).unwrap() == 0.0);
}

#[test]
fn distances_of_a_stopped_search_are_those_of_the_full_field() {
    // A generated house: walls, doors and furniture between most pairs of
    // points, so most queries need the field and the search stops early.
    let world = house_world(0.5);
    let grid = &world.grid;
    let mut rng = Stream::derive("test stopped geodesic", &[]);
    let mut scratch = GeodesicField::default();
    let (mut through_field, mut blocked) = (0, 0);
    for _ in 0..40 {
        let goal = grid.sample_free(&mut rng, 0.2).unwrap();
        let full = world.geodesic_field(goal).unwrap();
        for _ in 0..20 {
            // Random points over the whole map, navigable or not.
            let mut point = || {
                (
                    grid.origin[0] + rng.uniform() * grid.width as f64 * grid.config.cell,
                    grid.origin[1] + rng.uniform() * grid.height as f64 * grid.config.cell,
                )
            };
            let points = [point(), point()];
            let got = world
                .geodesic_distances(goal, &points, &mut scratch)
                .unwrap();
            for (p, g) in points.iter().zip(&got) {
                let want = full.distance(world, p.0, p.1);
                assert_eq!(
                    g.map(f64::to_bits),
                    want.map(f64::to_bits),
                    "goal {goal:?}, point {p:?}: {g:?} vs {want:?}"
                );
                match g {
                    None => blocked += 1,
                    Some(_) if !grid.segment_free(*p, goal) => through_field += 1,
                    Some(_) => {}
                }
            }
        }
    }
    // Both kinds of query were exercised.
    assert!(
        through_field > 20 && blocked > 20,
        "{through_field} {blocked}"
    );
    // A goal that is not navigable is refused, as by the full field.
    assert!(
        world
            .geodesic_distances((-5.0, -5.0), &[], &mut scratch)
            .is_err()
    );
}
