//! Hand-built scenes for tests.
#![allow(dead_code)]

use std::fmt::Write as _;
use std::path::Path;

/// OBJ text of an axis-aligned box (outward faces, bottom omitted when on
/// the floor) as object `name` with material `mat`; `base` is the index of
/// the first vertex it defines (1-based OBJ numbering continues from it).
pub fn box_obj(name: &str, mat: &str, min: [f32; 3], max: [f32; 3], base: &mut usize) -> String {
    let mut s = format!("o {name}\nusemtl {mat}\n");
    let [x0, y0, z0] = min;
    let [x1, y1, z1] = max;
    let v = [
        [x0, y0, z0],
        [x1, y0, z0],
        [x1, y1, z0],
        [x0, y1, z0],
        [x0, y0, z1],
        [x1, y0, z1],
        [x1, y1, z1],
        [x0, y1, z1],
    ];
    for p in v {
        let _ = writeln!(s, "v {} {} {}", p[0], p[1], p[2]);
    }
    let b = *base;
    // Faces counter-clockwise seen from outside.
    let faces = [
        [0, 1, 5, 4], // -y
        [1, 2, 6, 5], // +x
        [2, 3, 7, 6], // +y
        [3, 0, 4, 7], // -x
        [4, 5, 6, 7], // top
        [0, 3, 2, 1], // bottom
    ];
    for f in faces {
        let _ = writeln!(s, "f {} {} {} {}", b + f[0], b + f[1], b + f[2], b + f[3]);
    }
    *base += 8;
    s
}

/// A 4 m x 3 m room: floor, four 0.1 m thick walls 2.5 m high, and a
/// 1 m x 1 m x 0.8 m crate centred at (3.0, 1.5) (removable, named
/// `crate_0`). Interior x in [0.1, 3.9], y in [0.1, 2.9].
pub fn room_obj() -> String {
    let mut base = 1;
    let mut s = String::from("mtllib room.mtl\n");
    s += &box_obj(
        "floor",
        "grey",
        [0.0, 0.0, -0.02],
        [4.0, 3.0, 0.0],
        &mut base,
    );
    s += &box_obj(
        "wall_s",
        "white",
        [0.0, 0.0, 0.0],
        [4.0, 0.1, 2.5],
        &mut base,
    );
    s += &box_obj(
        "wall_n",
        "white",
        [0.0, 2.9, 0.0],
        [4.0, 3.0, 2.5],
        &mut base,
    );
    s += &box_obj(
        "wall_w",
        "white",
        [0.0, 0.1, 0.0],
        [0.1, 2.9, 2.5],
        &mut base,
    );
    s += &box_obj("wall_e", "red", [3.9, 0.1, 0.0], [4.0, 2.9, 2.5], &mut base);
    s += &box_obj(
        "crate_0",
        "wood",
        [2.5, 1.0, 0.0],
        [3.5, 2.0, 0.8],
        &mut base,
    );
    s
}

pub const ROOM_MTL: &str = "newmtl grey\nKd 0.5 0.5 0.5\n\nnewmtl white\nKd 0.9 0.9 0.9\n\nnewmtl red\nKd 0.9 0.1 0.1\n\nnewmtl wood\nKd 0.6 0.4 0.2\nmap_Kd tex/wood.png\n";

pub const ROOM_TOML: &str = r#"format = 1
id = "room"
split = "other"
removable = ["crate_0"]

[spawn]
min = [0.1, 0.1]
max = [3.9, 2.9]
"#;

/// A tiny valid PNG.
pub fn png_bytes() -> Vec<u8> {
    let img = image::RgbImage::from_fn(4, 4, |x, y| {
        image::Rgb([(x * 60) as u8, (y * 60) as u8, 100])
    });
    let mut out = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
        .unwrap();
    out
}

/// Write the hand-built room into `dir`.
pub fn write_room(dir: &Path) {
    std::fs::create_dir_all(dir.join("tex")).unwrap();
    std::fs::write(dir.join("scene.obj"), room_obj()).unwrap();
    std::fs::write(dir.join("room.mtl"), ROOM_MTL).unwrap();
    std::fs::write(dir.join("scene.toml"), ROOM_TOML).unwrap();
    std::fs::write(dir.join("tex/wood.png"), png_bytes()).unwrap();
}
