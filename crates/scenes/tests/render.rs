//! Behaviour of the CPU renderer against analytic expectations.

use rayon::prelude::*;
use rpf_core::Pose;
use rpf_scenes::format::SpawnRegion;
use rpf_scenes::render::{apply_shade, shade_factor};
use rpf_scenes::testing::{SceneBuilder, free_poses, synthetic_house, texture_from_fn};
use rpf_scenes::{Camera, Frame, Renderer, Scene};

fn spawn() -> SpawnRegion {
    SpawnRegion {
        min: [-1.0, -1.0],
        max: [1.0, 1.0],
    }
}

fn camera(size: u32, tilt: f32) -> Camera {
    Camera {
        width: size,
        height: size,
        tilt_deg: tilt,
        ..Camera::default()
    }
}

fn render(scene: &Scene, pose: Pose, cam: &Camera) -> Frame {
    let r = Renderer::new(scene, &scene.all_objects());
    let mut f = Frame::for_camera(cam);
    r.render(&pose, cam, &mut f);
    f
}

/// World direction of the ray through the centre of pixel (i, j), scaled so
/// that its component along the optical axis is 1.
fn ray(cam: &Camera, pose: &Pose, i: u32, j: u32) -> [f64; 3] {
    let (_, r, u, f) = cam.frame_axes(pose);
    let fl = f64::from(cam.focal_px());
    let dx = (f64::from(i) + 0.5 - 0.5 * f64::from(cam.width)) / fl;
    let dy = -(f64::from(j) + 0.5 - 0.5 * f64::from(cam.height)) / fl;
    [0, 1, 2].map(|k| f64::from(r[k]) * dx + f64::from(u[k]) * dy + f64::from(f[k]))
}

/// Depth at which the pixel's ray meets the plane n . p = d, if in front.
fn plane_depth(cam: &Camera, pose: &Pose, i: u32, j: u32, n: [f64; 3], d: f64) -> Option<f64> {
    let dir = ray(cam, pose, i, j);
    let eye = [pose.x, pose.y, f64::from(cam.eye_height)];
    let nd = n[0] * dir[0] + n[1] * dir[1] + n[2] * dir[2];
    let t = (d - (n[0] * eye[0] + n[1] * eye[1] + n[2] * eye[2])) / nd;
    (nd != 0.0 && t > 0.0).then_some(t)
}

/// A wall x = d, facing -x (towards the origin), 200 x 200 m.
fn wall_x(b: &mut SceneBuilder, d: f32, material: u32) {
    b.object("wall", false).grid(
        [d, -100.0, -100.0],
        [0.0, 0.0, 200.0],
        [0.0, 200.0, 0.0],
        1,
        1,
        1.0,
        [0.0, 0.0],
        material,
    );
}

/// A floor z = 0 of two triangles, 200 x 200 m around the origin, texture
/// coordinates (x, y) / repeat.
fn floor(b: &mut SceneBuilder, material: u32, repeat: f32) {
    let s = 100.0;
    let uv = |x: f32, y: f32| [x / repeat, y / repeat];
    b.object("floor", false);
    b.triangle(
        [[-s, -s, 0.0], [s, -s, 0.0], [s, s, 0.0]],
        [uv(-s, -s), uv(s, -s), uv(s, s)],
        material,
    );
    b.triangle(
        [[-s, -s, 0.0], [s, s, 0.0], [-s, s, 0.0]],
        [uv(-s, -s), uv(s, s), uv(-s, s)],
        material,
    );
}

#[test]
fn renderer_is_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<Renderer>();
    check::<Frame>();
}

#[test]
fn camera_defaults_and_serde() {
    let c = Camera::default();
    assert_eq!((c.width, c.height), (64, 64));
    assert_eq!((c.hfov_deg, c.eye_height, c.tilt_deg), (60.0, 1.2, 15.0));
    assert_eq!((c.near, c.far), (0.05, 50.0));
    let json = serde_json::to_string(&c).unwrap();
    assert_eq!(serde_json::from_str::<Camera>(&json).unwrap(), c);
    let partial: Camera = serde_json::from_str(r#"{"width": 224, "height": 112}"#).unwrap();
    assert_eq!(partial.hfov_deg, 60.0);
    assert!(
        (partial.vfov_deg() - 32.2).abs() < 0.1,
        "{}",
        partial.vfov_deg()
    );
}

#[test]
fn same_frames_with_one_or_two_threads() {
    let scene = synthetic_house(5);
    let renderer = Renderer::new(&scene, &scene.all_objects());
    let poses = free_poses(&scene, 50, 0.25, 11);
    let cam = Camera::default();
    let run = |threads: usize| -> Vec<(Vec<u8>, Vec<u8>)> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            poses
                .par_iter()
                .map_init(
                    || Frame::for_camera(&cam),
                    |f, p| {
                        renderer.render(p, &cam, f);
                        let depth = f.depth.iter().flat_map(|d| d.to_le_bytes()).collect();
                        (f.rgb.clone(), depth)
                    },
                )
                .collect()
        })
    };
    let one = run(1);
    let two = run(2);
    assert_eq!(one.len(), 50);
    assert!(one == two, "frames differ between thread counts");
    // A frame rendered after others into a reused buffer is the same too.
    let mut f = Frame::for_camera(&cam);
    for p in poses.iter().rev() {
        renderer.render(p, &cam, &mut f);
    }
    assert_eq!(f.rgb, one[0].0);
    // The views are real: most pixels see something, colours vary.
    let hit: usize = one
        .iter()
        .map(|(_, d)| d.chunks(4).filter(|b| b != &[0, 0, 0, 0]).count())
        .sum();
    assert!(hit > 50 * 64 * 64 * 9 / 10, "{hit}");
    let distinct: std::collections::HashSet<_> = one[0].0.chunks(3).collect();
    assert!(distinct.len() > 20);
}

#[test]
fn wall_ahead_gives_its_distance_and_colour() {
    for d in [0.3f32, 1.0, 2.5, 7.3, 20.0] {
        let mut b = SceneBuilder::new("wall");
        let red = b.flat_material("red", [1.0, 0.0, 0.0]);
        wall_x(&mut b, d, red);
        let scene = b.build(spawn());
        let cam = camera(64, 0.0);
        let f = render(&scene, Pose::new(0.0, 0.0, 0.0), &cam);
        // Tilt 0: the wall is perpendicular to the optical axis, so every
        // pixel has depth d.
        for (k, &z) in f.depth.iter().enumerate() {
            assert!((z - d).abs() < 0.01, "d {d}: pixel {k} depth {z}");
        }
        let c = f.pixel(32, 32);
        let expect = apply_shade(255, shade_factor([-1.0, 0.0, 0.0]));
        assert_eq!(c, [expect, 0, 0], "d {d}");
        assert!(c[0] > 120);
    }
}

#[test]
fn a_scenes_own_light_shades_it_and_the_default_light_is_the_fixed_one() {
    use rpf_scenes::format::Lighting;
    use rpf_scenes::render::Shading;
    let mut b = SceneBuilder::new("wall");
    let red = b.flat_material("red", [1.0, 0.0, 0.0]);
    wall_x(&mut b, 2.0, red);
    let mut scene = b.build(spawn());
    let cam = camera(16, 0.0);
    let pose = Pose::new(0.0, 0.0, 0.0);
    let default = render(&scene, pose, &cam);
    // The wall faces -x: a light from -x lights it fully, one from +x
    // leaves it the ambient term.
    for (direction, ambient, diffuse) in [([-1.0, 0.0, 0.0], 0.2, 0.8), ([1.0, 0.0, 0.0], 0.3, 0.6)]
    {
        scene.meta.lighting = Lighting {
            ambient,
            diffuse,
            direction,
        };
        let lit = render(&scene, pose, &cam);
        let facing = direction[0] < 0.0;
        let s = if facing { ambient + diffuse } else { ambient };
        let want = apply_shade(255, (s as f32 * 256.0 + 0.5) as u32);
        assert_eq!(lit.pixel(8, 8), [want, 0, 0], "light from {direction:?}");
        assert_ne!(lit.rgb, default.rgb);
        assert_eq!(lit.depth, default.depth);
    }
    scene.meta.lighting = Lighting::default();
    assert_eq!(render(&scene, pose, &cam).rgb, default.rgb);
    assert_eq!(Shading::of(&Lighting::default()), Shading::DEFAULT);
}

#[test]
fn tilted_camera_sees_floor_and_wall_at_analytic_depth() {
    for (wall, theta) in [(3.0f32, 0.0f64), (6.0, 0.0), (3.0, 0.5), (40.0, -0.3)] {
        let mut b = SceneBuilder::new("room");
        let grey = b.flat_material("grey", [0.5; 3]);
        let red = b.flat_material("red", [1.0, 0.0, 0.0]);
        floor(&mut b, grey, 1.0);
        wall_x(&mut b, wall, red);
        let scene = b.build(spawn());
        let cam = camera(64, 15.0);
        let pose = Pose::new(0.0, 0.0, theta);
        let f = render(&scene, pose, &cam);
        let mut checked = 0;
        for j in 0..64 {
            for i in 0..64 {
                let tf = plane_depth(&cam, &pose, i, j, [0.0, 0.0, 1.0], 0.0);
                let tw = plane_depth(&cam, &pose, i, j, [1.0, 0.0, 0.0], f64::from(wall));
                let want = match (tf, tw) {
                    (Some(a), Some(b)) => a.min(b),
                    (a, b) => a.or(b).unwrap_or(0.0),
                };
                let want = if want > 50.0 { 0.0 } else { want };
                // Skip the pixels on the floor-wall and far-plane borders.
                let border = |t: Option<f64>| t.is_some_and(|t| (t - want).abs() < 0.05 * want);
                if (border(tf) && border(tw)) || (want - 50.0).abs() < 2.0 {
                    continue;
                }
                let got = f64::from(f.depth_at(i, j));
                assert!(
                    (got - want).abs() < 0.01,
                    "wall {wall} theta {theta}: pixel ({i}, {j}) depth {got}, want {want}"
                );
                checked += 1;
            }
        }
        assert!(checked > 3800, "{checked}");
        // The centre pixel explicitly.
        let tf = plane_depth(&cam, &pose, 32, 32, [0.0, 0.0, 1.0], 0.0).unwrap();
        let tw = plane_depth(&cam, &pose, 32, 32, [1.0, 0.0, 0.0], f64::from(wall)).unwrap();
        assert!((f64::from(f.depth_at(32, 32)) - tf.min(tw)).abs() < 0.01);
        let c = f.pixel(32, 32);
        if tw < tf {
            assert!(c[0] > 120 && c[1] == 0 && c[2] == 0, "{c:?}");
        } else {
            assert_eq!(c[0], c[1]);
        }
    }
}

#[test]
fn near_plane_clipping_leaves_no_holes() {
    // A low camera close to a wall on a floor of two huge triangles whose
    // vertices lie far behind the camera: floor triangles cross the near
    // plane and reach far outside the guard band.
    for theta in [0.0f64, 0.4, -1.1, 2.9] {
        let (s, c) = theta.sin_cos();
        let mut b = SceneBuilder::new("near");
        let grey = b.flat_material("grey", [0.5; 3]);
        let blue = b.flat_material("blue", [0.0, 0.0, 1.0]);
        floor(&mut b, grey, 1.0);
        // A wall 0.5 m ahead, perpendicular to the heading, facing the
        // camera.
        let d = 0.5f32;
        let (cx, cy) = (d * c as f32, d * s as f32);
        let side = [-(s as f32) * 50.0, c as f32 * 50.0, 0.0];
        b.object("wall", false).grid(
            [cx - side[0], cy - side[1], 0.0],
            [0.0, 0.0, 3.0],
            [2.0 * side[0], 2.0 * side[1], 0.0],
            1,
            1,
            1.0,
            [0.0, 0.0],
            blue,
        );
        let scene = b.build(spawn());
        let cam = Camera {
            eye_height: 0.3,
            ..camera(64, 15.0)
        };
        let pose = Pose::new(0.0, 0.0, theta);
        let f = render(&scene, pose, &cam);
        let mut floor_pixels = 0;
        for j in 0..64 {
            for i in 0..64 {
                let tf = plane_depth(&cam, &pose, i, j, [0.0, 0.0, 1.0], 0.0);
                let tw = plane_depth(&cam, &pose, i, j, [c, s, 0.0], f64::from(d));
                let want = match (tf, tw) {
                    (Some(a), Some(b)) => a.min(b),
                    (a, b) => a.or(b).unwrap_or(0.0),
                };
                let got = f64::from(f.depth_at(i, j));
                assert!(got > 0.0, "theta {theta}: hole at ({i}, {j})");
                if tf.is_some_and(|t| t < want + 1e-9) && tw.is_some_and(|t| t > want * 1.05) {
                    floor_pixels += 1;
                    assert!((got - want).abs() < 0.01, "({i}, {j}) {got} {want}");
                }
            }
        }
        // The bottom rows see the floor.
        assert!(floor_pixels >= 3 * 64, "{floor_pixels}");
    }
}

#[test]
fn fine_mesh_leaves_no_cracks() {
    // A 3 x 3 m plane 1.5 m ahead made of 60 x 60 cells with jittered
    // shared vertices, tilted against the view.
    let n = 60;
    let mut rnd = 12345u32;
    let mut jit = || {
        rnd = rnd.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        ((rnd >> 8) as f32 / (1u32 << 24) as f32 - 0.5) * 0.6
    };
    let mut pts = vec![[0.0f32; 3]; (n + 1) * (n + 1)];
    for y in 0..=n {
        for x in 0..=n {
            let inner = x > 0 && y > 0 && x < n && y < n;
            let (jx, jy) = if inner { (jit(), jit()) } else { (0.0, 0.0) };
            let u = (x as f32 + jx) / n as f32 * 3.0 - 1.5;
            let v = (y as f32 + jy) / n as f32 * 3.0 - 1.5;
            // Plane through (1.5, 0, 1.2), slanted in x.
            pts[y * (n + 1) + x] = [1.5 + 0.3 * u, u, 1.2 + v];
        }
    }
    for size in [64u32, 97, 128] {
        let mut b = SceneBuilder::new("mesh");
        let m = b.flat_material("m", [0.2, 0.7, 0.3]);
        b.object("mesh", false);
        for y in 0..n {
            for x in 0..n {
                let p00 = pts[y * (n + 1) + x];
                let p10 = pts[y * (n + 1) + x + 1];
                let p01 = pts[(y + 1) * (n + 1) + x];
                let p11 = pts[(y + 1) * (n + 1) + x + 1];
                // Front faces towards -x (the camera): counter-clockwise
                // seen from the origin.
                b.triangle([p00, p11, p10], [[0.0; 2]; 3], m);
                b.triangle([p00, p01, p11], [[0.0; 2]; 3], m);
            }
        }
        let scene = b.build(spawn());
        let cam = camera(size, 0.0);
        let f = render(&scene, Pose::new(0.0, 0.0, 0.0), &cam);
        let holes = f.depth.iter().filter(|&&d| d == 0.0).count();
        assert_eq!(holes, 0, "size {size}");
        // Depth follows the plane x = 1.5 + 0.3 y (in metres along +x).
        let pose = Pose::new(0.0, 0.0, 0.0);
        let nrm = [1.0 / 1.09f64.sqrt(), -0.3 / 1.09f64.sqrt(), 0.0];
        let dd = 1.5 * nrm[0];
        for j in (0..size).step_by(7) {
            for i in (0..size).step_by(7) {
                let want = plane_depth(&cam, &pose, i, j, nrm, dd).unwrap();
                let got = f64::from(f.depth_at(i, j));
                assert!((got - want).abs() < 0.01, "({i}, {j}) {got} {want}");
            }
        }
    }
}

/// Texel (column, row) of a `size` x `size` texture at texture coordinates
/// (u, v) (OBJ convention, repeat), and the distance to the nearest texel
/// edge.
fn texel_of(u: f64, v: f64, size: f64) -> (u32, u32, f64) {
    let s = u * size;
    let t = (1.0 - v) * size;
    let edge = (s - s.round()).abs().min((t - t.round()).abs());
    (
        s.floor().rem_euclid(size) as u32,
        t.floor().rem_euclid(size) as u32,
        edge,
    )
}

#[test]
fn floor_texture_is_perspective_correct() {
    // Power-of-two and other sizes take different sampling paths.
    for (tw, th) in [(16u32, 16u32), (12, 10)] {
        perspective_case(tw, th);
    }
}

fn perspective_case(tw: u32, th: u32) {
    // Every texel has its own colour.
    let colour = |x: u32, y: u32| [(x * 16 + 5) as u8, (y * 16 + 5) as u8, ((x + y) * 7) as u8];
    let repeat = 2.0f32;
    let mut b = SceneBuilder::new("tex");
    let t = b.texture(texture_from_fn("t.png", tw, th, colour));
    let m = b.textured_material("t", t);
    floor(&mut b, m, repeat);
    let scene = b.build(spawn());
    let sf = shade_factor([0.0, 0.0, 1.0]);
    for (pose, res) in [
        (Pose::new(0.3, -0.2, 0.4), 64u32),
        (Pose::new(-3.7, 5.1, -2.0), 96),
        (Pose::new(0.0, 0.0, 0.0), 128),
    ] {
        let cam = camera(res, 25.0);
        let f = render(&scene, pose, &cam);
        let mut checked = 0;
        for j in 0..res {
            for i in 0..res {
                let Some(t) = plane_depth(&cam, &pose, i, j, [0.0, 0.0, 1.0], 0.0) else {
                    continue;
                };
                // Near the camera, a texel (12.5 cm) spans at least 2
                // pixels: no minification.
                if t > 1.8 {
                    continue;
                }
                let dir = ray(&cam, &pose, i, j);
                let x = pose.x + t * dir[0];
                let y = pose.y + t * dir[1];
                let (u, v) = (x / f64::from(repeat), y / f64::from(repeat));
                let (tx, _, ex) = texel_of(u, v, f64::from(tw));
                let (_, ty, ey) = texel_of(u, v, f64::from(th));
                let edge = ex.min(ey);
                if edge < 0.02 {
                    continue;
                }
                let want = colour(tx, ty).map(|c| apply_shade(c, sf));
                assert_eq!(
                    f.pixel(i, j),
                    want,
                    "{tw}x{th}, pose {pose:?}: pixel ({i}, {j})"
                );
                checked += 1;
            }
        }
        assert!(checked > (res * res / 5) as usize, "{checked}");
    }
}

#[test]
fn distant_fine_texture_is_filtered() {
    // One-texel black and white checker, 1 cm texels: beyond a few metres a
    // pixel spans many texels and must show their average, not a sparkle.
    let mut b = SceneBuilder::new("fine");
    let t = b.texture(texture_from_fn("c.png", 256, 256, |x, y| {
        if (x + y) % 2 == 0 { [255; 3] } else { [0; 3] }
    }));
    let m = b.textured_material("c", t);
    floor(&mut b, m, 2.56);
    let scene = b.build(spawn());
    let cam = Camera::default();
    let f = render(&scene, Pose::new(0.1, 0.2, 0.3), &cam);
    // Linear-light average of black and white is sRGB 188.
    let grey = apply_shade(188, shade_factor([0.0, 0.0, 1.0]));
    let mut n = 0;
    for j in 0..64 {
        for i in 0..64 {
            let d = f.depth_at(i, j);
            if d > 3.0 {
                let c = f.pixel(i, j);
                assert!(
                    c[0].abs_diff(grey) <= 2,
                    "({i}, {j}) depth {d}: {c:?} vs {grey}"
                );
                n += 1;
            }
        }
    }
    assert!(n > 500, "{n}");
}

#[test]
fn back_faces_are_culled_unless_double_sided() {
    for double in [false, true] {
        // Wall x = 2 with its front towards +x, away from the camera.
        let mut b = SceneBuilder::new("back");
        b.double_sided(double);
        let m = b.flat_material("m", [0.2, 0.6, 1.0]);
        b.object("wall", false).grid(
            [2.0, -100.0, -20.0],
            [0.0, 200.0, 0.0],
            [0.0, 0.0, 40.0],
            1,
            1,
            1.0,
            [0.0, 0.0],
            m,
        );
        let scene = b.build(spawn());
        assert_eq!(scene.triangles[0].normal(), [1.0, 0.0, 0.0]);
        let f = render(&scene, Pose::new(0.0, 0.0, 0.0), &camera(32, 0.0));
        if double {
            assert!(f.depth.iter().all(|&d| (d - 2.0).abs() < 0.01));
            // Shaded with the flipped normal, which faces the camera.
            let s = shade_factor([-1.0, 0.0, 0.0]);
            let want = [51u8, 153, 255].map(|c| apply_shade(c, s));
            assert_eq!(f.pixel(5, 20), want);
            assert_ne!(s, shade_factor([1.0, 0.0, 0.0]));
        } else {
            assert!(f.depth.iter().all(|&d| d == 0.0));
            assert!(f.rgb.iter().all(|&c| c == 0));
        }
        // Seen from behind (the front side), it is drawn either way, with
        // the front normal's shade.
        let f = render(
            &scene,
            Pose::new(4.0, 0.0, std::f64::consts::PI),
            &camera(32, 0.0),
        );
        assert!(f.depth.iter().all(|&d| (d - 2.0).abs() < 0.01));
        let want = [51u8, 153, 255].map(|c| apply_shade(c, shade_factor([1.0, 0.0, 0.0])));
        assert_eq!(f.pixel(5, 20), want);
    }
}

#[test]
fn far_plane_and_background() {
    for (d, seen) in [(40.0f32, true), (60.0, false)] {
        let mut b = SceneBuilder::new("far");
        let m = b.flat_material("m", [1.0; 3]);
        wall_x(&mut b, d, m);
        let scene = b.build(spawn());
        let f = render(&scene, Pose::new(0.0, 0.0, 0.0), &camera(16, 0.0));
        assert_eq!(f.depth.iter().all(|&z| z > 0.0), seen, "{d}");
        assert_eq!(f.depth.iter().all(|&z| z == 0.0), !seen, "{d}");
    }
    // Looking away from everything: black, depth 0.
    let mut b = SceneBuilder::new("empty");
    let m = b.flat_material("m", [1.0; 3]);
    wall_x(&mut b, 5.0, m);
    let scene = b.build(spawn());
    let f = render(
        &scene,
        Pose::new(0.0, 0.0, std::f64::consts::PI),
        &camera(16, 0.0),
    );
    assert!(f.rgb.iter().all(|&c| c == 0) && f.depth.iter().all(|&z| z == 0.0));
}

#[test]
fn object_mask_selects_what_is_drawn() {
    let mut b = SceneBuilder::new("mask");
    let m = b.flat_material("m", [1.0, 1.0, 0.0]);
    b.object("box", true)
        .cuboid([2.0, -0.5, 0.5], [3.0, 0.5, 1.5], 0.0, m);
    let scene = b.build(spawn());
    let cam = camera(32, 0.0);
    let pose = Pose::new(0.0, 0.0, 0.0);
    let mut f = Frame::new(1, 1);
    Renderer::new(&scene, &scene.all_objects()).render(&pose, &cam, &mut f);
    assert_eq!((f.width, f.height, f.rgb.len()), (32, 32, 32 * 32 * 3));
    assert!((f.depth_at(16, 16) - 2.0).abs() < 0.01);
    let hidden = rpf_scenes::ObjectMask(vec![false]);
    Renderer::new(&scene, &hidden).render(&pose, &cam, &mut f);
    assert!(f.depth.iter().all(|&z| z == 0.0));
    assert_eq!(Renderer::new(&scene, &hidden).triangle_count(), 0);
}

#[test]
fn png_round_trip() {
    let scene = synthetic_house(2);
    let pose = free_poses(&scene, 1, 0.3, 4)[0];
    let f = render(&scene, pose, &Camera::default());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("view.png");
    f.save_png(&path).unwrap();
    let back = image::open(&path).unwrap().to_rgb8();
    assert_eq!(back.dimensions(), (64, 64));
    assert_eq!(back.into_raw(), f.rgb);
}

#[test]
fn odd_and_tiny_image_sizes() {
    let mut b = SceneBuilder::new("wall");
    let red = b.flat_material("red", [1.0, 0.0, 0.0]);
    let t = b.texture(texture_from_fn("t.png", 8, 8, |x, _| [x as u8 * 30, 0, 0]));
    let tex = b.textured_material("t", t);
    wall_x(&mut b, 3.0, red);
    // A textured strip in front of the left half.
    b.object("strip", false).grid(
        [2.0, 0.0, -100.0],
        [0.0, 0.0, 200.0],
        [0.0, 100.0, 0.0],
        1,
        1,
        1.0,
        [0.0, 0.0],
        tex,
    );
    let scene = b.build(spawn());
    let renderer = Renderer::new(&scene, &scene.all_objects());
    for (w, h) in [
        (1u32, 1u32),
        (2, 3),
        (3, 2),
        (5, 7),
        (7, 5),
        (13, 1),
        (1, 13),
        (66, 9),
    ] {
        let cam = Camera {
            width: w,
            height: h,
            ..camera(w, 0.0)
        };
        let mut f = Frame::new(0, 0);
        renderer.render(&Pose::new(0.0, 0.0, 0.0), &cam, &mut f);
        assert_eq!((f.width, f.height), (w, h));
        for j in 0..h {
            for i in 0..w {
                let d = f.depth_at(i, j);
                // Left of the centre (+y) the strip at x = 2, else the wall.
                let left = (f64::from(i) + 0.5) < 0.5 * f64::from(w);
                let want = if left { 2.0 } else { 3.0 };
                assert!((d - want).abs() < 0.01, "{w}x{h} ({i}, {j}): {d}");
            }
        }
    }
    let mut f = Frame::new(4, 4);
    renderer.render(&Pose::new(0.0, 0.0, 0.0), &camera(0, 0.0), &mut f);
    assert!(f.rgb.is_empty() && f.depth.is_empty());
}
