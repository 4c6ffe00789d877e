//! `idx bench train-step`: the same exported train step, run by jax and by Rust on identical inputs.
//!
//! Both sides execute the module `make export` wrote (jax through its serialized `Exported`, Rust
//! through PJRT), from the same init seed and on the same batch, each reading the metrics back to
//! the host every step. Runs alternate A (jax), B (Rust), A, B so that machine noise hits both; the
//! final `ratio` is the median over pairs of (Rust median / jax median) within the pair. On a GPU,
//! where jax here has no backend, Rust's steps are timed alone. Both report the achieved FLOP/s by
//! XLA's cost analysis of the step, as a share of the device's peak ([`peak`]).

use crate::config::Objective;
use crate::jax_reference::{self, JaxServer};
use crate::runtime::{Client, Device};
use crate::train::{synthetic_batch, Learner, Schedule};
use anyhow::Result;
use std::path::Path;
use std::time::Instant;

mod eval;
mod heads;
mod outputs;
mod peak;
mod render;
mod sampler;

pub use eval::eval;
pub use heads::{heads, HeadsBench};
pub use outputs::outputs;
pub use render::render;
pub use sampler::{sampler, SamplerBench};

pub fn median(values: &[f64]) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let n = sorted.len();
    if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    }
}

pub fn train_step(
    config: &Path,
    artifacts_dir: &Path,
    device: Device,
    objective: Objective,
    pairs: usize,
    steps: usize,
) -> Result<()> {
    let (config, artifacts) = crate::config::Config::open(config, &[], artifacts_dir)?;
    let set = artifacts.shape_set(&config.pretrain_key(objective)?)?;
    let schedule = Schedule {
        lr: config.pretrain.as_ref().map(|p| p.lr).unwrap_or(1e-3),
        total_steps: 100_000,
    };
    let batch = synthetic_batch(&set.batch, 1)?;
    println!(
        "bench train-step: {} ({} parameters)",
        set.shape.key(),
        set.total_params()
    );
    // jax here has only its CPU backend: on a GPU, Rust's steps are timed alone.
    let inputs = tempfile_dir()?;
    let mut jax = if device == Device::Cpu {
        jax_reference::write_batches(&inputs, std::slice::from_ref(&batch))?;
        Some(JaxServer::start(
            &artifacts.dir,
            &set.shape.key(),
            &inputs,
            config.seed,
            schedule,
        )?)
    } else {
        None
    };
    let client = Client::open(device)?;
    let mut learner = Learner::new(&artifacts, &client, set, config.seed, schedule)?;
    let device_batch = batch.upload(&client)?;
    learner.step(&device_batch)?; // warm-up, as the jax side does before it answers

    let (mut jax_all, mut rust_all, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    for pair in 1..=pairs {
        let jax_times = match jax.as_mut() {
            Some(jax) => jax.time_steps(steps)?,
            None => Vec::new(),
        };
        let rust_times = (0..steps)
            .map(|_| {
                let start = Instant::now();
                learner
                    .step(&device_batch)
                    .map(|_| start.elapsed().as_secs_f64())
            })
            .collect::<Result<Vec<f64>>>()?;
        let b = median(&rust_times);
        if jax_times.is_empty() {
            println!("pass {pair}: rust {b:.4} s/step");
        } else {
            let a = median(&jax_times);
            println!(
                "pair {pair}: jax {a:.4} s/step  rust {b:.4} s/step  rust/jax {:.3}",
                b / a
            );
            ratios.push(b / a);
        }
        jax_all.extend(jax_times);
        rust_all.extend(rust_times);
    }
    let _ = std::fs::remove_dir_all(&inputs);
    let rust = median(&rust_all);
    if !jax_all.is_empty() {
        println!(
            "median jax  {:.4} s/step over {} steps",
            median(&jax_all),
            jax_all.len()
        );
    }
    println!("median rust {rust:.4} s/step over {} steps", rust_all.len());
    print_flop_rate(&learner, &client, device, rust)?;
    if !jax_all.is_empty() {
        println!("ratio of the medians {:.3}", rust / median(&jax_all));
        // Each pair's two sides ran back to back, so their ratio cancels the machine's slow drift.
        println!("ratio {:.3}", median(&ratios));
    }
    Ok(())
}

/// The achieved rate by XLA's FLOP count of the step, and its share of the device's peak.
fn print_flop_rate(learner: &Learner, client: &Client, device: Device, seconds: f64) -> Result<()> {
    let Some(flops) = learner.step_flops()? else {
        println!("FLOP rate: the plugin gives no cost analysis");
        return Ok(());
    };
    let achieved = flops / seconds / 1e9;
    let kind = client.device_kind()?;
    let peak = match device {
        Device::Cpu => peak::this_cpu_peak(),
        _ => peak::gpu_peak(&kind),
    };
    print!(
        "FLOP rate: {:.2} GFLOP per step (XLA's cost analysis), {achieved:.1} GFLOP/s",
        flops / 1e9
    );
    match peak {
        Some(peak) => println!(
            ", {:.1} % of the device's peak {:.0} GFLOP/s ({})",
            100.0 * achieved / peak.gflops,
            peak.gflops,
            peak.basis
        ),
        None => println!("; no peak listed for {kind} (docs/benchmarks.md)"),
    }
    Ok(())
}

/// Rendering cost of the point mass: the reference's settings (shadows, reflections, MSAA; idx's
/// default) against `render.fast`, alternating A, B; then physics-only expert steps per second.
pub fn point_mass(pairs: usize, frames: usize) -> Result<()> {
    use crate::envs::{Env, PointMass, RenderSettings};
    let mut envs = [
        PointMass::new(RenderSettings::mujoco_defaults())?,
        PointMass::new(RenderSettings::fast())?,
    ];
    let mut fps = [Vec::new(), Vec::new()];
    for pair in 1..=pairs {
        for (side, env) in envs.iter_mut().enumerate() {
            env.reset(pair as u64, &[0.1, 0.1])?;
            let start = Instant::now();
            for _ in 0..frames {
                let action = env.expert_action();
                env.step(&action)?;
                env.observe()?;
            }
            fps[side].push(frames as f64 / start.elapsed().as_secs_f64());
        }
        println!(
            "pair {pair}: reference settings {:.0} fps  fast settings {:.0} fps",
            fps[0][pair - 1],
            fps[1][pair - 1]
        );
    }
    let env = &mut envs[1];
    env.reset(0, &[0.1, 0.1])?;
    let start = Instant::now();
    let physics_steps = 100_000;
    for _ in 0..physics_steps {
        let action = env.expert_action();
        env.step(&action)?;
    }
    println!(
        "physics only: {:.0} expert steps/s",
        physics_steps as f64 / start.elapsed().as_secs_f64()
    );
    let ratios: Vec<f64> = fps[1]
        .iter()
        .zip(&fps[0])
        .map(|(fast, slow)| fast / slow)
        .collect();
    println!(
        "median fps: reference settings {:.0}, fast settings {:.0}",
        median(&fps[0]),
        median(&fps[1])
    );
    println!("ratio {:.2}", median(&ratios));
    Ok(())
}

fn tempfile_dir() -> Result<std::path::PathBuf> {
    let dir = std::env::temp_dir().join(format!("idx-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}

#[cfg(test)]
mod tests {
    #[test]
    fn median_of_odd_and_even() {
        assert_eq!(super::median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(super::median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
