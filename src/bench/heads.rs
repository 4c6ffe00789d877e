//! `idx bench heads`: finetuning plus evaluating S BC heads on one frozen encoder, as one vmapped
//! learner and one rollout loop over S × K environments, against S heads one after another.

use super::median;
use crate::artifacts::ShapeKey;
use crate::config::Objective;
use crate::data::HostBatch;
use crate::data::Recording;
use crate::envs::VecEnv;
use crate::run::{evaluate, feature_rows, step_seed, Policy, PolicyInput, Rows};
use crate::runtime::{Client, Device};
use crate::seeded::SplitMix64;
use crate::train::{Inference, Learner, Schedule};
use anyhow::{Context, Result};
use std::path::Path;
use std::time::Instant;

pub struct HeadsBench<'a> {
    pub config: &'a Path,
    pub heads: usize,
    /// Finetuning steps per head.
    pub steps: u64,
    /// Evaluation episodes per head (a multiple of eval.num_envs).
    pub episodes: usize,
    /// Alternating (batched, one after another) pairs.
    pub pairs: usize,
}

/// Each head trains on its own demonstrations: the config's expert on `per_head` seeded episodes,
/// encoded once by the frozen encoder (randomly initialized: speed does not depend on training).
/// Long so that the two sides of the comparison, closures over one setup, read side by side.
pub fn heads(bench: &HeadsBench, artifacts_dir: &Path, device: Device) -> Result<()> {
    let (config, artifacts) = crate::config::Config::open(bench.config, &[], artifacts_dir)?;
    let setup = crate::envs::setup(&config.env, (&config.render).into())?;
    let client = Client::open(device)?;
    let k = config.eval.num_envs as usize;
    anyhow::ensure!(
        bench.episodes.is_multiple_of(k) && bench.episodes > 0,
        "--episodes must be a multiple of eval.num_envs ({k})"
    );
    let single_key = config
        .shape_keys()
        .into_iter()
        .find(|key| key.objective == "finetune_bc" && key.heads == 1)
        .with_context(|| format!("{} finetunes no encoder", config.path.display()))?;
    let batched_key = ShapeKey {
        heads: bench.heads as u32,
        ..single_key.clone()
    };
    let single = artifacts.shape_set(&single_key)?;
    let batched = artifacts.shape_set(&batched_key).with_context(|| {
        format!(
            "add {} to finetune.head_batches of {} and run `make export`",
            bench.heads,
            config.path.display()
        )
    })?;
    let encoder_set = artifacts.shape_set(&config.pretrain_key(Objective::Id)?)?;
    let schedule = Schedule {
        lr: 1e-3,
        total_steps: bench.steps,
    };
    let encoder = Learner::new(&artifacts, &client, encoder_set, 0, schedule)?;
    let encode = Inference::new(&artifacts, &client, encoder_set, "encode")?;

    let threads = crate::envs::default_threads();
    let few = VecEnv::new(setup.factory.clone(), k, threads)?;
    let many = VecEnv::new(setup.factory.clone(), k * bench.heads, threads)?;
    let recording = Recording {
        steps: setup.max_steps,
        image_size: config.env.image_size as usize,
        action_dim: config.env.action_dim as usize,
        target_key: setup.target_key,
        stop_on_success: setup.stop_on_success,
    };
    let demos: Vec<(u64, Vec<f64>)> = (0..k as u64)
        .map(|s| (s, (setup.finetune_context_of)(s)))
        .collect();
    let episodes = crate::data::collect_expert(&few, &demos, recording)?;
    let rows: Rows = feature_rows(&episodes, &encode, encoder.params())?;
    let seeds: Vec<u64> = (0..bench.heads as u64).map(|h| 1_000 + h).collect();
    // Head h's evaluation episodes; the batched loop lays them out head-major per group of K.
    let starts_of = |h: usize| -> Vec<(u64, Vec<f64>)> {
        (0..bench.episodes)
            .map(|e| {
                (
                    (h * bench.episodes + e) as u64,
                    demos[e % demos.len()].1.clone(),
                )
            })
            .collect()
    };
    let sample = |head: usize, step: u64| {
        let mut rng = SplitMix64::new(step_seed(seeds[head], 0, step));
        rows.sample(&single.batch, &mut rng)
    };
    let act_single = Inference::new(&artifacts, &client, single, "act")?;
    let act_batched = Inference::new(&artifacts, &client, batched, "act")?;
    let stacked = batched.stacked_batch()?;

    // Each side returns (successes, seconds spent finetuning).
    let one_after_another = || -> Result<(usize, f64)> {
        let mut successes = 0;
        let mut training = 0.0;
        for (head, &seed) in seeds.iter().enumerate() {
            let start = Instant::now();
            let mut learner = Learner::new(&artifacts, &client, single, seed, schedule)?;
            for step in 1..=bench.steps {
                learner.step(&sample(head, step)?.upload(&client)?)?;
            }
            training += start.elapsed().as_secs_f64();
            let policy = Policy {
                input: PolicyInput::Encoded(&encode, encoder.params()),
                act: &act_single,
                params: learner.params(),
            };
            let rollouts = evaluate(&policy, &few, &starts_of(head), setup.max_steps)?;
            successes += rollouts.iter().filter(|r| r.success).count();
        }
        Ok((successes, training))
    };
    let batched_run = || -> Result<(usize, f64)> {
        let start = Instant::now();
        let mut learner = Learner::with_seeds(&artifacts, &client, batched, &seeds, schedule)?;
        for step in 1..=bench.steps {
            let parts = (0..bench.heads)
                .map(|h| sample(h, step))
                .collect::<Result<Vec<_>>>()?;
            learner.step(&HostBatch::stack(&parts, &stacked)?.upload(&client)?)?;
        }
        let training = start.elapsed().as_secs_f64();
        let policy = Policy {
            input: PolicyInput::Encoded(&encode, encoder.params()),
            act: &act_batched,
            params: learner.params(),
        };
        let per_head: Vec<Vec<(u64, Vec<f64>)>> = (0..bench.heads).map(starts_of).collect();
        let mut starts = Vec::new();
        for group in 0..bench.episodes / k {
            for head_starts in &per_head {
                starts.extend_from_slice(&head_starts[group * k..(group + 1) * k]);
            }
        }
        let rollouts = evaluate(&policy, &many, &starts, setup.max_steps)?;
        Ok((rollouts.iter().filter(|r| r.success).count(), training))
    };

    // Compile every graph once before timing (compiled executables are cached per shape set).
    Learner::new(&artifacts, &client, single, 0, schedule)?;
    Learner::with_seeds(&artifacts, &client, batched, &seeds, schedule)?;
    let mut times = [Vec::new(), Vec::new()];
    let mut training = [Vec::new(), Vec::new()];
    let mut ratios = Vec::new();
    for pair in 1..=bench.pairs {
        for (side, run) in [
            &batched_run as &dyn Fn() -> Result<(usize, f64)>,
            &one_after_another,
        ]
        .into_iter()
        .enumerate()
        {
            let start = Instant::now();
            let (successes, train_seconds) = run()?;
            times[side].push(start.elapsed().as_secs_f64());
            training[side].push(train_seconds);
            println!(
                "pair {pair} {}: {:.2} s ({train_seconds:.2} s finetuning), {successes} successes",
                ["batched", "one after another"][side],
                times[side][pair - 1]
            );
        }
        ratios.push(times[1][pair - 1] / times[0][pair - 1]);
    }
    println!(
        "median over {} pairs, {} heads ({} steps at batch {}, {} episodes each on {} envs per \
         head): batched {:.2} s ({:.2} s finetuning), one after another {:.2} s ({:.2} s \
         finetuning); finetuning alone {:.2}x",
        bench.pairs,
        bench.heads,
        bench.steps,
        single_key.batch,
        bench.episodes,
        k,
        median(&times[0]),
        median(&training[0]),
        median(&times[1]),
        median(&training[1]),
        median(&training[1]) / median(&training[0])
    );
    println!("ratio {:.3}", median(&ratios));
    Ok(())
}
