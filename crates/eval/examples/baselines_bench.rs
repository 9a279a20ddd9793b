//! Time the classical baselines on generated test houses and print their
//! success rates and milliseconds per step.
//!
//! ```text
//! cargo run --release -p rpf-eval --example baselines_bench -- [episodes] [houses]
//! ```

#![allow(clippy::print_stdout)]

use rpf_eval::testing::Bed;
use rpf_eval::{ReconstructPolicy, ServoingPolicy};
use rpf_scenes::{Split, format, house};
use rpf_sim::episode::{EpisodeConfig, Task};
use rpf_sim::policy::Policy;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let episodes: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(10);
    let houses: u32 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(1);
    let servo = ServoingPolicy::default();
    let recon = ReconstructPolicy::default();
    println!("policy       task    noise  success  begin ms/ep  act ms/step");
    for task in [Task::Follow, Task::Home] {
        for noise in [0.0, 0.2] {
            for policy in [&servo as &dyn Policy, &recon] {
                let (mut n, mut ok, mut begin, mut act, mut steps) = (0, 0, 0.0, 0.0, 0);
                for h in 0..houses {
                    let scene = format::load_from(&house::generate_house(Split::Test, h)?)?;
                    let bed = Bed::new(scene, 0.5, 0.5);
                    let config = EpisodeConfig {
                        noise,
                        ..EpisodeConfig::base(task)
                    };
                    for ep in bed.sample(config, 0..episodes)? {
                        if !policy.supports(&ep) {
                            continue;
                        }
                        let run = bed.run(policy, &ep)?;
                        n += 1;
                        ok += usize::from(run.metrics.success);
                        begin += run.begin_s;
                        act += run.act_s;
                        steps += ep.t as usize;
                    }
                }
                if n == 0 {
                    continue;
                }
                println!(
                    "{:<12} {:<7} {:<6.1} {:>3}/{:<3}  {:>11.1}  {:>11.2}",
                    policy.name(),
                    task.as_str(),
                    noise,
                    ok,
                    n,
                    1e3 * begin / n as f64,
                    1e3 * act / steps as f64
                );
            }
        }
    }
    Ok(())
}
