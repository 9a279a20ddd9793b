//! Expert tests on hand-built rooms and a generated house.

use rpf_core::Pose;
use rpf_sim::{
    Action, ActionMask, CostField, ExpertPolicy, GOAL_RADIUS, HEADINGS, LatticeState, UNREACHABLE,
    World, heading_angle,
};

use crate::common::{house_world, room};

/// Replay good actions noise-free (seeded tie-breaking) until the goal
/// region; returns the number of steps and the poses.
fn replay(world: &World, field: &CostField, start: Pose, seed: u64) -> (u32, Vec<Pose>) {
    let ex = world.expert(field).unwrap();
    let mut policy = ExpertPolicy::new(ex, seed);
    let mut pose = start;
    let mut poses = vec![pose];
    let mut steps = 0;
    while !ex.in_goal(&pose) {
        let a = policy.act(&pose);
        assert_ne!(a, Action::Stay, "stay outside the goal region at {pose:?}");
        let s = world.step_nominal(&pose, a);
        assert!(!s.collided, "a good action collided at {pose:?}");
        pose = s.pose;
        poses.push(pose);
        steps += 1;
        assert!(steps < 500, "no progress");
    }
    (steps, poses)
}

#[test]
fn goal_behind_the_robot_makes_rotations_good_and_forward_bad() {
    let world = room(8.0, 4.0, &[]);
    let field = world.cost_field((2.0, 2.0)).unwrap();
    let ex = world.expert(&field).unwrap();
    let pose = Pose::new(6.0, 2.0, 0.0); // facing +x, goal 4 m behind
    let good = ex.good_actions(&pose);
    assert!(!good.contains(Action::Forward));
    assert!(!good.contains(Action::Stay));
    // Symmetric situation: both turns are good (multi-hot).
    assert_eq!(good, {
        let mut m = ActionMask::EMPTY;
        m.insert(Action::Left);
        m.insert(Action::Right);
        m
    });
    // Facing the goal, forward is the one good action.
    let facing = Pose::new(6.0, 2.0, std::f64::consts::PI);
    assert_eq!(ex.good_actions(&facing), ActionMask::only(Action::Forward));
    // Rotating to face it takes 6 turns, then 10 forward moves reach the
    // 0.20 m goal region around (2, 2): 4 m at 0.40 m per step.
    assert_eq!(ex.value(&facing), Some(10));
    assert_eq!(ex.value(&pose), Some(16));
    // Turned 30 deg clockwise of the goal direction: turning left (back to
    // it) is good, turning right (away) is not.
    let off = Pose::new(6.0, 2.0, std::f64::consts::PI - heading_angle(1));
    let g = ex.good_actions(&off);
    assert!(
        g.contains(Action::Left) && !g.contains(Action::Right),
        "{g}"
    );
}

#[test]
fn stay_is_good_only_inside_the_goal_region() {
    let world = room(6.0, 4.0, &[]);
    let goal = (3.0, 2.0);
    let field = world.cost_field(goal).unwrap();
    let ex = world.expert(&field).unwrap();
    for k in 0..HEADINGS {
        let at = Pose::new(goal.0 + 0.05, goal.1 - 0.05, heading_angle(k));
        assert!(ex.in_goal(&at));
        assert_eq!(ex.value(&at), Some(0));
        assert_eq!(ex.good_actions(&at), ActionMask::only(Action::Stay));
    }
    // Every navigable pose outside the region: stay is never good.
    let grid = &world.grid;
    for (i, &c) in grid.free_cells().iter().enumerate().step_by(7) {
        let (cx, cy) = (c as usize % grid.width, c as usize / grid.width);
        let (x, y) = grid.cell_center(cx, cy);
        let p = Pose::new(x, y, heading_angle(i % HEADINGS));
        let good = ex.good_actions(&p);
        assert!(!good.is_empty());
        if (x - goal.0).hypot(y - goal.1) > GOAL_RADIUS + 0.05 {
            assert!(!good.contains(Action::Stay), "stay good at {p:?}");
        }
    }
}

#[test]
fn a_wall_between_start_and_goal_is_walked_around() {
    // 8 x 6 m room, wall x in [3.9, 4.1] from y = 0 to y = 4.5: the only
    // way from the left half to the right half is the 1.5 m gap at the top.
    let world = room(8.0, 6.0, &[[3.9, 0.0, 4.1, 4.5]]);
    let goal = (6.0, 1.5);
    let field = world.cost_field(goal).unwrap();
    let ex = world.expert(&field).unwrap();
    let start = Pose::new(2.0, 1.5, 0.0); // facing the goal through the wall
    assert!(!world.grid.segment_free((start.x, start.y), goal));
    let v = ex.value(&start).unwrap();
    for seed in 0..8 {
        let (steps, poses) = replay(&world, &field, start, seed);
        assert!(steps <= v, "replay took {steps} > V = {v}");
        assert!(
            poses.iter().any(|p| p.y > 4.5),
            "path did not go round the wall"
        );
        assert!(poses.iter().all(|p| world.is_navigable(p.x, p.y)));
    }
    // The detour is long: about 2 * sqrt(2^2 + 3.2^2) m = 7.5 m of forward
    // moves against 4 m straight through the wall.
    assert!(v >= 19, "V = {v}");
}

#[test]
fn replaying_good_actions_reaches_the_goal_within_the_cost_to_go() {
    let world = room(8.0, 6.0, &[[3.9, 0.0, 4.1, 4.5], [1.0, 4.0, 2.0, 5.0]]);
    let field = world.cost_field((6.5, 1.0)).unwrap();
    let ex = world.expert(&field).unwrap();
    let grid = &world.grid;
    let mut exact = 0;
    let mut total = 0;
    for (i, &c) in grid.free_cells().iter().enumerate().step_by(97) {
        let (cx, cy) = (c as usize % grid.width, c as usize / grid.width);
        let (x, y) = grid.cell_center(cx, cy);
        let start = Pose::new(x + 0.01, y - 0.02, heading_angle(i % HEADINGS));
        let v = ex.value(&start).unwrap();
        // The value never exceeds the lattice cost of the start's state.
        assert!(v <= u32::from(ex.state_cost(&start).unwrap()));
        let (steps, _) = replay(&world, &field, start, i as u64);
        // Each good action lowers the value by at least one...
        assert!(steps <= v, "start {start:?}: {steps} steps > V = {v}");
        // ... and rarely by more: robust forward costs are pessimistic by
        // at most a few actions.
        assert!(
            v - steps <= 1 + v / 6,
            "start {start:?}: {steps} steps, V = {v}"
        );
        total += 1;
        exact += u32::from(steps == v);
    }
    // With 30 deg moves the landing cell depends on the position inside
    // the cell, so a replay may gain on its bound; 69 of the 160 replays
    // here take exactly V steps.
    assert!(
        exact * 3 > total,
        "only {exact} of {total} replays took exactly V steps"
    );
}

#[test]
fn cardinal_replays_take_exactly_the_cost_to_go() {
    // In a corridor whose navigable strip is 4 cells (0.20 m) wide only
    // axis-aligned moves fit (a 30 deg move sweeps 5 rows), and the lattice
    // is exact for them: every replay takes exactly V steps.
    let world = room(6.0, 0.6, &[]);
    let field = world.cost_field((5.0, 0.31)).unwrap();
    let ex = world.expert(&field).unwrap();
    for (i, x) in [0.53, 0.87, 1.33, 2.07].into_iter().enumerate() {
        for k in [0usize, 3, 6, 9] {
            let start = Pose::new(x, 0.31, heading_angle(k));
            let v = ex.value(&start).unwrap();
            let (steps, _) = replay(&world, &field, start, i as u64);
            assert_eq!(steps, v, "start {start:?}");
        }
    }
}

#[test]
fn a_forward_move_that_collides_is_never_good() {
    // Goal beyond a wall the robot faces at 0.3 m: forward would collide.
    let world = room(8.0, 6.0, &[[3.9, 0.0, 4.1, 4.5]]);
    let field = world.cost_field((6.0, 1.5)).unwrap();
    let ex = world.expert(&field).unwrap();
    let pose = Pose::new(3.6, 1.5, 0.0);
    assert!(world.step_nominal(&pose, Action::Forward).collided);
    let good = ex.good_actions(&pose);
    assert!(!good.contains(Action::Forward));
    assert!(!good.is_empty());
    assert_eq!(
        ex.outcome_costs(&pose)[Action::Forward.code() as usize],
        None
    );
}

#[test]
fn unreachable_goals_are_reported() {
    // A door 0.8 m wide in a wall across the room: navigable, but not on a
    // lattice planned at 0.40 m clearance, which cannot pass it.
    let world = room(8.0, 4.0, &[[3.9, 0.0, 4.1, 1.6], [3.9, 2.4, 4.1, 4.0]]);
    let far = world.with_planning_clearance(0.40);
    let goal = (6.0, 2.0);
    let start = Pose::new(2.0, 2.0, 0.0);
    let field = far.cost_field(goal).unwrap();
    let ex = far.expert(&field).unwrap();
    assert!(far.is_navigable(start.x, start.y));
    assert_eq!(ex.value(&start), None);
    assert_eq!(ex.state_cost(&start), None);
    assert!(ex.good_actions(&start).is_empty());
    // The full lattice passes the door.
    let full = world.cost_field(goal).unwrap();
    assert!(world.expert(&full).unwrap().value(&start).is_some());
    // A goal with no navigable cell near it is an error naming the scene.
    let err = world.cost_field((4.0, 0.5)).unwrap_err().to_string();
    assert!(err.contains("test-room"), "{err}");
    // So is a pose that is not navigable: no value, no good action.
    let inside_wall = Pose::new(4.0, 0.5, 0.0);
    assert_eq!(ex.value(&inside_wall), None);
    assert!(ex.good_actions(&inside_wall).is_empty());
}

/// All lattice states of a world, in compact order.
fn states(world: &World) -> Vec<LatticeState> {
    let lat = &world.lattice;
    (0..lat.cell_count() as u32)
        .flat_map(|id| {
            let (cx, cy) = lat.cell_xy(id);
            (0..HEADINGS).map(move |k| LatticeState { cx, cy, k })
        })
        .collect()
}

/// Straightforward queue-based robust search, to check the bitmap one;
/// seeded with the field's goal states. Costs in compact order.
fn reference_costs(world: &World, field: &CostField) -> Vec<u16> {
    let lat = &world.lattice;
    let n = lat.state_count();
    let mut cost = vec![UNREACHABLE; n];
    let mut pending = vec![0u8; n];
    let mut queue = Vec::new();
    for (s, st) in states(world).into_iter().enumerate() {
        let (id, k) = ((s / HEADINGS) as u32, s % HEADINGS);
        if lat.has_forward(id, k) {
            pending[s] = lat.forward_destinations(k).len() as u8;
        }
        if field.cost(st) == 0 {
            cost[s] = 0;
            queue.push(s);
        }
    }
    let mut head = 0;
    while head < queue.len() {
        let s = queue[head];
        head += 1;
        let (id, k) = ((s / HEADINGS) as u32, s % HEADINGS);
        let next = cost[s] + 1;
        for k2 in [(k + HEADINGS - 1) % HEADINGS, (k + 1) % HEADINGS] {
            let p = id as usize * HEADINGS + k2;
            if cost[p] == UNREACHABLE {
                cost[p] = next;
                queue.push(p);
            }
        }
        let (cx, cy) = lat.cell_xy(id);
        for &(ox, oy) in lat.forward_destinations(k) {
            let (px, py) = (cx as i64 - i64::from(ox), cy as i64 - i64::from(oy));
            if px < 0 || py < 0 {
                continue;
            }
            let Some(pid) = lat.cell_id(px as usize, py as usize) else {
                continue;
            };
            if !lat.has_forward(pid, k) {
                continue;
            }
            let p = pid as usize * HEADINGS + k;
            pending[p] -= 1;
            if pending[p] == 0 && cost[p] == UNREACHABLE {
                cost[p] = next;
                queue.push(p);
            }
        }
    }
    cost
}

fn field_costs(world: &World, field: &CostField) -> Vec<u16> {
    states(world).into_iter().map(|s| field.cost(s)).collect()
}

#[test]
fn bitmap_search_matches_a_plain_queue_search() {
    let world = house_world(0.5);
    let mut field = CostField::new();
    let mut rng = rpf_core::Stream::derive("test search", &[]);
    for _ in 0..3 {
        let g = world.grid.sample_free(&mut rng, 0.2).unwrap();
        world.cost_field_into(g, &mut field).unwrap();
        let got = field_costs(world, &field);
        assert_eq!(got, reference_costs(world, &field));
        let reached = got.iter().filter(|&&c| c != UNREACHABLE).count();
        assert_eq!(reached, field.reached_states());
        assert!(reached > world.lattice.state_count() / 2);
        assert_eq!(
            field.max_cost(),
            *got.iter().filter(|&&c| c != UNREACHABLE).max().unwrap()
        );
    }
    // Hand-built room with a wall, too, and a restricted lattice.
    let room = room(8.0, 6.0, &[[3.9, 0.0, 4.1, 4.5]]);
    let f = room.cost_field((6.0, 1.5)).unwrap();
    assert_eq!(field_costs(&room, &f), reference_costs(&room, &f));
    let far = room.with_planning_clearance(0.4);
    let f = far.cost_field((6.0, 1.5)).unwrap();
    assert_eq!(field_costs(&far, &f), reference_costs(&far, &f));
    // Non-lattice states read as unreachable.
    let wall = LatticeState {
        cx: 80,
        cy: 10,
        k: 0,
    };
    assert_eq!(f.cost(wall), UNREACHABLE);
    assert_eq!(
        f.cost(LatticeState {
            cx: 100_000,
            cy: 3,
            k: 0
        }),
        UNREACHABLE
    );
}

#[test]
fn bounded_search_agrees_below_its_bound() {
    let world = house_world(0.5);
    let g = world
        .grid
        .sample_free(&mut rpf_core::Stream::derive("b", &[]), 0.3)
        .unwrap();
    let full = world.cost_field(g).unwrap();
    let mut bounded = CostField::new();
    world.cost_field_bounded_into(g, 12, &mut bounded).unwrap();
    let (a, b) = (field_costs(world, &full), field_costs(world, &bounded));
    for (a, b) in a.iter().zip(&b) {
        if *a <= 12 {
            assert_eq!(a, b);
        } else {
            assert_eq!(*b, UNREACHABLE);
        }
    }
    assert_eq!(bounded.max_cost(), 12);
    let at12 = bounded.last_layer_states();
    assert!(!at12.is_empty());
    assert!(at12.iter().all(|&s| bounded.cost(s) == 12));
    assert_eq!(at12.len(), a.iter().filter(|&&c| c == 12).count());
}

#[test]
fn a_reused_field_searches_as_a_fresh_one() {
    // One field through bounded, lazy and full searches of other goals,
    // then a world of another shape and back: each search resets only the
    // rows the one before wrote, and must give a fresh field's costs.
    let world = house_world(0.5);
    let other = room(8.0, 6.0, &[[3.9, 0.0, 4.1, 4.5]]);
    let mut rng = rpf_core::Stream::derive("reused field", &[]);
    let mut reused = CostField::new();
    for round in 0..8u16 {
        let w = if round == 5 { &other } else { world };
        let g = w.grid.sample_free(&mut rng, 0.3).unwrap();
        let mut fresh = CostField::new();
        match round % 3 {
            0 => {
                w.cost_field_bounded_into(g, 5 + 4 * round, &mut reused)
                    .unwrap();
                w.cost_field_bounded_into(g, 5 + 4 * round, &mut fresh)
                    .unwrap();
            }
            1 => {
                w.cost_field_lazy_into(g, &mut reused).unwrap();
                w.cost_field_lazy_into(g, &mut fresh).unwrap();
                let p = w.grid.sample_pose(&mut rng, 0.2).unwrap();
                w.ensure_expert_at(&mut reused, &p).unwrap();
                w.ensure_expert_at(&mut fresh, &p).unwrap();
            }
            _ => {
                w.cost_field_into(g, &mut reused).unwrap();
                w.cost_field_into(g, &mut fresh).unwrap();
                assert_eq!(field_costs(w, &reused), reference_costs(w, &reused));
            }
        }
        assert_eq!(
            field_costs(w, &reused),
            field_costs(w, &fresh),
            "round {round}"
        );
        assert_eq!(reused.max_cost(), fresh.max_cost());
        assert_eq!(reused.reached_states(), fresh.reached_states());
        assert_eq!(reused.last_layer_states(), fresh.last_layer_states());
        // Resuming the reused field goes on as the fresh one does.
        let further = fresh.max_cost() + 3;
        w.extend_field(&mut reused, further).unwrap();
        w.extend_field(&mut fresh, further).unwrap();
        assert_eq!(
            field_costs(w, &reused),
            field_costs(w, &fresh),
            "round {round}"
        );
    }
}

#[test]
fn fields_are_checked_against_their_world() {
    let a = room(6.0, 6.0, &[]);
    let b = room(5.0, 6.0, &[]);
    let f = a.cost_field((3.0, 3.0)).unwrap();
    assert!(b.expert(&f).is_err());
}

#[test]
fn a_lazy_field_gives_the_complete_fields_labels_and_resumes_to_its_costs() {
    let world = house_world(0.5);
    let mut rng = rpf_core::Stream::derive("lazy field", &[]);
    let g = world.grid.sample_free(&mut rng, 0.3).unwrap();
    let full = world.cost_field(g).unwrap();
    assert!(full.is_complete());
    let ex_full = world.expert(&full).unwrap();
    let mut lazy = CostField::new();
    world.cost_field_lazy_into(g, &mut lazy).unwrap();
    assert_eq!(lazy.max_cost(), 0);
    assert!(!lazy.is_complete());
    // Poses ever farther from the goal, so that the field grows as an
    // episode's would, then anywhere. Each query's labels and value are
    // the complete field's.
    let mut last_bound = 0;
    let mut grew = 0;
    let mut asked = 0;
    for i in 0..600 {
        let (x, y) = if i < 400 {
            let (d, a) = (0.05 * i as f64, rng.uniform() * std::f64::consts::TAU);
            (g.0 + d * a.cos(), g.1 + d * a.sin())
        } else {
            world.grid.sample_free(&mut rng, 0.2).unwrap()
        };
        if !world.is_navigable(x, y) {
            continue;
        }
        asked += 1;
        let pose = Pose::new(x, y, rng.uniform() * std::f64::consts::TAU);
        world.ensure_expert_at(&mut lazy, &pose).unwrap();
        let ex = world.expert(&lazy).unwrap();
        assert_eq!(
            ex.value_and_good(&pose),
            ex_full.value_and_good(&pose),
            "pose {i}"
        );
        grew += usize::from(lazy.max_cost() > last_bound);
        last_bound = lazy.max_cost();
    }
    assert!(
        asked > 200 && grew > 5,
        "{asked} poses asked, the field grew {grew} times"
    );
    // Every state it holds is the complete field's, the rest lie beyond
    // its bound.
    let (a, b) = (field_costs(world, &full), field_costs(world, &lazy));
    for (a, b) in a.iter().zip(&b) {
        if *b != UNREACHABLE {
            assert_eq!(a, b);
        } else {
            assert!(*a > lazy.max_cost());
        }
    }
    // Extended to the end (in two pieces), it is the complete field.
    let part = lazy.max_cost() + 3;
    world.extend_field(&mut lazy, part).unwrap();
    world.extend_field(&mut lazy, UNREACHABLE).unwrap();
    assert!(lazy.is_complete());
    assert_eq!(field_costs(world, &lazy), field_costs(world, &full));
    assert_eq!(lazy.reached_states(), full.reached_states());
    assert_eq!(lazy.max_cost(), full.max_cost());
    // A bounded field resumes the same way.
    let mut bounded = CostField::new();
    world.cost_field_bounded_into(g, 12, &mut bounded).unwrap();
    assert!(!bounded.is_complete());
    world.extend_field(&mut bounded, UNREACHABLE).unwrap();
    assert_eq!(field_costs(world, &bounded), field_costs(world, &full));
    // A field of another world is refused.
    let room = room(8.0, 6.0, &[]);
    let err = room.extend_field(&mut bounded, 40).unwrap_err().to_string();
    assert!(err.contains("field"), "{err}");
}
