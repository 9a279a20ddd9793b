//! Real furniture: reading a Sweet Home 3D library, and furnished houses
//! built from it (deterministic, recording the catalog they took).

use std::fs;
use std::path::Path;

use rpf_scenes::format::{self, Split};
use rpf_scenes::house::catalog::{self, Catalog};
use rpf_scenes::house::{self, HouseSize, HouseStyle};

/// A box of `w` x `h` x `d` model units (y up) in two materials, as OBJ.
fn box_obj(mtl: &str, w: f32, h: f32, d: f32) -> String {
    let mut s = format!("mtllib {mtl}\no model\n");
    for (x, y, z) in [
        (0.0, 0.0, 0.0),
        (w, 0.0, 0.0),
        (w, h, 0.0),
        (0.0, h, 0.0),
        (0.0, 0.0, d),
        (w, 0.0, d),
        (w, h, d),
        (0.0, h, d),
    ] {
        s.push_str(&format!("v {x} {y} {z}\n"));
    }
    s.push_str("usemtl body\nf 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 4 8 7 3\n");
    s.push_str("usemtl seat\nf 1 5 8 4\n");
    s
}

/// A library with a chair, a sofa (a line continued, an escape), a door and
/// a lamp post (neither placed), under `root/Test`.
fn write_library(root: &Path, sofa_colour: &str) {
    let lib = root.join("Test");
    let props = "# a test library\n\
        id=Test\n\
        license=CC0 (test models)\n\
        id#1=Test#chair\n\
        name#1=Chair\n\
        category#1=Living room\n\
        model#1=/chair/chair.obj\n\
        width#1=45\n\
        depth#1=50\n\
        height#1=90\n\
        creator#1=A. Maker\n\
        id#2=Test#sofa\n\
        name#2=Sofa \\u00e0 deux\n\
        model#2=/sofa/sofa.obj\n\
        width#2=190\n\
        depth#2=\\\n    \
        85\n\
        height#2=80\n\
        modelRotation#2=0 0 1 0 1 0 -1 0 0\n\
        id#3=Test#door\n\
        name#3=Door\n\
        model#3=/door/door.obj\n\
        width#3=90\n\
        depth#3=10\n\
        height#3=210\n\
        doorOrWindow#3=true\n\
        id#4=Test#post\n\
        name#4=Lamp post\n\
        model#4=/post/post.obj\n\
        width#4=20\n\
        depth#4=20\n\
        height#4=300\n";
    for (dir, w, h, d, colour) in [
        ("chair", 0.45, 0.9, 0.5, "0.8 0.2 0.2"),
        ("sofa", 0.85, 0.8, 1.9, sofa_colour),
        ("door", 0.9, 2.1, 0.1, "0.5 0.5 0.5"),
        ("post", 0.2, 3.0, 0.2, "0.1 0.1 0.1"),
    ] {
        let m = lib.join(dir);
        fs::create_dir_all(&m).unwrap();
        fs::write(
            m.join(format!("{dir}.obj")),
            box_obj(&format!("{dir}.mtl"), w, h, d),
        )
        .unwrap();
        fs::write(
            m.join(format!("{dir}.mtl")),
            format!("newmtl body\nKd {colour}\nnewmtl seat\nKd 0.9 0.9 0.85\n"),
        )
        .unwrap();
    }
    fs::write(lib.join(catalog::LIBRARY_FILE), props).unwrap();
}

#[test]
fn a_library_gives_the_models_of_the_kinds_the_generator_places() {
    let t = tempfile::tempdir().unwrap();
    write_library(t.path(), "0.3 0.4 0.6");
    let c = Catalog::open(t.path()).unwrap();
    let names: Vec<(&str, &str)> = c
        .models()
        .iter()
        .map(|m| (m.kind, m.name.as_str()))
        .collect();
    assert_eq!(names, [("chair", "Chair"), ("sofa", "Sofa \u{e0} deux")]);
    let chair = &c.models()[0];
    assert_eq!(chair.size, [0.45, 0.5, 0.9]);
    assert_eq!(chair.creator, "A. Maker");
    assert_eq!(chair.licence, "CC0 (test models)");
    assert_eq!(chair.library, "Test");
    // The continued line is one value.
    assert_eq!(c.models()[1].size, [1.9, 0.85, 0.8]);
    assert_eq!(chair.triangle_count(), 12);
    let skipped: Vec<&str> = c.skipped.iter().map(|(w, _)| w.as_str()).collect();
    assert_eq!(
        skipped,
        ["Test: Door (Test#door)", "Test: Lamp post (Test#post)"]
    );
    assert!(c.skipped[0].1.contains("door or window"), "{:?}", c.skipped);

    // The hash is the content's: the same on reading again, another when
    // a model's colour changes.
    assert_eq!(Catalog::open(t.path()).unwrap().hash(), c.hash());
    let u = tempfile::tempdir().unwrap();
    write_library(u.path(), "0.3 0.4 0.7");
    assert_ne!(Catalog::open(u.path()).unwrap().hash(), c.hash());
}

#[test]
fn names_say_the_kind_and_loose_ones_are_left_out() {
    for (name, kind) in [
        ("Bedside table", Some("nightstand")),
        ("Double bed", Some("bed")),
        ("Coffee table", Some("coffee_table")),
        ("Glass table", Some("table")),
        ("TV stand", Some("tv_stand")),
        ("Armchair", Some("armchair")),
        ("Corner sofa", Some("sofa")),
        ("Bar stool", Some("chair")),
        ("Desk lamp", None),
        ("Chest freezer", None),
        ("Wheelchair", None),
        ("Table football", None),
        ("Workbench", None),
    ] {
        assert_eq!(catalog::kind_of(name), kind, "{name}");
    }
    let p = catalog::parse_properties("a = 1\nb: two\\\n   lines\n! note\nc\\=d=\\u0041\n");
    assert_eq!(p["a"], "1");
    assert_eq!(p["b"], "twolines");
    assert_eq!(p["c=d"], "A");
}

#[test]
fn a_furnished_house_takes_real_models_and_the_same_seed_gives_the_same_bytes() {
    let t = tempfile::tempdir().unwrap();
    write_library(t.path(), "0.3 0.4 0.6");
    let c = Catalog::open(t.path()).unwrap();
    let id = house::house_id_styled(Split::Train, 0, HouseSize::Standard, HouseStyle::Furnished);
    assert_eq!(id, "train-furnished-0000");
    let seed =
        house::house_seed_styled(Split::Train, 0, HouseSize::Standard, HouseStyle::Furnished);
    let make = |c: &Catalog| {
        house::generate_house_furnished_with(
            &id,
            Split::Train,
            seed,
            HouseSize::Standard,
            HouseStyle::Furnished,
            Some(c),
        )
        .unwrap()
    };
    let a = make(&c);
    assert_eq!(a.files, make(&c).files);
    let obj = String::from_utf8(a.files["scene.obj"].clone()).unwrap();
    let mtl = String::from_utf8(a.files["scene.mtl"].clone()).unwrap();
    // Chairs and sofas are the catalog's boxes in their colours; the other
    // kinds stay procedural.
    assert!(obj.contains("usemtl real_"), "no real model placed");
    assert!(mtl.contains("Kd 0.3000 0.4000 0.6000") || mtl.contains("Kd 0.8000 0.2000 0.2000"));
    assert!(obj.contains("o bed_") || obj.contains("o table_") || obj.contains("o wardrobe_"));
    let meta = format::read_meta(&a).unwrap();
    let g = meta.generator.unwrap();
    assert_eq!(g.style, HouseStyle::Furnished);
    assert_eq!(g.furniture, Some(c.hash()));
    assert!(meta.double_sided);
    let toml_text = String::from_utf8(a.files[format::SIDECAR].clone()).unwrap();
    assert!(
        toml_text.contains(&format!("furniture = \"{}\"", c.hash())),
        "{toml_text}"
    );
    // The scene loads (the generator has checked its free space).
    let scene = format::load_from(&a).unwrap();
    assert!(scene.objects.iter().any(|o| o.name.starts_with("chair_")));

    // Another catalog, another house; the painted house of the same index
    // is not this one (styles draw from seed ranges of their own).
    let u = tempfile::tempdir().unwrap();
    write_library(u.path(), "0.3 0.4 0.7");
    assert_ne!(make(&Catalog::open(u.path()).unwrap()).files, a.files);
    let painted =
        house::generate_house_styled(Split::Train, 0, HouseSize::Standard, HouseStyle::Painted)
            .unwrap();
    assert_ne!(painted.content_hash(), a.content_hash());
    assert!(
        !String::from_utf8(painted.files[format::SIDECAR].clone())
            .unwrap()
            .contains("furniture")
    );
}

#[test]
fn a_missing_catalog_is_refused_with_where_to_get_one() {
    let t = tempfile::tempdir().unwrap();
    let e = Catalog::open(t.path()).unwrap_err().to_string();
    assert!(
        e.contains(&t.path().display().to_string()) && e.contains("make furniture"),
        "{e}"
    );
    let seed =
        house::house_seed_styled(Split::Train, 0, HouseSize::Standard, HouseStyle::Furnished);
    let e = house::generate_house_furnished_with(
        "train-furnished-0000",
        Split::Train,
        seed,
        HouseSize::Standard,
        HouseStyle::Furnished,
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("catalog"), "{e}");
}
