//! What `rpf scenes info` reports about a scene's floor and navigable
//! space, and warnings for the mistakes a hand-written sidecar makes most
//! (a wrong `up` axis or `units`, a floor not at z = 0, a navigable area
//! that is a small part of the floor).

use serde::Serialize;

use crate::mesh::Scene;
use crate::nav::{NavConfig, NavGrid};

/// Floor and navigable space of one world variant, with warnings.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Diagnosis {
    /// Area (m^2) with walkable floor under it; None when the scene has no
    /// floor surface (upward-facing faces within a step of z = 0).
    pub floor_m2: Option<f64>,
    /// Navigable area (m^2): the main component of the free space.
    pub navigable_m2: f64,
    /// Number of open components of at least 0.25 m^2 (clearance >= the
    /// robot radius) that the main-component rule considers.
    pub components: usize,
    /// Area (m^2) of the open space outside the main component.
    pub unreachable_m2: f64,
    /// Problems worth a look, each naming the sidecar key to check.
    pub warnings: Vec<String>,
}

impl Diagnosis {
    /// Navigable share of the floor, when the scene has a floor.
    pub fn navigable_share(&self) -> Option<f64> {
        self.floor_m2
            .filter(|&f| f > 0.0)
            .map(|f| self.navigable_m2 / f)
    }
}

/// Smallest component counted by [`Diagnosis::components`] (m^2).
const MIN_COMPONENT_M2: f64 = 0.25;

/// Diagnose world variant `r` of a scene with the default grid.
pub fn diagnose(scene: &Scene, r: f64) -> Diagnosis {
    let config = NavConfig::default();
    let grid = NavGrid::build(scene, &scene.variant(r), &config);
    diagnose_grid(scene, &grid)
}

/// Diagnose a scene with a grid already built for it.
pub fn diagnose_grid(scene: &Scene, grid: &NavGrid) -> Diagnosis {
    let cell_area = grid.config.cell * grid.config.cell;
    let components = grid.open_components(MIN_COMPONENT_M2);
    let open_m2 = components.iter().sum::<usize>() as f64 * cell_area;
    let navigable_m2 = grid.navigable_area();
    let floor_m2 = grid.floor_area();
    let mut warnings = Vec::new();
    let b = scene.bounds;
    let ext = [
        f64::from(b.max[0] - b.min[0]),
        f64::from(b.max[1] - b.min[1]),
        f64::from(b.max[2] - b.min[2]),
    ];
    let wide = ext[0].max(ext[1]);
    if wide > 300.0 {
        warnings.push(format!(
            "the scene is {:.0} m x {:.0} m: are the OBJ coordinates in centimetres or millimetres? (check `units` in scene.toml)",
            ext[0], ext[1]
        ));
    } else if wide < 1.5 {
        warnings.push(format!(
            "the scene is only {:.2} m x {:.2} m: are the OBJ coordinates in metres? (check `units` in scene.toml)",
            ext[0], ext[1]
        ));
    }
    if f64::from(b.max[2]) <= 0.05 && ext[2] > 0.5 {
        warnings.push(format!(
            "all geometry lies below the floor (z from {:.2} to {:.2} m): is the OBJ y-up? (check `up` in scene.toml)",
            b.min[2], b.max[2]
        ));
    } else if ext[2] > 1.5 * wide && ext[2] > 4.0 {
        warnings.push(format!(
            "the scene is {:.1} m tall and {:.1} m wide: is the up axis right? (check `up` in scene.toml)",
            ext[2], wide
        ));
    }
    if floor_m2.is_none() {
        warnings.push(match largest_level_surface(scene) {
            Some(z) => format!(
                "no floor at z = 0: the largest level surface is at z = {z:.2} m; the floor must be at z = 0 (check `up` and `units` in scene.toml, or move the model)"
            ),
            None => "no level surface at z = 0, so the outside cannot be told from the floor (check `up` and `units` in scene.toml)".to_string(),
        });
    }
    if navigable_m2 < 2.0 {
        warnings.push(format!(
            "the navigable area is only {navigable_m2:.1} m^2: `rpf scenes map` shows what the robot may use"
        ));
    }
    if let Some(f) = floor_m2.filter(|&f| f > 0.0) {
        // Clearance eats about a robot radius along every wall: below half
        // of the floor something cuts the house apart.
        if navigable_m2 < 0.5 * f {
            warnings.push(format!(
                "only {:.0} % of the {f:.1} m^2 floor is navigable ({} open components): a door may be too narrow or a floor missing; `rpf scenes map` shows where",
                100.0 * navigable_m2 / f,
                components.len()
            ));
        }
    }
    Diagnosis {
        floor_m2,
        navigable_m2,
        components: components.len(),
        unreachable_m2: (open_m2 - navigable_m2).max(0.0),
        warnings,
    }
}

/// Height of the level surface (faces within 10 degrees of horizontal,
/// facing up) with the largest area, in 5 cm bins.
fn largest_level_surface(scene: &Scene) -> Option<f64> {
    let mut bins: std::collections::BTreeMap<i64, f64> = std::collections::BTreeMap::new();
    for t in &scene.triangles {
        let n = t.cross();
        let norm = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if norm <= 0.0 || n[2] < 0.985 * norm {
            continue;
        }
        let z = (t.v[0][2] + t.v[1][2] + t.v[2][2]) / 3.0;
        *bins
            .entry((f64::from(z) / 0.05).round() as i64)
            .or_default() += f64::from(norm) * 0.5;
    }
    bins.into_iter()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(k, _)| k as f64 * 0.05)
}
