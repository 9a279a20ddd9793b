//! Scene format: loading, content hashes, generated houses, world variants
//! and every bad input the loader must refuse.

mod common;

use std::fs;
use std::path::Path;

use rpf_scenes::format::{self, SIDECAR};
use rpf_scenes::house;
use rpf_scenes::{SceneError, Split, load_scene};

fn load_err(dir: &Path) -> String {
    match load_scene(dir) {
        Ok(_) => panic!(
            "scene in {} loaded but should have been refused",
            dir.display()
        ),
        Err(e) => e.to_string(),
    }
}

#[test]
fn hand_built_room_loads() {
    let t = tempfile::tempdir().unwrap();
    common::write_room(t.path());
    let s = load_scene(t.path()).unwrap();
    assert_eq!(s.meta.id, "room");
    assert_eq!(s.objects.len(), 6);
    // floor 6 faces + 4 walls x 6 + crate 6, two triangles each.
    assert_eq!(s.triangles.len(), 6 * 6 * 2);
    let c = &s.objects[s.object_index("crate_0").unwrap()];
    assert!(c.removable);
    assert!(!s.objects[s.object_index("wall_e").unwrap()].removable);
    assert_eq!(s.textures.len(), 1);
    assert_eq!(s.textures[0].name, "tex/wood.png");
    assert_eq!((s.textures[0].width, s.textures[0].height), (4, 4));
    let red = s.materials.iter().find(|m| m.name == "red").unwrap();
    assert_eq!(red.diffuse, [0.9, 0.1, 0.1]);
    assert!((s.bounds.max[0] - 4.0).abs() < 1e-6 && (s.bounds.max[2] - 2.5).abs() < 1e-6);
}

#[test]
fn units_and_y_up_are_converted() {
    let t = tempfile::tempdir().unwrap();
    let a = t.path().join("m");
    common::write_room(&a);
    // The same room in centimetres with y up: (x, y, z) -> (x, z, -y) * 100.
    let b = t.path().join("cm");
    common::write_room(&b);
    let obj: String = common::room_obj()
        .lines()
        .map(|l| {
            if let Some(rest) = l.strip_prefix("v ") {
                let v: Vec<f32> = rest
                    .split_whitespace()
                    .map(|x| x.parse().unwrap())
                    .collect();
                format!("v {} {} {}\n", v[0] * 100.0, v[2] * 100.0, -v[1] * 100.0)
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    fs::write(b.join("scene.obj"), obj).unwrap();
    let toml = common::ROOM_TOML.replace(
        "split = \"other\"",
        "split = \"other\"\nunits = \"cm\"\nup = \"y\"",
    );
    fs::write(b.join("scene.toml"), toml).unwrap();
    let sa = load_scene(&a).unwrap();
    let sb = load_scene(&b).unwrap();
    assert_eq!(sa.triangles.len(), sb.triangles.len());
    for (ta, tb) in sa.triangles.iter().zip(&sb.triangles) {
        for k in 0..3 {
            for d in 0..3 {
                assert!(
                    (ta.v[k][d] - tb.v[k][d]).abs() < 1e-4,
                    "{:?} vs {:?}",
                    ta.v,
                    tb.v
                );
            }
        }
    }
}

#[test]
fn generated_house_round_trips_through_disk() {
    let files = house::generate_house(Split::Train, 0).unwrap();
    let again = house::generate_house(Split::Train, 0).unwrap();
    assert_eq!(files, again, "generation must be deterministic");
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("train-0000");
    files.write_to(&dir).unwrap();
    let from_disk = load_scene(&dir).unwrap();
    let from_mem = format::load_from(&files).unwrap();
    assert_eq!(from_disk.content_hash, files.content_hash());
    assert_eq!(from_disk.content_hash, from_mem.content_hash);
    assert_eq!(from_disk.triangles, from_mem.triangles);
    assert_eq!(from_disk.materials, from_mem.materials);
    assert_eq!(from_disk.textures, from_mem.textures);
    assert_eq!(
        from_disk.meta.generator.as_ref().unwrap().seed,
        house::house_seed(Split::Train, 0)
    );
    assert!(from_disk.objects.len() > 20, "a house has many objects");
    assert!(from_disk.objects.iter().any(|o| o.removable));
    assert!(
        from_disk
            .objects
            .iter()
            .any(|o| o.name.starts_with("picture_"))
    );
    // Rewriting identical content keeps the hash; the directory is complete.
    files.write_to(&dir).unwrap();
    assert_eq!(format::content_hash(&dir).unwrap(), files.content_hash());
    let names: Vec<_> = fs::read_dir(t.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        names.len(),
        1,
        "no temporary directories left behind: {names:?}"
    );
}

#[test]
fn splits_use_disjoint_seeds_and_differ() {
    let mut seeds = std::collections::BTreeSet::new();
    for split in [Split::Train, Split::Val, Split::Test] {
        for i in [0, 1, 1000, u32::MAX] {
            assert!(seeds.insert(house::house_seed(split, i)));
        }
    }
    let a = house::generate_house(Split::Train, 3).unwrap();
    let b = house::generate_house(Split::Test, 3).unwrap();
    assert_ne!(a.content_hash(), b.content_hash());
}

#[test]
fn textured_houses_keep_the_hashes_the_committed_manifests_recorded() {
    // The styles reshaped the generator's code; the textured houses every
    // committed suite was frozen from must not have changed by one byte.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../manifests/eval");
    let mut checked = std::collections::BTreeSet::new();
    for name in ["val-base.json", "base-follow.json", "length-follow.json"] {
        let text = fs::read_to_string(root.join(name)).unwrap();
        let m: serde_json::Value = serde_json::from_str(&text).unwrap();
        // The first two scenes of each suite (both size classes).
        for e in m["scenes"].as_array().unwrap().iter().take(2) {
            let g = &e["generator"];
            let size = match g["size"].as_str() {
                None => house::HouseSize::Standard,
                Some("large") => house::HouseSize::Large,
                Some(other) => panic!("unknown size {other}"),
            };
            let split: Split = serde_json::from_value(e["split"].clone()).unwrap();
            let id = e["id"].as_str().unwrap();
            let files = house::generate_house_with(
                id,
                split,
                g["seed"].as_u64().unwrap(),
                size,
                house::HouseStyle::Textured,
            )
            .unwrap();
            assert_eq!(
                files.content_hash().to_hex(),
                e["hash"].as_str().unwrap(),
                "{id} of {name}"
            );
            checked.insert(id.to_string());
        }
    }
    assert!(checked.iter().any(|id| id.contains("large")), "{checked:?}");
}

#[test]
fn every_style_is_deterministic_flat_lit_and_named_for_itself() {
    use house::{HouseSize, HouseStyle};
    let mut seeds = std::collections::BTreeSet::new();
    for style in HouseStyle::ALL {
        for split in [Split::Train, Split::Val, Split::Test] {
            for size in [HouseSize::Standard, HouseSize::Large] {
                let seed = house::house_seed_styled(split, 7, size, style);
                if style == HouseStyle::Flat {
                    // The textured houses' seeds: the same houses.
                    let textured = house::house_seed_styled(split, 7, size, HouseStyle::Textured);
                    assert_eq!(seed, textured);
                } else {
                    assert!(seeds.insert(seed));
                }
            }
        }
    }
    for (id, parsed) in [
        (
            "train-0003",
            Some((Split::Train, 3, HouseSize::Standard, HouseStyle::Textured)),
        ),
        (
            "test-large-0002",
            Some((Split::Test, 2, HouseSize::Large, HouseStyle::Textured)),
        ),
        (
            "val-painted-0001",
            Some((Split::Val, 1, HouseSize::Standard, HouseStyle::Painted)),
        ),
        (
            "test-large-open-0010",
            Some((Split::Test, 10, HouseSize::Large, HouseStyle::Open)),
        ),
        (
            "test-flat-0004",
            Some((Split::Test, 4, HouseSize::Standard, HouseStyle::Flat)),
        ),
        ("val-textured-0001", None),
        ("val-open-large-0001", None),
        ("val-1", None),
        ("kitchen", None),
    ] {
        assert_eq!(house::parse_house_id(id), parsed, "{id}");
    }
    let textured = house::generate_house(Split::Val, 1).unwrap();
    for style in [HouseStyle::Painted, HouseStyle::Open, HouseStyle::Varied] {
        let files =
            house::generate_house_styled(Split::Val, 1, HouseSize::Standard, style).unwrap();
        let again =
            house::generate_house_styled(Split::Val, 1, HouseSize::Standard, style).unwrap();
        assert!(files == again, "{style}: same seed, same bytes");
        assert_ne!(files.content_hash(), textured.content_hash());
        let scene = format::load_from(&files).unwrap();
        assert_eq!(scene.meta.id, format!("val-{style}-0001"));
        let g = scene.meta.generator.as_ref().unwrap();
        assert_eq!(g.style, style);
        assert_eq!(
            g.seed,
            house::house_seed_styled(Split::Val, 1, HouseSize::Standard, style)
        );
        // Flat: no texture at all; lit by a light of its own.
        assert!(scene.textures.is_empty(), "{style} has textures");
        assert!(scene.materials.iter().all(|m| m.texture.is_none()));
        assert!(!scene.meta.lighting.is_default());
        assert!(scene.meta.lighting.problem().is_none());
        assert!(scene.objects.iter().any(|o| o.name.ends_with("_skirting")));
        assert!(scene.objects.iter().any(|o| o.removable));
        // The sidecar names the style, so that a fresh clone regenerates it.
        let sidecar = String::from_utf8(files.files[SIDECAR].clone()).unwrap();
        assert!(
            sidecar.contains(&format!("style = \"{style}\"")),
            "{sidecar}"
        );
        assert!(sidecar.contains("[lighting]"), "{sidecar}");
        let again = house::generate_house_with(&scene.meta.id, Split::Val, g.seed, g.size, g.style)
            .unwrap();
        assert_eq!(again.content_hash(), files.content_hash());
    }
}

#[test]
fn varied_houses_paint_in_colours_the_painted_style_never_draws() {
    use house::{HouseSize, HouseStyle};
    // (max - min) of each channel's share and the darkest floor, over the
    // walls and floors of six houses of a style.
    let survey = |style: HouseStyle| {
        let (mut sat, mut dark_floor) = (Vec::new(), f32::MAX);
        let mut ambient = Vec::new();
        for i in 0..6 {
            let files =
                house::generate_house_styled(Split::Val, i, HouseSize::Standard, style).unwrap();
            let scene = format::load_from(&files).unwrap();
            ambient.push(scene.meta.lighting.ambient);
            for m in &scene.materials {
                let [r, g, b] = m.diffuse;
                let (hi, lo) = (r.max(g).max(b), r.min(g).min(b));
                if m.name.starts_with("wall_") {
                    sat.push(if hi > 0.0 { (hi - lo) / hi } else { 0.0 });
                }
                if m.name.starts_with("floor_") {
                    dark_floor = dark_floor.min(hi);
                }
            }
        }
        let max_sat = sat.iter().cloned().fold(0.0f32, f32::max);
        (max_sat, dark_floor, ambient)
    };
    let (painted_sat, painted_floor, painted_light) = survey(HouseStyle::Painted);
    let (varied_sat, varied_floor, varied_light) = survey(HouseStyle::Varied);
    // Painted walls are warm whites and pale pastels (saturation <= 0.22);
    // varied ones reach strong colours, and floors near black.
    assert!(painted_sat <= 0.23, "painted wall saturation {painted_sat}");
    assert!(varied_sat > 0.35, "varied wall saturation {varied_sat}");
    assert!(
        varied_floor < painted_floor.min(0.3),
        "{varied_floor} vs {painted_floor}"
    );
    assert!(painted_light.iter().all(|a| (0.2..=0.5).contains(a)));
    assert!(varied_light.iter().all(|a| (0.1..=0.6).contains(a)));
    // The painted style's layouts: halls, narrow doors, dense furniture, and
    // no textures; the sidecar names the style.
    let files =
        house::generate_house_styled(Split::Train, 2, HouseSize::Standard, HouseStyle::Varied)
            .unwrap();
    let scene = format::load_from(&files).unwrap();
    assert_eq!(scene.meta.id, "train-varied-0002");
    assert_eq!(
        house::parse_house_id("train-varied-0002"),
        Some((Split::Train, 2, HouseSize::Standard, HouseStyle::Varied))
    );
    assert!(scene.textures.is_empty());
    assert_eq!("varied".parse::<HouseStyle>().unwrap(), HouseStyle::Varied);
}

#[test]
fn a_flat_house_is_its_textured_house_in_mean_colours() {
    use house::{HouseSize, HouseStyle};
    let textured = house::generate_house(Split::Val, 1).unwrap();
    let flat =
        house::generate_house_styled(Split::Val, 1, HouseSize::Standard, HouseStyle::Flat).unwrap();
    let again =
        house::generate_house_styled(Split::Val, 1, HouseSize::Standard, HouseStyle::Flat).unwrap();
    assert!(flat == again, "same seed, same bytes");
    // Flattening the textured house makes the same bytes.
    assert!(house::flat_copy(&textured, None).unwrap() == flat);
    assert_eq!(flat.files["scene.obj"], textured.files["scene.obj"]);
    assert!(flat.files.keys().all(|k| !k.ends_with(".png")));

    let t = format::load_from(&textured).unwrap();
    let f = format::load_from(&flat).unwrap();
    assert!(!t.textures.is_empty());
    assert!(f.textures.is_empty());
    assert_eq!(f.meta.id, "val-flat-0001");
    let g = f.meta.generator.as_ref().unwrap();
    assert_eq!(g.style, HouseStyle::Flat);
    assert_eq!(g.seed, t.meta.generator.as_ref().unwrap().seed);
    assert_eq!(f.meta.lighting, t.meta.lighting);
    assert_eq!(f.meta.removable, t.meta.removable);
    // The same furniture in every world variant.
    assert_eq!(f.meta.variants_of.as_deref(), Some("val-0001"));
    assert_eq!(f.objects, t.objects);
    assert_eq!(f.triangles.len(), t.triangles.len());
    assert_eq!(f.materials.len(), t.materials.len());
    let mut painted = 0;
    for (a, b) in t.materials.iter().zip(&f.materials) {
        assert_eq!(a.name, b.name);
        assert!(b.texture.is_none());
        let want = match a.texture {
            Some(i) => {
                painted += 1;
                format::mean_colour(&t.textures[i as usize])
            }
            None => a.diffuse,
        };
        for (x, y) in b.diffuse.iter().zip(want) {
            assert!(
                (x - y).abs() < 1e-4,
                "{}: {:?} against {want:?}",
                a.name,
                b.diffuse
            );
        }
    }
    assert!(painted > 5, "{painted} textured materials");
    // A fresh clone regenerates it from its sidecar.
    let regenerated =
        house::generate_house_with(&f.meta.id, Split::Val, g.seed, g.size, g.style).unwrap();
    assert_eq!(regenerated.content_hash(), flat.content_hash());

    // Other generated styles have nothing to flatten; a generated house
    // keeps its flat id.
    let painted =
        house::generate_house_styled(Split::Val, 1, HouseSize::Standard, HouseStyle::Painted)
            .unwrap();
    let e = house::flat_copy(&painted, None).unwrap_err().to_string();
    assert!(e.contains("style painted"), "{e}");
    let e = house::flat_copy(&textured, Some("mine"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("val-flat-0001"), "{e}");
}

#[test]
fn a_users_scene_is_flattened_under_an_id_of_its_own() {
    let dir = tempfile::tempdir().unwrap();
    common::write_room(dir.path());
    let files = format::SceneFiles::read_dir(dir.path()).unwrap();
    let room = format::load_from(&files).unwrap();
    let wood = room.materials.iter().find(|m| m.name == "wood").unwrap();
    let mean = format::mean_colour(&room.textures[wood.texture.unwrap() as usize]);

    let flat = house::flat_copy(&files, None).unwrap();
    assert!(!flat.files.contains_key("tex/wood.png"));
    let mtl = String::from_utf8(flat.files["room.mtl"].clone()).unwrap();
    assert!(!mtl.contains("map_Kd"), "{mtl}");
    assert!(mtl.contains("newmtl red\nKd 0.9 0.1 0.1\n"), "{mtl}");
    let out = dir.path().join("flat");
    assert!(flat.write_new_to(&out).unwrap());
    let s = load_scene(&out).unwrap();
    assert_eq!(s.meta.id, format!("{}-flat", room.meta.id));
    assert_eq!(s.meta.variants_of.as_ref(), Some(&room.meta.id));
    assert_eq!(s.objects, room.objects);
    assert!(s.textures.is_empty());
    let w = s.materials.iter().find(|m| m.name == "wood").unwrap();
    for (x, y) in w.diffuse.iter().zip(mean) {
        assert!((x - y).abs() < 1e-4, "{:?} against {mean:?}", w.diffuse);
    }
    assert_eq!(s.triangles.len(), room.triangles.len());
    let named = house::flat_copy(&files, Some("plain-room")).unwrap();
    assert_eq!(format::load_from(&named).unwrap().meta.id, "plain-room");
}

#[test]
fn a_sidecar_light_that_cannot_be_rendered_is_refused() {
    let t = tempfile::tempdir().unwrap();
    common::write_room(t.path());
    let sidecar = t.path().join(SIDECAR);
    let text = fs::read_to_string(&sidecar).unwrap();
    let with_light = |body: &str| format!("{text}\n[lighting]\n{body}\n");
    fs::write(
        &sidecar,
        with_light("ambient = 0.3\ndiffuse = 0.6\ndirection = [0.0, 0.0, 1.0]"),
    )
    .unwrap();
    assert_eq!(
        load_scene(t.path()).unwrap().meta.lighting.direction,
        [0.0, 0.0, 1.0]
    );
    for (body, says) in [
        (
            "ambient = 0.3\ndiffuse = 0.9\ndirection = [0.0, 0.0, 1.0]",
            "ambient + diffuse <= 1",
        ),
        (
            "ambient = -0.1\ndiffuse = 0.9\ndirection = [0.0, 0.0, 1.0]",
            "ambient >= 0",
        ),
        (
            "ambient = 0.3\ndiffuse = 0.6\ndirection = [0.0, 0.0, 0.0]",
            "must not be zero",
        ),
        (
            "ambient = 0.3\ndiffuse = 0.6\ndirection = [0.0, 0.0, 1.0]\ncolour = 1",
            "unknown field",
        ),
        ("ambient = 0.3\ndiffuse = 0.6", "direction"),
    ] {
        fs::write(&sidecar, with_light(body)).unwrap();
        let e = load_err(t.path());
        assert!(e.contains(says) && e.contains(SIDECAR), "{body}: {e}");
    }
}

#[test]
fn content_hash_is_stable_and_sensitive() {
    let t = tempfile::tempdir().unwrap();
    let root = t.path();
    let outcomes = house::generate_split(root, Split::Val, 0..2, &|| {}).unwrap();
    assert_eq!(outcomes.len(), 2);
    let a = house::house_dir(root, Split::Val, 0);
    let b = house::house_dir(root, Split::Val, 1);
    let ha = format::content_hash(&a).unwrap();
    let hb = format::content_hash(&b).unwrap();
    assert_ne!(ha, hb);

    // Independent of location, timestamps and hidden files.
    let moved = root.join("elsewhere");
    fs::create_dir_all(&moved).unwrap();
    let copy = moved.join("copy");
    house::generate_house(Split::Val, 0)
        .unwrap()
        .write_to(&copy)
        .unwrap();
    assert_eq!(format::content_hash(&copy).unwrap(), ha);
    fs::write(a.join(".DS_Store"), b"junk").unwrap();
    let obj = fs::read(a.join("scene.obj")).unwrap();
    fs::write(a.join("scene.obj"), &obj).unwrap(); // new mtime, same bytes
    assert_eq!(format::content_hash(&a).unwrap(), ha);

    // One byte of one texture changes that scene's hash and no other.
    let tex = a.join("textures/wall_0.png");
    let mut bytes = fs::read(&tex).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 1;
    fs::write(&tex, &bytes).unwrap();
    assert_ne!(format::content_hash(&a).unwrap(), ha);
    assert_eq!(format::content_hash(&b).unwrap(), hb);

    // Regenerating restores the house and reports the untouched one.
    let again = house::generate_split(root, Split::Val, 0..2, &|| {}).unwrap();
    assert!(matches!(again[0], house::GenOutcome::Written { .. }));
    assert!(matches!(again[1], house::GenOutcome::Unchanged { .. }));
    assert_eq!(format::content_hash(&a).unwrap(), ha);
}

#[test]
fn world_variants_are_nested() {
    let files = house::generate_house(Split::Train, 1).unwrap();
    let s = format::load_from(&files).unwrap();
    let rs = [0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0];
    let masks: Vec<_> = rs.iter().map(|&r| s.variant(r)).collect();
    for w in masks.windows(2) {
        for i in 0..s.objects.len() {
            assert!(
                !w[0].present(i) || w[1].present(i),
                "variants must be nested"
            );
        }
    }
    assert!(masks[0].count() < masks[6].count());
    assert_eq!(masks[6], s.all_objects());
    for (i, o) in s.objects.iter().enumerate() {
        if !o.removable {
            assert!(
                masks[0].present(i),
                "fixed object {} must always be present",
                o.name
            );
        }
        assert_eq!(o.u, format::object_u(&s.meta.id, &o.name));
        assert!((0.0..1.0).contains(&o.u));
    }
    // About half of the removable objects are present at r = 0.5.
    let removable = s.objects.iter().filter(|o| o.removable).count();
    let at_half = s
        .objects
        .iter()
        .enumerate()
        .filter(|(i, o)| o.removable && masks[3].present(*i))
        .count();
    assert!(
        at_half > 0 && at_half < removable,
        "{at_half} of {removable}"
    );
}

/// Write the room, let `edit` break it, and return the loader's message.
fn broken(edit: impl FnOnce(&Path)) -> String {
    let t = tempfile::tempdir().unwrap();
    common::write_room(t.path());
    edit(t.path());
    load_err(t.path())
}

#[test]
fn missing_files_are_named() {
    let e = broken(|d| fs::remove_file(d.join(SIDECAR)).unwrap());
    assert!(
        e.contains("missing scene sidecar") && e.contains("scene.toml"),
        "{e}"
    );
    let e = broken(|d| fs::remove_file(d.join("scene.obj")).unwrap());
    assert!(
        e.contains("missing OBJ file") && e.contains("scene.obj"),
        "{e}"
    );
    let e = broken(|d| fs::remove_file(d.join("room.mtl")).unwrap());
    assert!(
        e.contains("missing MTL file") && e.contains("room.mtl"),
        "{e}"
    );
    let e = broken(|d| fs::remove_file(d.join("tex/wood.png")).unwrap());
    assert!(
        e.contains("bad texture")
            && e.contains("\"wood\"")
            && e.contains("wood.png")
            && e.contains("not found"),
        "{e}"
    );
    let e = load_err(Path::new("/nonexistent/scene/dir"));
    assert!(e.contains("missing scene directory"), "{e}");
}

#[test]
fn malformed_files_are_named() {
    let e = broken(|d| {
        let obj = common::room_obj().replacen("v 0 0 -0.02", "v 0 zero -0.02", 1);
        fs::write(d.join("scene.obj"), obj).unwrap();
    });
    assert!(
        e.contains("malformed OBJ at line 4") && e.contains("scene.obj"),
        "{e}"
    );
    let e = broken(|d| {
        fs::write(d.join("scene.obj"), common::room_obj() + "f 1 2 999\n").unwrap();
    });
    assert!(
        e.contains("malformed OBJ") && e.contains("scene.obj"),
        "{e}"
    );
    let e = broken(|d| {
        fs::write(
            d.join("scene.obj"),
            common::room_obj().replace("usemtl red", "usemtl crimson"),
        )
        .unwrap();
    });
    assert!(
        e.contains("\"crimson\"") && e.contains("not defined") && e.contains("scene.obj"),
        "{e}"
    );
    let e = broken(|d| fs::write(d.join("room.mtl"), "newmtl grey\nKd 0.5 0.5\n").unwrap());
    assert!(e.contains("malformed MTL") && e.contains("room.mtl"), "{e}");
    let e = broken(|d| fs::write(d.join("tex/wood.png"), b"not a png").unwrap());
    assert!(e.contains("cannot decode") && e.contains("wood.png"), "{e}");
    let e = broken(|d| fs::write(d.join(SIDECAR), "format = 1\nsplit = \"other\"\n").unwrap());
    assert!(
        e.contains("invalid scene sidecar") && e.contains("`id`") && e.contains("scene.toml"),
        "{e}"
    );
    let e = broken(|d| {
        fs::write(
            d.join(SIDECAR),
            common::ROOM_TOML.replace("format = 1", "format = 9"),
        )
        .unwrap()
    });
    assert!(e.contains("format version 9"), "{e}");
    let e = broken(|d| {
        fs::write(
            d.join(SIDECAR),
            common::ROOM_TOML.replace("min = [0.1, 0.1]", "min = [5.0, 0.1]"),
        )
        .unwrap()
    });
    assert!(e.contains("spawn region"), "{e}");
}

#[test]
fn bad_geometry_is_refused() {
    let e = broken(|d| {
        let obj = common::room_obj().replacen("v 4 0 -0.02", "v NaN 0 -0.02", 1);
        fs::write(d.join("scene.obj"), obj).unwrap();
    });
    assert!(
        e.contains("bad geometry") && e.contains("\"floor\"") && e.contains("non-finite"),
        "{e}"
    );
    // A degenerate (zero-area) face.
    let degenerate =
        common::room_obj() + "o sliver\nusemtl grey\nv 1 1 1\nv 1 1 1\nv 2 2 2\nf 49 50 51\n";
    let e = broken(|d| fs::write(d.join("scene.obj"), &degenerate).unwrap());
    assert!(
        e.contains("bad geometry") && e.contains("\"sliver\"") && e.contains("zero area"),
        "{e}"
    );
    // ... which can be dropped on request.
    let t = tempfile::tempdir().unwrap();
    common::write_room(t.path());
    fs::write(t.path().join("scene.obj"), &degenerate).unwrap();
    fs::write(
        t.path().join(SIDECAR),
        common::ROOM_TOML.replace("format = 1", "format = 1\nskip_degenerate = true"),
    )
    .unwrap();
    let s = load_scene(t.path()).unwrap();
    assert!(s.object_index("sliver").is_none());
}

#[test]
fn empty_scene_and_absent_objects_are_refused() {
    let e = broken(|d| fs::write(d.join("scene.obj"), "mtllib room.mtl\n# nothing\n").unwrap());
    assert!(e.contains("empty scene") && e.contains("scene.obj"), "{e}");
    let e = broken(|d| {
        fs::write(
            d.join(SIDECAR),
            common::ROOM_TOML.replace("[\"crate_0\"]", "[\"crate_0\", \"sofa_9\"]"),
        )
        .unwrap();
    });
    assert!(
        e.contains("sofa_9") && e.contains("absent") && e.contains("scene.toml"),
        "{e}"
    );
    match load_scene(Path::new("/nonexistent")) {
        Err(SceneError::MissingFile { .. }) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_scene_the_generator_did_not_make_is_never_replaced() {
    let t = tempfile::tempdir().unwrap();
    let root = t.path();
    // A user's own scene where generated house val-0001 would go: a copy of
    // another house with its generator entry removed, as a hand-made or
    // converted scene's sidecar has none.
    let dir = house::house_dir(root, Split::Val, 1);
    house::generate_house(Split::Val, 0)
        .unwrap()
        .write_to(&dir)
        .unwrap();
    let sidecar = dir.join("scene.toml");
    let text = fs::read_to_string(&sidecar).unwrap();
    let start = text
        .find("[generator]")
        .expect("generated sidecars name their generator");
    fs::write(&sidecar, &text[..start]).unwrap();
    let before = format::content_hash(&dir).unwrap();

    let e = house::generate_split(root, Split::Val, 0..2, &|| {}).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("refusing to replace")
            && msg.contains("val-0001")
            && msg.contains("names no generator"),
        "{msg}"
    );
    assert_eq!(
        format::content_hash(&dir).unwrap(),
        before,
        "left untouched"
    );
    // A generated house that differs (an older version, an edit) is still
    // regenerated, and an empty directory is filled.
    fs::write(dir.join("scene.obj"), b"o junk\n").unwrap();
    fs::write(&sidecar, &text).unwrap();
    house::generate_split(root, Split::Val, 1..2, &|| {}).unwrap();
    let fresh = house::generate_house(Split::Val, 1).unwrap().content_hash();
    assert_eq!(format::content_hash(&dir).unwrap(), fresh);
    let empty = house::house_dir(root, Split::Val, 2);
    fs::create_dir_all(&empty).unwrap();
    house::generate_split(root, Split::Val, 2..3, &|| {}).unwrap();
    assert!(empty.join("scene.toml").is_file());
}
