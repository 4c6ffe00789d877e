//! The commands behind the CLI, callable (and testable) without it.

use crate::artifacts::Artifacts;
use crate::config::{Config, Objective};
use crate::runtime::{Client, Device};
use crate::train::{synthetic_batch, Learner, Schedule};
use anyhow::{Context, Result};
use std::path::Path;

/// Loads a config and its artifacts, checking that every graph it needs was exported, before any
/// other work starts.
pub fn open(config: &Path, artifacts_dir: &Path) -> Result<(Config, Artifacts)> {
    let config = Config::load(config)?;
    let artifacts = Artifacts::open(artifacts_dir)?;
    for key in config.shape_keys() {
        artifacts.shape_set(&key).with_context(|| {
            format!(
                "{} needs a graph that is not exported",
                config.path.display()
            )
        })?;
    }
    Ok((config, artifacts))
}

pub fn check(config: &Path, artifacts_dir: &Path, device: Device) -> Result<()> {
    let (config, artifacts) = open(config, artifacts_dir)?;
    let client = Client::open(device)?;
    for key in config.shape_keys() {
        let set = artifacts.shape_set(&key)?;
        for graph in set.graphs.keys() {
            artifacts.compile(&client, set, graph)?;
        }
        println!("ok  {}  ({} parameters)", key.key(), set.total_params());
    }
    Ok(())
}

pub fn train_synthetic(
    config: &Path,
    artifacts_dir: &Path,
    device: Device,
    objective: Objective,
    steps: Option<u64>,
) -> Result<()> {
    let (config, artifacts) = open(config, artifacts_dir)?;
    let pretrain = config
        .pretrain
        .as_ref()
        .context("the config has no pretrain section")?;
    let steps = steps.unwrap_or(pretrain.steps);
    let set = artifacts.shape_set(&config.pretrain_key(objective)?)?;
    let client = Client::open(device)?;
    let schedule = Schedule {
        lr: pretrain.lr,
        total_steps: steps,
    };
    let mut learner = Learner::new(&artifacts, &client, set, config.seed, schedule)?;
    println!(
        "{}: {} parameters, {} steps on synthetic data",
        set.shape.key(),
        set.total_params(),
        steps
    );
    let report_every = (steps / 10).max(1);
    let start = std::time::Instant::now();
    for step in 1..=steps {
        let batch = synthetic_batch(
            &set.batch,
            config.seed.wrapping_mul(1_000_003).wrapping_add(step),
        )?;
        let metrics = learner.step(&batch.upload(&client)?)?;
        if step == 1 || step % report_every == 0 {
            let named: Vec<String> = metrics
                .names
                .iter()
                .zip(&metrics.values)
                .map(|(n, v)| format!("{n} {v:.4}"))
                .collect();
            let rate = step as f64 / start.elapsed().as_secs_f64();
            println!("step {step:>6}  {}  ({rate:.1} steps/s)", named.join("  "));
        }
    }
    Ok(())
}
