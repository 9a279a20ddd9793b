//! `rpf model ...`: saved model directories (`MODEL_DIR/model.json` +
//! `weights.bpk`).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use rpf_model::RpfModel;
use rpf_model::burn::tensor::Device;

/// Saved models: inspect, average.
#[derive(Debug, Args)]
pub struct ModelArgs {
    #[command(subcommand)]
    command: ModelCommand,
}

#[derive(Debug, Subcommand)]
enum ModelCommand {
    /// Print a saved model's card: variant, widths, options, hashes.
    Info {
        /// Saved model directory.
        dir: PathBuf,
    },
    /// The weighted mean of saved models' weights, saved as a new model
    /// (for example the rounds of one DAgger phase). The models must share
    /// their config, the seed of the initial weights aside.
    Average {
        /// Saved model directories, in order (at least two).
        #[arg(long = "model", value_name = "MODEL_DIR", required = true)]
        models: Vec<PathBuf>,
        /// Weight of each model, in the order of --model (default: equal).
        #[arg(long = "weight", value_name = "W")]
        weights: Vec<f64>,
        /// Directory of the averaged model (must not hold a model yet).
        #[arg(long)]
        out: PathBuf,
    },
}

#[allow(clippy::print_stdout)]
pub fn run(args: ModelArgs) -> Result<()> {
    match args.command {
        ModelCommand::Info { dir } => {
            let card = RpfModel::read_card(&dir)
                .with_context(|| format!("reading the model in {}", dir.display()))?;
            println!("{}", serde_json::to_string_pretty(&card)?);
            Ok(())
        }
        ModelCommand::Average {
            models,
            weights,
            out,
        } => average(&models, &weights, &out),
    }
}

#[allow(clippy::print_stdout)]
fn average(dirs: &[PathBuf], weights: &[f64], out: &std::path::Path) -> Result<()> {
    if dirs.len() < 2 {
        bail!("rpf model average needs at least two --model directories");
    }
    let weights = if weights.is_empty() {
        vec![1.0; dirs.len()]
    } else if weights.len() == dirs.len() {
        weights.to_vec()
    } else {
        bail!(
            "{} --weight values for {} --model directories: give one per model or none",
            weights.len(),
            dirs.len()
        );
    };
    if out.join(rpf_model::CARD_FILE).exists() {
        bail!(
            "{} already holds a model: choose another --out",
            out.display()
        );
    }
    let device = Device::flex();
    let models: Vec<RpfModel> = dirs
        .iter()
        .map(|d| {
            RpfModel::load(d, &device)
                .with_context(|| format!("loading the model in {}", d.display()))
        })
        .collect::<Result<_>>()?;
    let pairs: Vec<(&RpfModel, f64)> = models.iter().zip(weights.iter().copied()).collect();
    let mean = RpfModel::average(&pairs).with_context(|| {
        let names: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
        format!("averaging {}", names.join(", "))
    })?;
    let card = mean
        .save(out)
        .with_context(|| format!("saving the averaged model into {}", out.display()))?;
    for (d, w) in dirs.iter().zip(&weights) {
        println!("  {w} x {}", d.display());
    }
    println!(
        "averaged model in {} (weights {})",
        out.display(),
        card.weights_blake3
    );
    Ok(())
}
