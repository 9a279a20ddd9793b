//! `rpf scenes ...`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use rpf_scenes::{Camera, Frame, NavConfig, NavGrid, Renderer, Split, house, load_scene};

use crate::progress::progress_bar;

#[derive(Debug, Args)]
pub struct ScenesArgs {
    #[command(subcommand)]
    command: ScenesCommand,
}

#[derive(Debug, Subcommand)]
enum ScenesCommand {
    /// Generate procedural houses into <out>/<split>/<id>/.
    Generate {
        /// Split whose seeds to use.
        #[arg(long, value_parser = parse_split)]
        split: Split,
        /// Number of houses.
        #[arg(long)]
        count: u32,
        /// Index of the first house.
        #[arg(long, default_value_t = 0)]
        start: u32,
        /// Size class: standard (3-8 rooms) or large (8-12 rooms).
        #[arg(long, default_value = "standard", value_parser = parse_size)]
        size: house::HouseSize,
        /// Style: textured, painted (flat neutral paint, halls, narrow doors),
        /// open (open-plan flats in cool flat colours), furnished (painted,
        /// with real furniture models of the catalog `make furniture`
        /// installs; RPF_FURNITURE names another) or varied (painted
        /// layouts in colours and light drawn from the whole range).
        #[arg(long, default_value = "textured")]
        style: house::HouseStyle,
        /// Root directory of generated scenes.
        #[arg(long, default_value = "datasets/scenes")]
        out: PathBuf,
    },
    /// List a furniture catalog (the real models of `furnished` houses):
    /// models of each kind, entries left out and why, content hash.
    Furniture {
        /// Catalog directory (Sweet Home 3D libraries).
        #[arg(long, default_value = rpf_scenes::house::catalog::DEFAULT_ROOT)]
        catalog: PathBuf,
        /// Also list every model (kind, name, triangles, library, author).
        #[arg(long)]
        models: bool,
        /// Also list every entry left out, with the reason.
        #[arg(long)]
        skipped: bool,
    },
    /// Print a scene's id, content hash, size and free space.
    Info {
        /// Scene directory.
        #[arg(long)]
        scene: PathBuf,
    },
    /// Write a scene.toml for a directory holding an OBJ + MTL (units, up
    /// axis, floor and removable furniture guessed from the OBJ and stated
    /// as comments), check that the scene loads and print its floor and
    /// navigable area.
    Init {
        /// Scene directory (with the OBJ, its MTL and textures).
        #[arg(long)]
        scene: PathBuf,
        /// The OBJ file, relative to the directory (default: the only .obj
        /// file in it).
        #[arg(long)]
        obj: Option<String>,
        /// Scene id (default: the directory's name).
        #[arg(long)]
        id: Option<String>,
        /// Replace an existing scene.toml.
        #[arg(long)]
        force: bool,
    },
    /// Copy a scene with every texture replaced by its mean colour (the
    /// same geometry, objects and light): whether a policy needs the
    /// texture. A generated textured house becomes the flat house of its
    /// index (what `generate --style flat` makes); any other scene is
    /// named --id.
    Flatten {
        /// Scene directory.
        #[arg(long)]
        scene: PathBuf,
        /// Directory of the copy (must not exist).
        #[arg(long)]
        out: PathBuf,
        /// Id of the copy (default: the scene's id with `-flat`; not for
        /// generated houses, whose copy has the flat house's id).
        #[arg(long)]
        id: Option<String>,
    },
    /// Print a scene's content hash.
    Hash {
        /// Scene directory.
        #[arg(long)]
        scene: PathBuf,
    },
    /// Draw the top-down occupancy map of a scene as PNG.
    Map {
        /// Scene directory.
        #[arg(long)]
        scene: PathBuf,
        /// Output PNG file.
        #[arg(long)]
        out: PathBuf,
        /// World variant r (removable objects with u < r are present).
        #[arg(long, default_value_t = 1.0)]
        variant: f64,
        /// Image pixels per grid cell.
        #[arg(long, default_value_t = 3)]
        px: u32,
    },
    /// Sample an episode (reference path and task) and print it as JSON.
    Episode(crate::episode_cmd::EpisodeArgs),
    /// Render a first-person view (RGB PNG, optionally depth PNG).
    Render {
        /// Scene directory.
        #[arg(long)]
        scene: PathBuf,
        /// Robot pose `x,y,theta` (metres, radians).
        #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
        pose: rpf_core::Pose,
        /// Output PNG file.
        #[arg(long)]
        out: PathBuf,
        /// Also write the depth image (grey, near = bright) to this PNG.
        #[arg(long)]
        depth: Option<PathBuf>,
        /// Image width in pixels.
        #[arg(long, default_value_t = 256)]
        width: u32,
        /// Image height in pixels.
        #[arg(long, default_value_t = 256)]
        height: u32,
        /// Horizontal field of view (degrees).
        #[arg(long, default_value_t = 60.0)]
        fov: f32,
        /// Downward tilt (degrees).
        #[arg(long, default_value_t = 15.0)]
        tilt: f32,
        /// Camera height (m).
        #[arg(long, default_value_t = 1.2)]
        eye_height: f32,
        /// World variant r.
        #[arg(long, default_value_t = 1.0)]
        variant: f64,
    },
}

fn parse_split(s: &str) -> Result<Split, String> {
    s.parse()
}

fn parse_size(s: &str) -> Result<house::HouseSize, String> {
    match s {
        "standard" => Ok(house::HouseSize::Standard),
        "large" => Ok(house::HouseSize::Large),
        _ => Err(format!(
            "unknown house size {s:?} (expected standard or large)"
        )),
    }
}

fn parse_pose(s: &str) -> Result<rpf_core::Pose, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("pose {s:?}: {e} (expected x,y,theta)"))?;
    match v.as_slice() {
        [x, y, t] if v.iter().all(|a| a.is_finite()) => Ok(rpf_core::Pose::new(*x, *y, *t)),
        _ => Err(format!(
            "pose {s:?}: expected three finite numbers x,y,theta"
        )),
    }
}

#[allow(clippy::print_stdout)]
pub fn run(args: ScenesArgs) -> Result<()> {
    match args.command {
        ScenesCommand::Generate {
            split,
            count,
            start,
            size,
            style,
            out,
        } => {
            let Some(end) = start.checked_add(count) else {
                bail!("--start {start} + --count {count} overflows");
            };
            let bar = progress_bar(u64::from(count), &format!("houses ({split})"));
            let outcomes =
                house::generate_split_styled(&out, split, size, style, start..end, &|| bar.inc(1))
                    .with_context(|| {
                        format!("generating {split} {style} houses under {}", out.display())
                    })?;
            bar.finish_and_clear();
            let written = outcomes
                .iter()
                .filter(|o| matches!(o, house::GenOutcome::Written { .. }))
                .count();
            println!(
                "{split}: {written} written, {} unchanged, in {}",
                outcomes.len() - written,
                out.join(split.as_str()).display()
            );
        }
        ScenesCommand::Info { scene } => {
            let s =
                load_scene(&scene).with_context(|| format!("loading scene {}", scene.display()))?;
            println!("id:           {}", s.meta.id);
            println!("split:        {}", s.meta.split);
            println!("content hash: {}", s.content_hash);
            println!(
                "objects:      {} ({} removable)",
                s.objects.len(),
                s.objects.iter().filter(|o| o.removable).count()
            );
            println!("triangles:    {}", s.triangles.len());
            println!("textures:     {}", s.textures.len());
            if let Some(g) = &s.meta.generator {
                println!(
                    "generator:    {} version {}, seed {}, {:?} size, {} style",
                    g.name, g.version, g.seed, g.size, g.style
                );
            }
            let l = &s.meta.lighting;
            println!(
                "lighting:     ambient {}, diffuse {}, towards {:?}{}",
                l.ambient,
                l.diffuse,
                l.direction,
                if l.is_default() { " (default)" } else { "" }
            );
            println!(
                "bounds:       [{:.2}, {:.2}] x [{:.2}, {:.2}] m",
                s.bounds.min[0], s.bounds.max[0], s.bounds.min[1], s.bounds.max[1]
            );
            let spawn = match s.meta.spawn {
                Some(sp) => format!(
                    "[{:.2}, {:.2}] x [{:.2}, {:.2}] m",
                    sp.min[0], sp.max[0], sp.min[1], sp.max[1]
                ),
                None => "anywhere on the navigable floor".to_string(),
            };
            println!("spawn:        {spawn}");
            let cfg = NavConfig::default();
            let mut warnings = Vec::new();
            for r in [0.1, 0.5, 0.9] {
                let g = NavGrid::build(&s, &s.variant(r), &cfg);
                let d = rpf_scenes::diagnose_grid(&s, &g);
                let floor = match (d.floor_m2, d.navigable_share()) {
                    (Some(f), Some(share)) => {
                        format!("floor {f:.1} m^2, {:.0} % of it navigable", 100.0 * share)
                    }
                    _ => "no floor surface".to_string(),
                };
                println!(
                    "r = {r}:      navigable {:.1} m^2, {floor}, {} open component(s), {:.1} m^2 open but unreachable ({} objects present)",
                    d.navigable_m2,
                    d.components,
                    d.unreachable_m2,
                    s.variant(r).count()
                );
                for w in d.warnings {
                    if !warnings.contains(&w) {
                        warnings.push(w);
                    }
                }
            }
            for w in &warnings {
                println!("warning:      {w}");
            }
        }
        ScenesCommand::Init {
            scene,
            obj,
            id,
            force,
        } => {
            let (proposal, s) =
                rpf_scenes::init::init(&scene, obj.as_deref(), id.as_deref(), force)
                    .with_context(|| format!("initialising scene {}", scene.display()))?;
            for n in &proposal.notes {
                println!("guess:        {n}");
            }
            println!(
                "wrote:        {}",
                scene.join(rpf_scenes::format::SIDECAR).display()
            );
            let d = rpf_scenes::diagnose(&s, 1.0);
            let floor = d.floor_m2.map_or("no floor surface".to_string(), |f| {
                format!("floor {f:.1} m^2")
            });
            println!(
                "loads:        {} objects ({} removable), {floor}, navigable {:.1} m^2",
                s.objects.len(),
                s.objects.iter().filter(|o| o.removable).count(),
                d.navigable_m2
            );
            for w in &d.warnings {
                println!("warning:      {w}");
            }
        }
        ScenesCommand::Flatten { scene, out, id } => {
            if out.exists() {
                bail!(
                    "{} exists: the flat copy goes to a new directory",
                    out.display()
                );
            }
            let files = rpf_scenes::SceneFiles::read_dir(&scene)
                .with_context(|| format!("reading scene {}", scene.display()))?;
            let flat = house::flat_copy(&files, id.as_deref())
                .with_context(|| format!("flattening scene {}", scene.display()))?;
            let replaced = files.files.len() - flat.files.len();
            if !flat
                .write_new_to(&out)
                .with_context(|| format!("writing {}", out.display()))?
            {
                bail!(
                    "{} appeared while the copy was written: left as it is",
                    out.display()
                );
            }
            let s = load_scene(&out).with_context(|| format!("loading {}", out.display()))?;
            println!(
                "{}: {} texture images replaced by their mean colours, content hash {}",
                s.meta.id, replaced, s.content_hash
            );
        }
        ScenesCommand::Furniture {
            catalog,
            models,
            skipped,
        } => {
            let c = house::Catalog::open(&catalog)
                .with_context(|| format!("reading furniture catalog {}", catalog.display()))?;
            println!("catalog:      {}", c.root().display());
            println!("content hash: {}", c.hash());
            println!(
                "models:       {} usable, {} entries left out",
                c.models().len(),
                c.skipped.len()
            );
            for (kind, n) in c.counts() {
                println!("  {kind:<13} {n}");
            }
            let mut licences: Vec<(&str, &str)> = c
                .models()
                .iter()
                .map(|m| (m.library.as_str(), m.licence.as_str()))
                .collect();
            licences.dedup();
            for (lib, licence) in licences {
                println!("licence of {lib}: {licence}");
            }
            if models {
                for m in c.models() {
                    println!(
                        "{:<13} {:<32} {:>5} triangles  {}  by {}",
                        m.kind,
                        m.name,
                        m.triangle_count(),
                        m.library,
                        m.creator
                    );
                }
            }
            if skipped {
                for (what, why) in &c.skipped {
                    println!("left out: {what}: {why}");
                }
            }
        }
        ScenesCommand::Hash { scene } => {
            let h = rpf_scenes::content_hash(&scene)
                .with_context(|| format!("hashing scene {}", scene.display()))?;
            println!("{h}");
        }
        ScenesCommand::Map {
            scene,
            out,
            variant,
            px,
        } => {
            let s =
                load_scene(&scene).with_context(|| format!("loading scene {}", scene.display()))?;
            let g = NavGrid::build(&s, &s.variant(variant), &NavConfig::default());
            g.map_image(px)
                .save(&out)
                .with_context(|| format!("writing {}", out.display()))?;
            println!("{}", out.display());
        }
        ScenesCommand::Episode(a) => crate::episode_cmd::run(a)?,
        ScenesCommand::Render {
            scene,
            pose,
            out,
            depth,
            width,
            height,
            fov,
            tilt,
            eye_height,
            variant,
        } => {
            let s =
                load_scene(&scene).with_context(|| format!("loading scene {}", scene.display()))?;
            let camera = Camera {
                width,
                height,
                hfov_deg: fov,
                tilt_deg: tilt,
                eye_height,
                ..Camera::default()
            };
            let renderer = Renderer::new(&s, &s.variant(variant));
            let mut frame = Frame::for_camera(&camera);
            renderer.render(&pose, &camera, &mut frame);
            frame
                .save_png(&out)
                .with_context(|| format!("writing {}", out.display()))?;
            if let Some(d) = depth {
                frame
                    .depth_image()
                    .save(&d)
                    .with_context(|| format!("writing {}", d.display()))?;
            }
            println!("{}", out.display());
        }
    }
    Ok(())
}
