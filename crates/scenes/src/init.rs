//! `rpf scenes init`: inspect an OBJ + MTL that has no sidecar yet and
//! propose a `scene.toml` for it, stating every guess (units, up axis,
//! floor objects, removable furniture) so that the user can check it.

use std::fmt::Write as _;
use std::path::Path;

use crate::error::SceneError;
use crate::format::{
    FORMAT_VERSION, SIDECAR, SceneFiles, SceneMeta, Split, Units, UpAxis, glob_match, load_from,
};
use crate::mesh::Scene;

/// A proposed sidecar and the reasoning behind it.
#[derive(Clone, Debug, PartialEq)]
pub struct Proposal {
    /// The sidecar.
    pub meta: SceneMeta,
    /// Its TOML text, with the guesses as comments.
    pub toml: String,
    /// One line per guess, as printed by `rpf scenes init`.
    pub notes: Vec<String>,
}

/// Typical height of one storey (m): the vertical extent a unit guess aims
/// for.
const STOREY_M: f64 = 2.7;

/// Words that mark an object as part of the building, not furniture.
const STRUCTURE: &[&str] = &[
    "wall",
    "floor",
    "ceiling",
    "roof",
    "door",
    "window",
    "stair",
    "step",
    "ground",
    "room",
    "lintel",
    "terrace",
    "balcony",
    "beam",
    "column",
    "pillar",
    "railing",
    "frame",
    "slab",
    "skirting",
    "baseboard",
];

/// Inspect the OBJ of `dir` (the one named, or the only `.obj` file in it)
/// and propose a sidecar with scene id `id` (default: the directory name).
pub fn propose(dir: &Path, obj: Option<&str>, id: Option<&str>) -> Result<Proposal, SceneError> {
    let err = |path: &Path, message: String| SceneError::Init {
        path: path.to_path_buf(),
        message,
    };
    let mut files = SceneFiles::read_dir(dir)?;
    files.files.remove(SIDECAR);
    let obj = match obj {
        Some(o) => {
            if !files.files.contains_key(o) {
                return Err(err(
                    &dir.join(o),
                    "no such file in the scene directory".into(),
                ));
            }
            o.to_string()
        }
        None => {
            let objs: Vec<&String> = files
                .files
                .keys()
                .filter(|k| k.to_ascii_lowercase().ends_with(".obj"))
                .collect();
            match objs.as_slice() {
                [one] => (*one).clone(),
                [] => return Err(err(dir, "no .obj file in the directory".into())),
                many => {
                    return Err(err(
                        dir,
                        format!(
                            "{} .obj files ({}); name one with --obj",
                            many.len(),
                            many.iter()
                                .map(|s| s.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    ));
                }
            }
        }
    };
    let id = match id {
        Some(i) => i.to_string(),
        None => dir
            .canonicalize()
            .ok()
            .and_then(|d| d.file_name().map(|n| n.to_string_lossy().into_owned()))
            .unwrap_or_else(|| "scene".into()),
    };
    if id.is_empty() || id.contains(['/', '\\', '"']) {
        return Err(err(
            dir,
            format!("scene id {id:?} must be non-empty, without slashes or quotes"),
        ));
    }
    // Load the raw coordinates (metres, z up, as written) to measure them.
    let mut meta = SceneMeta {
        format: FORMAT_VERSION,
        id,
        split: Split::Other,
        units: Units::Metres,
        up: UpAxis::Z,
        obj,
        double_sided: false,
        skip_degenerate: true,
        removable: Vec::new(),
        variants_of: None,
        floor: Vec::new(),
        spawn: None,
        lighting: Default::default(),
        generator: None,
    };
    let raw = load_with(&files, &meta)?;
    let mut notes = Vec::new();
    let b = raw.bounds;
    let ext = |k: usize| f64::from(b.max[k] - b.min[k]);
    // Up axis: a house is much wider than it is tall.
    let (up, vertical) = if ext(1) < 0.8 * ext(2) {
        (UpAxis::Y, ext(1))
    } else {
        (UpAxis::Z, ext(2))
    };
    notes.push(format!(
        "up = \"{}\": the OBJ spans {:.3} x {:.3} x {:.3} (x, y, z); the smallest of y and z is taken as the height",
        if up == UpAxis::Y { "y" } else { "z" },
        ext(0),
        ext(1),
        ext(2)
    ));
    let units = [
        Units::Metres,
        Units::Centimetres,
        Units::Millimetres,
        Units::Inches,
        Units::Feet,
    ]
    .into_iter()
    .min_by(|a, c| {
        let d = |u: &Units| (vertical * f64::from(u.to_metres()) / STOREY_M).ln().abs();
        d(a).total_cmp(&d(c))
    })
    .unwrap_or_default();
    notes.push(format!(
        "units = \"{}\": the height {vertical:.3} in those units is {:.2} m, the closest to a {STOREY_M} m storey",
        unit_name(units),
        vertical * f64::from(units.to_metres())
    ));
    meta.up = up;
    meta.units = units;
    meta.skip_degenerate = false;
    let scene = match load_with(&files, &meta) {
        Ok(s) => s,
        Err(SceneError::Geometry { .. }) => {
            meta.skip_degenerate = true;
            notes.push(
                "skip_degenerate = true: the OBJ has zero-area triangles, which are dropped".into(),
            );
            load_with(&files, &meta)?
        }
        Err(e) => return Err(e),
    };
    let floor_z = f64::from(scene.bounds.min[2]);
    if floor_z.abs() > 0.05 {
        notes.push(format!(
            "the lowest geometry is at z = {floor_z:.2} m: the floor must be at z = 0 (move the model in the tool it came from)"
        ));
    }
    let floors: Vec<&str> = scene
        .objects
        .iter()
        .filter(|o| o.name.to_ascii_lowercase().contains("floor"))
        .map(|o| o.name.as_str())
        .collect();
    notes.push(if floors.is_empty() {
        "floor: every upward-facing face within 5 cm of z = 0 is walkable (no object is named *floor*)".into()
    } else {
        format!(
            "floor: every upward-facing face within 5 cm of z = 0 is walkable; objects named like floors: {}",
            floors.join(", ")
        )
    });
    let candidates = furniture(&scene);
    meta.removable = removable_patterns(&scene, &candidates);
    notes.push(format!(
        "removable = {:?}: {} of {} objects look like furniture (not structure, at most 2.2 m tall, standing on the floor, under 8 m^2)",
        meta.removable,
        candidates.len(),
        scene.objects.len()
    ));
    notes.push("spawn: left out, so robots start anywhere on the navigable floor".into());
    let toml = sidecar_text(&meta, &notes)?;
    Ok(Proposal { meta, toml, notes })
}

/// Write the proposal of [`propose`] as `dir/scene.toml` (atomically), and
/// check that the scene then loads. An existing `scene.toml` is kept unless
/// `force` is set.
pub fn init(
    dir: &Path,
    obj: Option<&str>,
    id: Option<&str>,
    force: bool,
) -> Result<(Proposal, Scene), SceneError> {
    let path = dir.join(SIDECAR);
    if path.exists() && !force {
        return Err(SceneError::Init {
            path,
            message: "a sidecar exists already (pass --force to replace it)".into(),
        });
    }
    let proposal = propose(dir, obj, id)?;
    rpf_core::fsio::atomic_write(&path, proposal.toml.as_bytes())?;
    let scene = crate::format::load_scene(dir)?;
    Ok((proposal, scene))
}

fn load_with(files: &SceneFiles, meta: &SceneMeta) -> Result<Scene, SceneError> {
    let mut f = files.clone();
    let text = toml::to_string(meta).map_err(|e| SceneError::Init {
        path: files.path(SIDECAR),
        message: e.to_string(),
    })?;
    f.files.insert(SIDECAR.to_string(), text.into_bytes());
    load_from(&f)
}

fn unit_name(u: Units) -> &'static str {
    match u {
        Units::Metres => "m",
        Units::Centimetres => "cm",
        Units::Millimetres => "mm",
        Units::Inches => "in",
        Units::Feet => "ft",
    }
}

/// Names of the objects that look like furniture.
fn furniture(scene: &Scene) -> Vec<String> {
    scene
        .objects
        .iter()
        .filter(|o| {
            let name = o.name.to_ascii_lowercase();
            let b = o.bounds;
            let footprint = f64::from((b.max[0] - b.min[0]) * (b.max[1] - b.min[1]));
            !STRUCTURE.iter().any(|w| name.contains(w))
                && f64::from(b.max[2] - b.min[2]) <= 2.2
                && f64::from(b.min[2]).abs() <= 0.1
                && footprint <= 8.0
        })
        .map(|o| o.name.clone())
        .collect()
}

/// The furniture as patterns: `prefix*` when every candidate shares a
/// prefix ending in `_`, `-` or `.` that no other object has, else the
/// names themselves.
fn removable_patterns(scene: &Scene, names: &[String]) -> Vec<String> {
    let Some(first) = names.first() else {
        return Vec::new();
    };
    if let Some(cut) = first.find(['_', '-', '.']) {
        let pattern = format!("{}*", &first[..=cut]);
        let matched: Vec<&str> = scene
            .objects
            .iter()
            .map(|o| o.name.as_str())
            .filter(|n| glob_match(&pattern, n))
            .collect();
        if matched.len() == names.len() && names.iter().all(|n| glob_match(&pattern, n)) {
            return vec![pattern];
        }
    }
    names.to_vec()
}

/// The sidecar as TOML, with the notes as a comment block on top.
fn sidecar_text(meta: &SceneMeta, notes: &[String]) -> Result<String, SceneError> {
    let body = toml::to_string(meta).map_err(|e| SceneError::Init {
        path: SIDECAR.into(),
        message: e.to_string(),
    })?;
    let mut out = String::from(
        "# Written by `rpf scenes init` from what the OBJ looks like; check every\n# guess below (docs/FORMAT.md describes each key).\n",
    );
    for n in notes {
        let _ = writeln!(out, "# - {n}");
    }
    out.push('\n');
    out.push_str(&body);
    Ok(out)
}
