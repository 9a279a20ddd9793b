//! The `scene.toml` sidecar: its types, parsing and checks.

use std::collections::BTreeSet;

use serde::{Deserialize, Serialize};

use super::SceneFiles;
use crate::error::SceneError;

/// Name of the sidecar file in every scene directory.
pub const SIDECAR: &str = "scene.toml";

/// Current sidecar format version.
pub const FORMAT_VERSION: u32 = 1;

/// Dataset split of a scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training houses.
    Train,
    /// Validation houses.
    Val,
    /// Held-out test houses.
    Test,
    /// Scenes outside the three splits (hand-made, imported).
    Other,
}

impl Split {
    /// Lowercase name.
    pub fn as_str(&self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
            Split::Other => "other",
        }
    }
}

impl std::fmt::Display for Split {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Split {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "train" => Ok(Split::Train),
            "val" => Ok(Split::Val),
            "test" => Ok(Split::Test),
            "other" => Ok(Split::Other),
            _ => Err(format!(
                "unknown split {s:?} (expected train, val, test or other)"
            )),
        }
    }
}

/// Length unit of the OBJ coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Units {
    /// Metres.
    #[default]
    #[serde(rename = "m")]
    Metres,
    /// Centimetres.
    #[serde(rename = "cm")]
    Centimetres,
    /// Millimetres.
    #[serde(rename = "mm")]
    Millimetres,
    /// Inches.
    #[serde(rename = "in")]
    Inches,
    /// Feet.
    #[serde(rename = "ft")]
    Feet,
}

impl Units {
    /// Metres per unit.
    pub fn to_metres(&self) -> f32 {
        match self {
            Units::Metres => 1.0,
            Units::Centimetres => 0.01,
            Units::Millimetres => 0.001,
            Units::Inches => 0.0254,
            Units::Feet => 0.3048,
        }
    }
}

/// Which OBJ axis points up.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    /// OBJ z is up: coordinates are used as they are.
    #[default]
    Z,
    /// OBJ y is up (the default of Blender's OBJ exporter, "forward -Z, up
    /// Y"): OBJ (x, y, z) becomes world (x, -z, y).
    Y,
}

/// Axis-aligned rectangle on the floor where robots may be placed (world
/// coordinates, metres, after unit and axis conversion).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpawnRegion {
    /// Minimum (x, y).
    pub min: [f64; 2],
    /// Maximum (x, y).
    pub max: [f64; 2],
}

/// Size class of a procedurally generated house.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum HouseSize {
    /// 3-8 rooms of 11-22 m^2.
    #[default]
    Standard,
    /// 8-12 rooms of 14-24 m^2 (long paths for the path-length sweep).
    Large,
}

impl HouseSize {
    /// Is this the default size?
    pub fn is_standard(&self) -> bool {
        *self == HouseSize::Standard
    }
}

/// The look of a generated house ([`crate::house`]): the generator's
/// families of surfaces, palettes, layouts, furniture density and light.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum HouseStyle {
    /// Textured walls, floors and furniture in varied colours, rooms of
    /// 11-22 m^2, 1.0-1.35 m doors, the renderer's default light.
    #[default]
    Textured,
    /// As real home-design exports are: flat painted walls, floors and
    /// furniture in warm neutral palettes (whites, beiges, greys, wood
    /// tones), skirting and window frames as plain geometry, rooms of
    /// 6-30 m^2, 0.8-0.95 m doors, halls and corridors, dense furniture,
    /// and each house's own light.
    Painted,
    /// Open-plan flats, kept out of training to validate on a style no
    /// model has seen: flat cool palettes (greys, whites, one accent
    /// colour per room, dark floors), wide openings in place of doors,
    /// corridors, sparse furniture, each house's own light.
    Open,
    /// The painted style's surfaces, palettes, layouts and light, its
    /// furniture real models where a furniture catalog
    /// ([`crate::house::Catalog`], `make furniture`) holds one of the
    /// item's kind: what a home-design application's furniture library
    /// puts in a home.
    Furnished,
    /// The textured house of the same split, size and index (same seed,
    /// geometry, furniture and light) with every texture replaced by its
    /// mean colour ([`crate::format::with_mean_colours`]): what is left of
    /// a textured house when its texture is taken away.
    Flat,
    /// The painted style's layouts and furniture in colours drawn from
    /// the whole range (any hue, greyish to saturated, pale to deep; dark
    /// and coloured floors, accent walls, tinted ceilings) under a wider
    /// range of light: appearance randomised, so that a model cannot tie
    /// a place to one family of palettes.
    Varied,
}

impl HouseStyle {
    /// Every style, in the order of their seed ranges (flat houses share
    /// the textured houses' seeds).
    pub const ALL: [HouseStyle; 6] = [
        HouseStyle::Textured,
        HouseStyle::Painted,
        HouseStyle::Open,
        HouseStyle::Flat,
        HouseStyle::Furnished,
        HouseStyle::Varied,
    ];

    /// Is this the default style?
    pub fn is_textured(&self) -> bool {
        *self == HouseStyle::Textured
    }

    /// The style's name as written in configs and sidecars.
    pub fn as_str(&self) -> &'static str {
        match self {
            HouseStyle::Textured => "textured",
            HouseStyle::Painted => "painted",
            HouseStyle::Open => "open",
            HouseStyle::Flat => "flat",
            HouseStyle::Furnished => "furnished",
            HouseStyle::Varied => "varied",
        }
    }
}

impl std::str::FromStr for HouseStyle {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        HouseStyle::ALL
            .into_iter()
            .find(|h| h.as_str() == s)
            .ok_or_else(|| {
                format!(
                    "unknown house style {s:?} (expected textured, painted, open, flat, furnished or varied)"
                )
            })
    }
}

impl std::fmt::Display for HouseStyle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// How the renderer lights a scene (see [`crate::render`]): every face is
/// shaded `ambient + diffuse * (1 + n . L) / 2` with `L` the unit vector
/// towards `direction`. Omitted from a sidecar, the default is
/// `ambient = 0.35`, `diffuse = 0.65`, `direction = [0.3, 0.5, 0.8]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lighting {
    /// Shade of a face turned away from the light (0..=1).
    pub ambient: f64,
    /// Shade added towards the light (ambient + diffuse <= 1).
    pub diffuse: f64,
    /// Direction towards the light (world, z up; need not be unit length).
    pub direction: [f64; 3],
}

impl Default for Lighting {
    fn default() -> Self {
        Lighting {
            ambient: 0.35,
            diffuse: 0.65,
            direction: [0.3, 0.5, 0.8],
        }
    }
}

impl Lighting {
    /// Is this the renderer's default light?
    pub fn is_default(&self) -> bool {
        *self == Lighting::default()
    }

    /// Why this light cannot be rendered, if it cannot.
    pub fn problem(&self) -> Option<String> {
        let [x, y, z] = self.direction;
        let len = (x * x + y * y + z * z).sqrt();
        if !(self.ambient.is_finite() && self.diffuse.is_finite() && len.is_finite()) {
            Some("lighting values must be finite".into())
        } else if self.ambient < 0.0 || self.diffuse < 0.0 || self.ambient + self.diffuse > 1.0 {
            Some(format!(
                "lighting needs ambient >= 0, diffuse >= 0 and ambient + diffuse <= 1 (got {} and {})",
                self.ambient, self.diffuse
            ))
        } else if len < 1e-6 {
            Some("lighting direction must not be zero".into())
        } else {
            None
        }
    }
}

/// How a procedurally generated scene was made, so that a fresh clone can
/// regenerate it from the seed and check it against a recorded hash.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct GeneratorInfo {
    /// Generator name (`rpf-house`).
    pub name: String,
    /// Generator version; bumped whenever its output changes.
    pub version: u32,
    /// Seed of the house.
    pub seed: u64,
    /// Size class (omitted for standard houses).
    #[serde(default, skip_serializing_if = "HouseSize::is_standard")]
    pub size: HouseSize,
    /// Style (omitted for textured houses).
    #[serde(default, skip_serializing_if = "HouseStyle::is_textured")]
    pub style: HouseStyle,
    /// Content hash of the furniture catalog its real models came from
    /// (`furnished` houses only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub furniture: Option<rpf_core::ContentHash>,
}

/// The `scene.toml` sidecar.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneMeta {
    /// Sidecar format version ([`FORMAT_VERSION`]).
    pub format: u32,
    /// Scene id, unique within a dataset (e.g. `train-0003`).
    pub id: String,
    /// Dataset split.
    pub split: Split,
    /// Unit of the OBJ coordinates.
    #[serde(default)]
    pub units: Units,
    /// Up axis of the OBJ coordinates.
    #[serde(default)]
    pub up: UpAxis,
    /// OBJ file name, relative to the scene directory.
    #[serde(default = "default_obj")]
    pub obj: String,
    /// Render both sides of every face (for scenes with open surfaces such
    /// as single-sided walls); otherwise faces whose back is seen are culled.
    #[serde(default)]
    pub double_sided: bool,
    /// Drop zero-area triangles instead of refusing the scene.
    #[serde(default)]
    pub skip_degenerate: bool,
    /// OBJ objects that are removable furniture (world changes): names or
    /// glob patterns (`*` any run of characters, `?` one character), e.g.
    /// `["furniture_*"]`. Every entry must match at least one object.
    #[serde(default)]
    pub removable: Vec<String>,
    /// The scene id whose world variants this scene has: the removable
    /// objects' keys u are drawn from it instead of `id`, so a copy of a
    /// scene under another id (a flat copy, `rpf scenes flatten`) keeps the
    /// same furniture in every variant. Omitted: `id`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variants_of: Option<String>,
    /// OBJ objects whose upward-facing faces near z = 0 are walkable floor
    /// (names or glob patterns, e.g. `["*floor*"]`, each matching at least
    /// one object); when absent, such faces of every object are floor. Cells with no floor under them are
    /// obstacles (see [`crate::NavGrid`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub floor: Vec<String>,
    /// Where robots may be placed; when absent, anywhere on the navigable
    /// floor (the largest component of it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spawn: Option<SpawnRegion>,
    /// How the renderer lights the scene; omitted, its default light.
    #[serde(default, skip_serializing_if = "Lighting::is_default")]
    pub lighting: Lighting,
    /// Set for procedurally generated scenes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator: Option<GeneratorInfo>,
}

fn default_obj() -> String {
    "scene.obj".to_string()
}

impl SceneMeta {
    /// The id the removable objects' keys u are drawn from
    /// ([`SceneMeta::variants_of`], or the scene's own id).
    pub fn variant_key(&self) -> &str {
        self.variants_of.as_deref().unwrap_or(&self.id)
    }

    /// Whether an object is removable furniture (its name matches an entry
    /// of `removable`).
    pub fn is_removable(&self, name: &str) -> bool {
        self.removable.iter().any(|p| glob_match(p, name))
    }

    /// Whether an object's level faces near z = 0 count as floor.
    pub fn is_floor(&self, name: &str) -> bool {
        self.floor.is_empty() || self.floor.iter().any(|p| glob_match(p, name))
    }
}

/// Whether `name` matches the glob `pattern`: `*` matches any run of
/// characters (also none), `?` exactly one, every other character itself.
/// A pattern without wildcards matches only the same name.
pub fn glob_match(pattern: &str, name: &str) -> bool {
    let p: Vec<char> = pattern.chars().collect();
    let n: Vec<char> = name.chars().collect();
    // Iterative matcher with one backtrack point (the last `*`).
    let (mut i, mut j) = (0usize, 0usize);
    let mut star: Option<(usize, usize)> = None;
    while j < n.len() {
        if i < p.len() && (p[i] == '?' || p[i] == n[j]) {
            i += 1;
            j += 1;
        } else if i < p.len() && p[i] == '*' {
            star = Some((i, j));
            i += 1;
        } else if let Some((si, sj)) = star {
            i = si + 1;
            j = sj + 1;
            star = Some((si, sj + 1));
        } else {
            return false;
        }
    }
    p[i..].iter().all(|&c| c == '*')
}

/// Read and check the sidecar of a scene.
pub fn read_meta(src: &SceneFiles) -> Result<SceneMeta, SceneError> {
    let path = src.path(SIDECAR);
    let bytes = src.read(SIDECAR)?.ok_or_else(|| SceneError::MissingFile {
        what: format!("scene sidecar ({SIDECAR})"),
        path: path.clone(),
    })?;
    let text = String::from_utf8(bytes).map_err(|_| SceneError::Sidecar {
        message: "not UTF-8 text".into(),
        path: path.clone(),
    })?;
    let meta: SceneMeta = toml::from_str(&text).map_err(|e| SceneError::Sidecar {
        message: e.message().to_string(),
        path: path.clone(),
    })?;
    let bad = |message: String| SceneError::Sidecar {
        message,
        path: path.clone(),
    };
    if meta.format != FORMAT_VERSION {
        return Err(bad(format!(
            "format version {} is not supported (this build reads version {FORMAT_VERSION})",
            meta.format
        )));
    }
    if meta.id.is_empty() || meta.id.contains(['/', '\\']) {
        return Err(bad(format!(
            "id {:?} must be non-empty and contain no slashes",
            meta.id
        )));
    }
    if meta.variants_of.as_deref().is_some_and(str::is_empty) {
        return Err(bad(
            "variants_of is empty (omit it to use the scene's own id)".into(),
        ));
    }
    if let Some(s) = meta.spawn {
        let finite = s.min.iter().chain(s.max.iter()).all(|v| v.is_finite());
        if !finite || s.min[0] >= s.max[0] || s.min[1] >= s.max[1] {
            return Err(bad(format!(
                "spawn region min {:?} max {:?} must be finite with min < max",
                s.min, s.max
            )));
        }
    }
    if let Some(problem) = meta.lighting.problem() {
        return Err(bad(problem));
    }
    for (key, list) in [("removable", &meta.removable), ("floor", &meta.floor)] {
        let mut seen = BTreeSet::new();
        for name in list {
            if name.is_empty() {
                return Err(bad(format!("{key} has an empty entry")));
            }
            if !seen.insert(name) {
                return Err(bad(format!("{key} entry {name:?} is listed twice")));
            }
        }
    }
    Ok(meta)
}
