//! Training throughput of the RPF network on the flex backend.
//!
//! ```text
//! cargo run -p rpf-model --release --example bench_model -- [default|paper|all] [episodes] [iterations]
//! ```
//!
//! Prints `model <widths>: N episodes/s` for each preset and where the step
//! time goes. `rpf bench model` calls the same library function.

#![allow(clippy::print_stdout)]

use rpf_model::burn::tensor::Device;
use rpf_model::{BenchOptions, ModelConfig, bench_training};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let which = args.first().map(String::as_str).unwrap_or("all");
    let mut options = BenchOptions::default();
    if let Some(e) = args.get(1) {
        options.episodes = e.parse()?;
    }
    if let Some(i) = args.get(2) {
        options.iterations = i.parse()?;
    }
    let presets: Vec<ModelConfig> = match which {
        "default" => vec![ModelConfig::default()],
        "paper" => vec![ModelConfig::paper()],
        "all" => vec![ModelConfig::default(), ModelConfig::paper()],
        other => return Err(format!("unknown preset {other:?} (default, paper, all)").into()),
    };
    let device = Device::flex().autodiff();
    for config in presets {
        let report = bench_training(&config, &options, &device)?;
        println!("{report}");
        println!("{}", report.breakdown());
    }
    Ok(())
}
