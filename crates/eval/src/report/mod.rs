//! Reports: the base table laid out like the paper's Table 1, sweep plots
//! like its Figure 3 (PNG and SVG), and top-down trajectory pictures like
//! its Figure 4.

pub mod canvas;
pub mod pictures;

pub use pictures::{episode_picture, trajectories, trajectory_picture, write_png};

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use rpf_sim::metrics::{Aggregate, Estimate};

use crate::error::EvalError;
use crate::manifest::Axis;
use crate::run::{EvalResults, read_results};
use canvas::{Anchor, Canvas, Color};

/// Write the report of every result under `results` into `out`:
/// `report.md` (the base table, when base results exist, and one table
/// per suite) and, when sweeps exist, `sweeps.svg` and `sweeps.png`.
/// Returns the path of `report.md`.
pub fn write_report(results: &Path, out: &Path) -> Result<PathBuf, EvalError> {
    write_report_of(results, out, &[])
}

/// A trained model the report names: its label and its weights' hash (the
/// model card's `weights_blake3`, which every result of it carries).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NamedModel {
    /// Column label (e.g. the run's name).
    pub label: String,
    /// The model card's `weights_blake3`, in hex.
    pub weights: String,
}

/// [`write_report`] with the trained models named: when `models` is not
/// empty, the results of checkpoints keep only those models' columns, each
/// labelled with its name (`RPF @homes-furnished`); results of policies
/// without weights (the baselines, the expert) are always shown. Fails if a
/// named model has no result under `results`.
pub fn write_report_of(
    results: &Path,
    out: &Path,
    models: &[NamedModel],
) -> Result<PathBuf, EvalError> {
    let all = collect_named(results, models)?;
    if all.is_empty() {
        return Err(EvalError::Invalid {
            what: "results directory",
            message: "no results (run `rpf eval run` first)".into(),
            path: results.to_path_buf(),
        });
    }
    for m in models {
        let found = all.values().flat_map(|p| p.values()).any(|r| {
            r.policy.key.get("weights_blake3").and_then(|v| v.as_str()) == Some(&m.weights)
        });
        if !found {
            return Err(EvalError::Invalid {
                what: "results directory",
                message: format!(
                    "no result of model {} (weights {}): run `rpf eval run` with it first",
                    m.label, m.weights
                ),
                path: results.to_path_buf(),
            });
        }
    }
    let mut md = String::from("# Results\n\n");
    if all.contains_key("base-follow") || all.contains_key("base-home") {
        md.push_str("## Base setting (following and homing, n = 0.2, J = 30, T = 40)\n\n");
        md.push_str(&base_table(&all));
        md.push('\n');
    }
    if let Some((svg, png)) = sweep_figure(&all) {
        rpf_core::fsio::atomic_write(&out.join("sweeps.svg"), svg.as_bytes())?;
        write_png(&out.join("sweeps.png"), &png)?;
        md.push_str("## Sweeps\n\n![sweeps](sweeps.png)\n\n");
    }
    md.push_str("## Every suite\n\n");
    md.push_str(&suite_tables(&all));
    let p = out.join("report.md");
    rpf_core::fsio::atomic_write(&p, md.as_bytes())?;
    Ok(p)
}

/// Display name, colour and column order of a policy.
pub fn policy_style(name: &str) -> (String, Color, u32) {
    match name {
        "open-loop" => ("Open Loop".into(), [31, 119, 180], 0),
        "servoing" => ("Visual Servoing".into(), [255, 127, 14], 1),
        "reconstruct" => ("3D Recons. + Localize".into(), [44, 160, 44], 2),
        "rpf-no-visual-memory" => ("RPF (no visual mem.)".into(), [148, 103, 189], 3),
        "rpf-no-recurrence" => ("RPF (no recurrence)".into(), [140, 86, 75], 4),
        "rpf-constant-increment" => ("RPF (const. increment)".into(), [227, 119, 194], 5),
        "rpf-plain-gru" => ("GRU (no sequential memory)".into(), [188, 189, 34], 6),
        "rpf-nearest-neighbour" => ("Trained NN".into(), [23, 190, 207], 7),
        "rpf" => ("RPF".into(), [214, 39, 40], 8),
        "expert" => ("Expert".into(), [110, 110, 110], 9),
        other => (other.to_string(), [80, 80, 80], 10),
    }
}

/// The display name of a collected policy name: its style's label, with
/// the key prefix where one manifest holds several results of the policy
/// (e.g. two RPF checkpoints: `RPF @e70fdb1a`).
pub fn policy_label(name: &str) -> String {
    match name.split_once('@') {
        Some((p, key)) => format!("{} @{key}", policy_style(p).0),
        None => policy_style(name).0,
    }
}

/// Results files found under a results directory, by manifest then policy
/// (a policy with several results on one manifest keeps its key prefix).
pub fn collect(dir: &Path) -> Result<BTreeMap<String, BTreeMap<String, EvalResults>>, EvalError> {
    collect_named(dir, &[])
}

/// [`collect`] with named models: see [`write_report_of`].
pub fn collect_named(
    dir: &Path,
    models: &[NamedModel],
) -> Result<BTreeMap<String, BTreeMap<String, EvalResults>>, EvalError> {
    let mut out: BTreeMap<String, BTreeMap<String, EvalResults>> = BTreeMap::new();
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Ok(out);
    };
    let mut files: Vec<PathBuf> = Vec::new();
    for e in rd.flatten() {
        if e.path().is_dir()
            && let Ok(inner) = std::fs::read_dir(e.path())
        {
            for f in inner.flatten() {
                let p = f.path();
                let is_summary = p.file_name().is_some_and(|n| {
                    let n = n.to_string_lossy();
                    n.ends_with(".json") && !n.ends_with(".episodes.jsonl")
                });
                if is_summary {
                    files.push(p);
                }
            }
        }
    }
    files.sort();
    let mut all = Vec::new();
    for f in files {
        let r = read_results(&f)?;
        let weights = r.policy.key.get("weights_blake3").and_then(|v| v.as_str());
        let named = weights.and_then(|w| models.iter().find(|m| m.weights == w));
        match (weights, named) {
            (Some(_), None) if !models.is_empty() => continue,
            _ => all.push((r, named)),
        }
    }
    for (r, named) in all.iter() {
        let same = all
            .iter()
            .filter(|(o, _)| o.manifest == r.manifest && o.policy.name == r.policy.name)
            .count();
        let key = &r.policy.key;
        // A stop rule on the same weights is another policy.
        let threshold = key
            .get("stop_threshold")
            .and_then(|v| v.as_f64())
            .map(|t| format!(" stay>={t:.2}"))
            .unwrap_or_default();
        let confidence = key
            .get("stop_confidence")
            .and_then(|v| v.as_f64())
            .map(|c| format!(" sure>={c:.2}"))
            .unwrap_or_default();
        let latch = if key.get("stop_latch").is_some() {
            " latched"
        } else {
            ""
        };
        let rule = format!("{threshold}{confidence}{latch}");
        let name = match named {
            // A named model by its name, in every suite.
            Some(m) => format!("{}@{}{rule}", r.policy.name, m.label),
            // Checkpoints by their weights (the same in every suite),
            // other policies by the results key.
            None if same > 1 => {
                let tag = key
                    .get("weights_blake3")
                    .and_then(|v| v.as_str())
                    .map_or_else(|| r.key.short(8), |h| h.chars().take(8).collect());
                format!("{}@{tag}{rule}", r.policy.name)
            }
            None => r.policy.name.clone(),
        };
        out.entry(r.manifest.clone())
            .or_default()
            .insert(name, r.clone());
    }
    Ok(out)
}

fn order(policies: &BTreeMap<String, EvalResults>) -> Vec<&String> {
    let mut v: Vec<&String> = policies.keys().collect();
    v.sort_by_key(|n| {
        (
            policy_style(n.split('@').next().unwrap_or(n)).2,
            (*n).clone(),
        )
    });
    v
}

/// Picks one statistic of an aggregate (by reference).
type MetricRef = fn(&Aggregate) -> &Estimate;
/// Picks one statistic of an aggregate (by value).
type MetricOf = fn(&Aggregate) -> Estimate;

fn fmt_est(e: &Estimate) -> String {
    format!("{:.3} <sub>[{:.2}, {:.2}]</sub>", e.value, e.lo, e.hi)
}

/// The base table (Markdown) from the `base-follow` and `base-home`
/// results: success rate, SPL and median normalised distance with 95%
/// bootstrap intervals, one column per policy.
pub fn base_table(all: &BTreeMap<String, BTreeMap<String, EvalResults>>) -> String {
    let mut names: Vec<String> = Vec::new();
    for m in ["base-follow", "base-home"] {
        if let Some(p) = all.get(m) {
            for n in order(p) {
                if !names.contains(n) {
                    names.push(n.clone());
                }
            }
        }
    }
    names.sort_by_key(|n| (policy_style(n.split('@').next().unwrap_or(n)).2, n.clone()));
    let mut s = String::new();
    let _ = write!(s, "| |");
    for n in &names {
        let _ = write!(s, " {} |", policy_label(n));
    }
    let _ = writeln!(s);
    let _ = write!(s, "|---|");
    for _ in &names {
        let _ = write!(s, "---|");
    }
    let _ = writeln!(s);
    for (m, title) in [("base-follow", "Following"), ("base-home", "Homing")] {
        let _ = write!(s, "| **{title}** |");
        for _ in &names {
            let _ = write!(s, " |");
        }
        let _ = writeln!(s);
        let rows: [(&str, MetricRef); 3] = [
            ("Success rate ↑", |a| &a.success),
            ("SPL ↑", |a| &a.spl),
            ("Median normalised distance ↓", |a| {
                &a.median_normalised_distance
            }),
        ];
        for (label, get) in rows {
            let _ = write!(s, "| {label} |");
            for n in &names {
                let cell = all
                    .get(m)
                    .and_then(|p| p.get(n))
                    .and_then(|r| r.settings.first())
                    .map(|st| match &st.aggregate {
                        Some(a) => fmt_est(get(a)),
                        None => "--".into(),
                    })
                    .unwrap_or_else(|| "not run".into());
                let _ = write!(s, " {cell} |");
            }
            let _ = writeln!(s);
        }
    }
    s
}

/// A table per suite: one row per setting, one column per policy, each
/// cell the success rate / SPL / median normalised distance.
pub fn suite_tables(all: &BTreeMap<String, BTreeMap<String, EvalResults>>) -> String {
    let mut s = String::new();
    for (suite, policies) in all {
        let names = order(policies);
        let Some(first) = names.first().map(|n| &policies[*n]) else {
            continue;
        };
        let _ = writeln!(s, "### {suite}\n");
        let _ = writeln!(
            s,
            "Success rate / SPL / median normalised distance, with 95% bootstrap intervals of the success rate.\n"
        );
        let _ = write!(s, "| setting |");
        for n in &names {
            let _ = write!(s, " {} |", policy_label(n));
        }
        let _ = writeln!(s);
        let _ = write!(s, "|---|");
        for _ in &names {
            let _ = write!(s, "---|");
        }
        let _ = writeln!(s);
        for (i, st) in first.settings.iter().enumerate() {
            let _ = write!(s, "| {} {} |", st.setting.task, st.setting.label);
            for n in &names {
                let cell = policies[*n]
                    .settings
                    .get(i)
                    .and_then(|x| x.aggregate.as_ref())
                    .map(|a| {
                        format!(
                            "{:.2} <sub>[{:.2}, {:.2}]</sub> / {:.2} / {:.2}",
                            a.success.value,
                            a.success.lo,
                            a.success.hi,
                            a.spl.value,
                            a.median_normalised_distance.value
                        )
                    })
                    .unwrap_or_else(|| "--".into());
                let _ = write!(s, " {cell} |");
            }
            let _ = writeln!(s);
        }
        let _ = writeln!(s);
    }
    s
}

/// One line of a sweep plot.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend name.
    pub name: String,
    /// Colour.
    pub color: Color,
    /// (x, estimate) points.
    pub points: Vec<(f64, Estimate)>,
}

/// One panel of a figure.
#[derive(Clone, Debug)]
pub struct Panel {
    /// Title (top row only).
    pub title: String,
    /// y label (left column only).
    pub ylabel: String,
    /// Ticks on x: (value, label).
    pub xticks: Vec<(f64, String)>,
    /// The training setting, drawn as a dotted vertical line.
    pub base_x: Option<f64>,
    /// y range.
    pub y: (f64, f64),
    /// Lines.
    pub series: Vec<Series>,
}

const PW: f64 = 230.0;
const PH: f64 = 170.0;
const ML: f64 = 62.0;
const MT: f64 = 58.0;
const GAP_X: f64 = 28.0;
const GAP_Y: f64 = 46.0;

/// Where each legend entry (a swatch and its name) goes, in lines from
/// `left` no wider than `width` (an entry wider than a line has a line of
/// its own): each entry's x and line, and the index of the last line.
pub(crate) fn legend_layout<'a>(
    names: impl IntoIterator<Item = &'a str>,
    left: f64,
    width: f64,
) -> (Vec<(f64, usize)>, usize) {
    let item = |name: &str| 34.0 + name.len() as f64 * 8.0;
    let mut places = Vec::new();
    let (mut lx, mut line) = (left, 0usize);
    for name in names {
        if lx > left && lx + item(name) > width {
            (lx, line) = (left, line + 1);
        }
        places.push((lx, line));
        lx += item(name);
    }
    (places, line)
}

/// Draw a grid of panels (rows x columns) with a shared legend; returns
/// (SVG, PNG raster).
pub fn figure(panels: &[Vec<Panel>], legend: &[(String, Color)]) -> (String, image::RgbImage) {
    let rows = panels.len();
    let cols = panels.iter().map(Vec::len).max().unwrap_or(0);
    let w = ML + cols as f64 * (PW + GAP_X) + 10.0;
    // The legend in lines as wide as the figure.
    let (places, line) = legend_layout(legend.iter().map(|(n, _)| n.as_str()), ML, w);
    let h = MT + rows as f64 * (PH + GAP_Y) + 50.0 + 20.0 * line as f64;
    let mut c = Canvas::new(w.ceil() as u32, h.ceil() as u32);
    let black = [0, 0, 0];
    let grey = [200, 200, 200];
    for (ri, row) in panels.iter().enumerate() {
        for (ci, p) in row.iter().enumerate() {
            let x0 = ML + ci as f64 * (PW + GAP_X);
            let y0 = MT + ri as f64 * (PH + GAP_Y);
            let xs: Vec<f64> = p.xticks.iter().map(|t| t.0).collect();
            let (xmin, xmax) = (
                xs.iter().copied().fold(f64::INFINITY, f64::min),
                xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            );
            let span = if xmax > xmin { xmax - xmin } else { 1.0 };
            let px = |x: f64| x0 + 10.0 + (x - xmin) / span * (PW - 20.0);
            let py = |y: f64| y0 + PH - (y - p.y.0) / (p.y.1 - p.y.0) * PH;
            for k in 0..=4 {
                let yv = p.y.0 + (p.y.1 - p.y.0) * f64::from(k) / 4.0;
                c.polyline(&[(x0, py(yv)), (x0 + PW, py(yv))], grey, 0.6, false);
                if ci == 0 {
                    c.text(
                        x0 - 6.0,
                        py(yv) + 4.0,
                        &format!("{yv:.2}"),
                        11.0,
                        black,
                        Anchor::End,
                    );
                }
            }
            if let Some(b) = p.base_x {
                c.polyline(&[(px(b), y0), (px(b), y0 + PH)], [90, 90, 90], 1.0, true);
            }
            for s in &p.series {
                if s.points.is_empty() {
                    continue;
                }
                let mut band: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .map(|(x, e)| (px(*x), py(e.hi.clamp(p.y.0, p.y.1))))
                    .collect();
                band.extend(
                    s.points
                        .iter()
                        .rev()
                        .map(|(x, e)| (px(*x), py(e.lo.clamp(p.y.0, p.y.1)))),
                );
                c.polygon(&band, s.color, 0.18);
                let line: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .map(|(x, e)| (px(*x), py(e.value.clamp(p.y.0, p.y.1))))
                    .collect();
                c.polyline(&line, s.color, 2.0, false);
                for &(x, y) in &line {
                    c.circle(x, y, 2.5, s.color);
                }
            }
            c.rect(x0, y0, PW, PH, black, false);
            for (v, label) in &p.xticks {
                c.polyline(
                    &[(px(*v), y0 + PH), (px(*v), y0 + PH + 4.0)],
                    black,
                    1.0,
                    false,
                );
                c.text(px(*v), y0 + PH + 16.0, label, 11.0, black, Anchor::Middle);
            }
            if ri == 0 {
                c.text(
                    x0 + PW / 2.0,
                    y0 - 10.0,
                    &p.title,
                    13.0,
                    black,
                    Anchor::Middle,
                );
            }
            if ci == 0 {
                // Above the column titles on the first row.
                let ly = if ri == 0 { y0 - 32.0 } else { y0 - 8.0 };
                c.text(4.0, ly, &p.ylabel, 12.0, black, Anchor::Start);
            }
        }
    }
    let top = h - 18.0 - 20.0 * line as f64;
    for ((name, color), &(lx, line)) in legend.iter().zip(&places) {
        let ly = top + 20.0 * line as f64;
        c.rect(lx, ly - 9.0, 18.0, 10.0, *color, true);
        c.text(lx + 24.0, ly, name, 12.0, black, Anchor::Start);
    }
    c.finish()
}

/// The sweep suites in the order of the paper's Figure 3 columns.
pub const SWEEPS: [(&str, &str); 5] = [
    ("noise-follow", "Following: actuation noise"),
    ("obstacle-follow", "Following: obstacle distance"),
    ("length-follow", "Following: path length"),
    ("noise-home", "Homing: actuation noise"),
    ("world-change", "Following: world change"),
];

fn base_value(axis: Axis) -> Option<f64> {
    match axis {
        Axis::Noise => Some(0.2),
        Axis::ObstacleDistance => Some(0.0),
        Axis::PathLength => Some(1.0),
        Axis::WorldChange => Some(0.5),
        Axis::Base => None,
    }
}

/// The colour of each result's line in the sweeps and its rank within its
/// policy. Where a policy has several results (checkpoints), the one with
/// the highest mean success (`scores`) keeps the policy's colour and the
/// others get lighter shades of it in order, so that the best stands out.
fn sweep_colors(scores: &BTreeMap<String, f64>) -> BTreeMap<String, (Color, usize)> {
    let mut groups: BTreeMap<&str, Vec<(&String, f64)>> = BTreeMap::new();
    for (n, s) in scores {
        let policy = n.split('@').next().unwrap_or(n);
        groups.entry(policy).or_default().push((n, *s));
    }
    let mut out = BTreeMap::new();
    for (policy, mut members) in groups {
        members.sort_by(|a, b| b.1.total_cmp(&a.1).then_with(|| a.0.cmp(b.0)));
        let base = policy_style(policy).1;
        let last = members.len().saturating_sub(1).max(1) as f64;
        for (rank, (n, _)) in members.into_iter().enumerate() {
            out.insert(n.clone(), (lighter(base, 0.7 * rank as f64 / last), rank));
        }
    }
    out
}

/// `c` mixed with white: `t` = 0 is `c`, 1 is white.
fn lighter(c: Color, t: f64) -> Color {
    c.map(|v| (f64::from(v) + (255.0 - f64::from(v)) * t).round() as u8)
}

/// The sweep figure (rows: success, SPL, median normalised distance;
/// columns: the sweep suites that have results).
pub fn sweep_figure(
    all: &BTreeMap<String, BTreeMap<String, EvalResults>>,
) -> Option<(String, image::RgbImage)> {
    let metrics: [(&str, MetricOf, (f64, f64)); 3] = [
        ("Success rate", |a| a.success, (0.0, 1.0)),
        ("SPL", |a| a.spl, (0.0, 1.0)),
        (
            "Median normalised distance",
            |a| a.median_normalised_distance,
            (0.0, 1.0),
        ),
    ];
    let cols: Vec<(&str, &str)> = SWEEPS
        .iter()
        .copied()
        .filter(|(m, _)| all.contains_key(*m))
        .collect();
    if cols.is_empty() {
        return None;
    }
    // Mean success over every sweep setting, to tell a policy's results
    // apart by shade.
    let mut sums: BTreeMap<String, (f64, u32)> = BTreeMap::new();
    for (suite, _) in &cols {
        for (n, r) in &all[*suite] {
            let e = sums.entry(n.clone()).or_default();
            for a in r.settings.iter().filter_map(|s| s.aggregate.as_ref()) {
                e.0 += a.success.value;
                e.1 += 1;
            }
        }
    }
    let scores = sums
        .into_iter()
        .map(|(n, (sum, k))| (n, if k > 0 { sum / f64::from(k) } else { 0.0 }))
        .collect();
    let shades = sweep_colors(&scores);
    let mut legend: Vec<(String, Color, (u32, usize))> = Vec::new();
    let mut rows = Vec::new();
    for (mi, (mname, get, yr)) in metrics.iter().enumerate() {
        let mut row = Vec::new();
        for (suite, title) in &cols {
            let policies = &all[*suite];
            let mut series = Vec::new();
            let mut xticks: Vec<(f64, String)> = Vec::new();
            let mut axis = Axis::Base;
            for n in order(policies) {
                let r = &policies[n];
                let ord = policy_style(n.split('@').next().unwrap_or(n)).2;
                let (color, rank) = shades[n];
                let disp = policy_label(n);
                let mut pts = Vec::new();
                for s in &r.settings {
                    axis = s.setting.axis;
                    if !xticks.iter().any(|t| t.0 == s.setting.value) {
                        xticks.push((
                            s.setting.value,
                            s.setting.label.replace("n=", "").replace("r=", ""),
                        ));
                    }
                    if let Some(a) = &s.aggregate {
                        pts.push((s.setting.value, get(a)));
                    }
                }
                if mi == 0 && !legend.iter().any(|l| l.0 == disp) && !pts.is_empty() {
                    legend.push((disp.clone(), color, (ord, rank)));
                }
                series.push((
                    rank,
                    Series {
                        name: disp,
                        color,
                        points: pts,
                    },
                ));
            }
            // A policy's best result is drawn last, over its lighter shades.
            series.sort_by_key(|s| std::cmp::Reverse(s.0));
            let series = series.into_iter().map(|s| s.1).collect();
            xticks.sort_by(|a, b| a.0.total_cmp(&b.0));
            row.push(Panel {
                title: (*title).to_string(),
                ylabel: (*mname).to_string(),
                xticks,
                base_x: base_value(axis),
                y: *yr,
                series,
            });
        }
        rows.push(row);
    }
    legend.sort_by_key(|l| l.2);
    let legend: Vec<(String, Color)> = legend.into_iter().map(|l| (l.0, l.1)).collect();
    Some(figure(&rows, &legend))
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::path::Path;

    use super::{
        NamedModel, Panel, collect, collect_named, figure, legend_layout, lighter, policy_label,
        policy_style, sweep_colors, write_report_of,
    };

    #[test]
    fn several_results_of_one_policy_get_shades_with_the_best_in_its_colour() {
        let scores: BTreeMap<String, f64> = [
            ("rpf@aaaaaaaa", 0.5),
            ("rpf@bbbbbbbb", 0.8),
            ("rpf@cccccccc", 0.2),
            ("servoing", 0.4),
        ]
        .into_iter()
        .map(|(n, s)| (n.to_string(), s))
        .collect();
        let c = sweep_colors(&scores);
        let red = policy_style("rpf").1;
        assert_eq!(c["rpf@bbbbbbbb"], (red, 0));
        assert_eq!(c["rpf@aaaaaaaa"].1, 1);
        assert_eq!(c["rpf@cccccccc"], (lighter(red, 0.7), 2));
        assert_eq!(c["servoing"], (policy_style("servoing").1, 0));
        // Lighter means closer to white in every channel, and all differ.
        let (a, b) = (c["rpf@aaaaaaaa"].0, c["rpf@cccccccc"].0);
        assert!(
            (0..3).all(|i| red[i] <= a[i] && a[i] <= b[i]),
            "{red:?} {a:?} {b:?}"
        );
        assert!(red != a && a != b);
        assert_eq!(lighter([0, 100, 255], 1.0), [255, 255, 255]);
    }

    #[test]
    fn named_models_are_the_only_checkpoints_and_carry_their_labels() {
        // The committed results: many RPF checkpoints, the baselines.
        let results = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../results");
        let everything = collect(&results).unwrap();
        let base = &everything["base-follow"];
        assert!(base.keys().filter(|n| n.starts_with("rpf@")).count() > 3);
        // The furnished-houses model and the wide model, named.
        let named = [
            NamedModel {
                label: "homes-furnished".into(),
                weights: "19ff251f5044a49bb8e4d8eb0950e601f845a0f0cd22bc06541854bc4f2d36ab".into(),
            },
            NamedModel {
                label: "wide".into(),
                weights: "5f486d33f9a77d94baf7da2c978385e349bb0cd4329ce6038a30db6bb019dbdc".into(),
            },
        ];
        let some = collect_named(&results, &named).unwrap();
        let base = &some["base-follow"];
        let rpf: Vec<&String> = base.keys().filter(|n| n.starts_with("rpf")).collect();
        assert_eq!(
            rpf,
            ["rpf@homes-furnished", "rpf@wide"],
            "{:?}",
            base.keys()
        );
        for baseline in ["open-loop", "servoing", "reconstruct", "expert"] {
            assert!(base.contains_key(baseline), "{baseline}: {:?}", base.keys());
        }
        // The same results as without names, under the new name.
        let w = everything["base-follow"]
            .iter()
            .find(|(_, r)| r.policy.key["weights_blake3"] == named[0].weights.as_str())
            .unwrap()
            .1;
        assert_eq!(base["rpf@homes-furnished"].key, w.key);
        assert_eq!(policy_label("rpf@homes-furnished"), "RPF @homes-furnished");
        // The report shows those columns only; a model without results is
        // refused.
        let out = tempfile::tempdir().unwrap();
        let md = std::fs::read_to_string(write_report_of(&results, out.path(), &named).unwrap())
            .unwrap();
        assert!(md.contains("RPF @homes-furnished") && md.contains("RPF @wide"));
        assert!(
            !md.contains("RPF @e70fdb1a"),
            "an unnamed checkpoint is shown"
        );
        let missing = NamedModel {
            label: "never-run".into(),
            weights: "00".repeat(32),
        };
        let e = write_report_of(&results, out.path(), &[missing]).unwrap_err();
        assert!(
            e.to_string().contains("no result of model never-run"),
            "{e}"
        );
    }

    #[test]
    fn legend_entries_wrap_at_the_width_and_a_wide_one_gets_its_own_line() {
        // The four policies of a trajectory picture under a 387 px map.
        let names = [
            "Open Loop",
            "Visual Servoing",
            "3D Recons. + Localize",
            "RPF",
        ];
        let (places, last) = legend_layout(names, 6.0, 387.0);
        assert_eq!(places.len(), 4);
        assert!(last >= 1, "{places:?}");
        for (name, &(x, _)) in names.iter().zip(&places) {
            assert!(x + 34.0 + name.len() as f64 * 8.0 <= 387.0, "{name} at {x}");
        }
        assert_eq!(places[0], (6.0, 0));
        // Wide enough: one line, as before.
        let (one, last) = legend_layout(names, 6.0, 2000.0);
        assert_eq!(last, 0);
        assert!(one.windows(2).all(|w| w[0].0 < w[1].0));
        // An entry wider than the line is put on a line of its own.
        let (p, last) = legend_layout(["a", "a very long name indeed", "b"], 0.0, 60.0);
        assert_eq!(last, 2);
        assert_eq!(p.iter().map(|q| q.1).collect::<Vec<_>>(), [0, 1, 2]);
    }

    #[test]
    fn a_long_legend_wraps_onto_more_lines_inside_the_figure() {
        let panel = Panel {
            title: "t".into(),
            ylabel: "y".into(),
            xticks: vec![(0.0, "0".into()), (1.0, "1".into())],
            base_x: None,
            y: (0.0, 1.0),
            series: Vec::new(),
        };
        let panels = vec![vec![panel.clone(), panel]];
        let one = vec![("Open Loop".to_string(), [0, 0, 255])];
        let many: Vec<(String, [u8; 3])> = (0..12)
            .map(|i| (format!("RPF @a-long-model-label-{i}"), [255, 0, 0]))
            .collect();
        let (_, short) = figure(&panels, &one);
        let (svg, long) = figure(&panels, &many);
        assert_eq!(short.width(), long.width());
        assert!(
            long.height() >= short.height() + 3 * 20,
            "{} / {}",
            long.height(),
            short.height()
        );
        // Every label starts inside the figure.
        for part in svg.split("<text").skip(1) {
            let x: f64 = part
                .split("x=\"")
                .nth(1)
                .unwrap()
                .split('"')
                .next()
                .unwrap()
                .parse()
                .unwrap();
            assert!(x < f64::from(long.width()), "{x}");
        }
    }

    #[test]
    fn labels_name_the_policy_and_tell_checkpoints_apart() {
        assert_eq!(policy_label("servoing"), "Visual Servoing");
        assert_eq!(policy_label("rpf-no-visual-memory"), "RPF (no visual mem.)");
        assert_eq!(policy_label("rpf@e70fdb1a"), "RPF @e70fdb1a");
        assert_ne!(policy_label("rpf@e70fdb1a"), policy_label("rpf@0123abcd"));
    }
}
