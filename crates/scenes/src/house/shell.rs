//! The shell of a house: per-room floor, wall and ceiling materials, the
//! floors, ceilings and walls of the rooms, and the door frames.

use rpf_core::Stream;

use super::build::ObjBuilder;
use super::layout::{DOOR_H, Door, Layout, Side, WALL_H, WALL_T};
use super::palette::{Textures, plain};
use super::textures::{self, hsv};

/// Floor texture repeat (metres per texture tile).
const FLOOR_REP: f32 = 1.5;
/// Wall texture repeat along the wall (metres per texture tile).
const WALL_REP: f32 = 1.2;

/// The floor, wall and ceiling material of every room.
pub(super) struct RoomSurfaces {
    pub floor: Vec<usize>,
    pub wall: Vec<usize>,
    pub ceiling: Vec<usize>,
    /// Per room, one side (index into [`Layout::sides`]) painted in another
    /// material.
    pub accent: Vec<Option<(usize, usize)>>,
    /// The material of door frames, when not the wall's.
    pub trim: Option<usize>,
}

/// Draw every room's floor, wall and ceiling materials.
pub(super) fn room_surfaces(
    b: &mut ObjBuilder,
    tex: &mut Textures,
    layout: &Layout,
    rng: &mut Stream,
) -> RoomSurfaces {
    let mut floor_mat = Vec::new();
    let mut wall_mat = Vec::new();
    let mut ceiling_mat = Vec::new();
    for i in 0..layout.rooms.len() {
        let hue = rng.uniform();
        let fk = textures::FLOOR_KINDS[rng.index(textures::FLOOR_KINDS.len())];
        let (fbase, faccent) = floor_colours(rng, fk);
        floor_mat.push(tex.add(b, "floor", i, &textures::floor(rng, fk, fbase, faccent)));
        let wk = textures::WALL_KINDS[rng.index(textures::WALL_KINDS.len())];
        let wbase = hsv(hue, rng.range(0.05, 0.45), rng.range(0.65, 0.95));
        let waccent = hsv(
            hue + rng.range(-0.15, 0.15) + if rng.bernoulli(0.4) { 0.5 } else { 0.0 },
            rng.range(0.2, 0.6),
            rng.range(0.35, 0.8),
        );
        wall_mat.push(tex.add(b, "wall", i, &textures::wall(rng, wk, wbase, waccent)));
        ceiling_mat.push(plain(
            b,
            &format!("ceiling_{i}"),
            hsv(hue, rng.range(0.0, 0.08), rng.range(0.85, 0.97)),
        ));
    }
    RoomSurfaces {
        accent: vec![None; floor_mat.len()],
        floor: floor_mat,
        wall: wall_mat,
        ceiling: ceiling_mat,
        trim: None,
    }
}

/// Base and accent colour of a floor of kind `fk`.
fn floor_colours(rng: &mut Stream, fk: &str) -> ([f32; 3], [f32; 3]) {
    match fk {
        "planks" | "parquet" => (
            hsv(
                rng.range(0.04, 0.11),
                rng.range(0.35, 0.7),
                rng.range(0.35, 0.8),
            ),
            hsv(
                rng.range(0.04, 0.11),
                rng.range(0.35, 0.7),
                rng.range(0.3, 0.7),
            ),
        ),
        "carpet" => (
            hsv(rng.uniform(), rng.range(0.2, 0.6), rng.range(0.35, 0.8)),
            hsv(rng.uniform(), rng.range(0.2, 0.6), rng.range(0.35, 0.8)),
        ),
        _ => (
            hsv(rng.uniform(), rng.range(0.0, 0.25), rng.range(0.55, 0.95)),
            hsv(rng.uniform(), rng.range(0.1, 0.5), rng.range(0.3, 0.7)),
        ),
    }
}

/// Every room's floor, ceiling and walls, one object each.
pub(super) fn rooms(b: &mut ObjBuilder, layout: &Layout, surfaces: &RoomSurfaces) {
    for (i, room) in layout.rooms.iter().enumerate() {
        let [x0, y0, x1, y1] = room.inner();
        b.object(&format!("room{i}_floor"));
        b.quad(
            surfaces.floor[i],
            [x0, y0, 0.0],
            [x1 - x0, 0.0, 0.0],
            [0.0, y1 - y0, 0.0],
            [x0 / FLOOR_REP, y0 / FLOOR_REP],
            [FLOOR_REP; 2],
        );
        b.object(&format!("room{i}_ceiling"));
        b.quad(
            surfaces.ceiling[i],
            [x0, y0, WALL_H],
            [0.0, y1 - y0, 0.0],
            [x1 - x0, 0.0, 0.0],
            [0.0, 0.0],
            [1.0, 1.0],
        );
        b.object(&format!("room{i}_walls"));
        for (k, side) in layout.sides(i).iter().enumerate() {
            let material = match surfaces.accent[i] {
                Some((side_k, m)) if side_k == k => m,
                _ => surfaces.wall[i],
            };
            wall(b, side, material);
        }
    }
}

/// One side of a room: full-height spans between the openings, and the
/// wall above each opening.
fn wall(b: &mut ObjBuilder, side: &Side, material: usize) {
    for (s0, s1) in side.spans() {
        let p = side.at(s0);
        b.quad(
            material,
            [p[0], p[1], 0.0],
            [side.e[0] * (s1 - s0), side.e[1] * (s1 - s0), 0.0],
            [0.0, 0.0, WALL_H],
            [s0 / WALL_REP, 0.0],
            [WALL_REP, WALL_H],
        );
    }
    for &(a, c) in &side.openings {
        let p = side.at(a);
        b.quad(
            material,
            [p[0], p[1], DOOR_H],
            [side.e[0] * (c - a), side.e[1] * (c - a), 0.0],
            [0.0, 0.0, WALL_H - DOOR_H],
            [a / WALL_REP, DOOR_H / WALL_H],
            [WALL_REP, WALL_H],
        );
    }
}

/// Door frames, one object each: jambs, soffit and the floor of the
/// opening, in the trim (else the wall) and floor materials of the door's
/// first room.
pub(super) fn door_frames(b: &mut ObjBuilder, layout: &Layout, surfaces: &RoomSurfaces) {
    for (k, d) in layout.doors.iter().enumerate() {
        b.object(&format!("door_{k}"));
        let wm = surfaces.trim.unwrap_or(surfaces.wall[d.a]);
        let fm = surfaces.floor[d.a];
        if d.vertical {
            door_frame_vertical(b, d, wm, fm);
        } else {
            door_frame_horizontal(b, d, wm, fm);
        }
    }
}

/// The frame of a door in a wall along y (at x = `d.line`).
fn door_frame_vertical(b: &mut ObjBuilder, d: &Door, wm: usize, fm: usize) {
    let h = WALL_T / 2.0;
    let (l, d0, d1) = (d.line, d.d0, d.d1);
    let sc = [WALL_REP, WALL_H];
    b.quad(
        wm,
        [l + h, d0, 0.0],
        [-WALL_T, 0.0, 0.0],
        [0.0, 0.0, DOOR_H],
        [0.0, 0.0],
        sc,
    );
    b.quad(
        wm,
        [l - h, d1, 0.0],
        [WALL_T, 0.0, 0.0],
        [0.0, 0.0, DOOR_H],
        [0.0, 0.0],
        sc,
    );
    b.quad(
        wm,
        [l - h, d0, DOOR_H],
        [0.0, d1 - d0, 0.0],
        [WALL_T, 0.0, 0.0],
        [0.0, 0.0],
        sc,
    );
    b.quad(
        fm,
        [l - h, d0, 0.0],
        [WALL_T, 0.0, 0.0],
        [0.0, d1 - d0, 0.0],
        [(l - h) / FLOOR_REP, d0 / FLOOR_REP],
        [FLOOR_REP; 2],
    );
}

/// The frame of a door in a wall along x (at y = `d.line`).
fn door_frame_horizontal(b: &mut ObjBuilder, d: &Door, wm: usize, fm: usize) {
    let h = WALL_T / 2.0;
    let (l, d0, d1) = (d.line, d.d0, d.d1);
    let sc = [WALL_REP, WALL_H];
    b.quad(
        wm,
        [d0, l - h, 0.0],
        [0.0, WALL_T, 0.0],
        [0.0, 0.0, DOOR_H],
        [0.0, 0.0],
        sc,
    );
    b.quad(
        wm,
        [d1, l + h, 0.0],
        [0.0, -WALL_T, 0.0],
        [0.0, 0.0, DOOR_H],
        [0.0, 0.0],
        sc,
    );
    b.quad(
        wm,
        [d0, l - h, DOOR_H],
        [0.0, WALL_T, 0.0],
        [d1 - d0, 0.0, 0.0],
        [0.0, 0.0],
        sc,
    );
    b.quad(
        fm,
        [d0, l - h, 0.0],
        [d1 - d0, 0.0, 0.0],
        [0.0, WALL_T, 0.0],
        [d0 / FLOOR_REP, (l - h) / FLOOR_REP],
        [FLOOR_REP; 2],
    );
}
