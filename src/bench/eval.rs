//! `idx bench eval`: batched policy inference in rollouts against one call per environment.

use super::median;
use crate::config::Objective;
use crate::runtime::{Client, Device};
use crate::train::{Learner, Schedule};
use anyhow::Result;
use std::path::Path;
use std::time::Instant;

/// `idx bench eval`: rollout throughput with one batched `encode` + `act` call per step for all K
/// environments, against one call per environment per step (graphs exported at batch 1), on the same
/// K lockstep environments, alternating A, B, from the same seeded starts on the finetuning
/// contexts. The policy is freshly initialized (speed does not depend on training; it rarely ends
/// an episode early, and both sides roll out the same episodes).
pub fn eval(
    config: &Path,
    single_config: &Path,
    overrides: &[crate::config::Override],
    artifacts_dir: &Path,
    device: Device,
    pairs: usize,
    groups: usize,
) -> Result<()> {
    use crate::run::{evaluate, Policy, PolicyInput};
    use crate::train::Inference;
    let (config, artifacts) = crate::config::Config::open(config, overrides, artifacts_dir)?;
    let (single, _) = crate::config::Config::open(single_config, overrides, artifacts_dir)?;
    anyhow::ensure!(
        single.eval.num_envs == 1 && single.env.image_size == config.env.image_size,
        "{} must have the same shapes with eval.num_envs: 1",
        single.path.display()
    );
    let setup = crate::envs::setup(&config.env, (&config.render).into())?;
    let k = config.eval.num_envs as usize;
    let envs = crate::envs::VecEnv::new(setup.factory.clone(), k, crate::envs::default_threads())?;
    let client = Client::open(device)?;
    let schedule = Schedule {
        lr: 1e-3,
        total_steps: 1,
    };
    // (encoder, head) learners at batch K and at batch 1; only their parameters are used.
    let mut sides = Vec::new();
    for cfg in [&config, &single] {
        let encoder = artifacts.shape_set(&cfg.pretrain_key(Objective::Id)?)?;
        let head_key = cfg
            .shape_keys()
            .into_iter()
            .find(|key| key.objective == "finetune_bc")
            .ok_or_else(|| anyhow::anyhow!("{} finetunes no encoder", cfg.path.display()))?;
        let head = artifacts.shape_set(&head_key)?;
        let encoder_learner = Learner::new(&artifacts, &client, encoder, 0, schedule)?;
        let head_learner = Learner::new(&artifacts, &client, head, 0, schedule)?;
        let encode = Inference::new(&artifacts, &client, encoder, "encode")?;
        let act = Inference::new(&artifacts, &client, head, "act")?;
        sides.push((encoder_learner, head_learner, encode, act));
    }
    let starts: Vec<(u64, Vec<f64>)> = (0..groups * k)
        .map(|i| (i as u64, (setup.finetune_context_of)(i as u64)))
        .collect();
    let mut rates = [Vec::new(), Vec::new()];
    let mut ratios = Vec::new();
    for pair in 1..=pairs {
        for (side, (encoder, head, encode, act)) in sides.iter().enumerate() {
            let policy = Policy {
                input: PolicyInput::Encoded(encode, encoder.params()),
                act,
                params: head.params(),
            };
            let start = Instant::now();
            evaluate(&policy, &envs, &starts, setup.max_steps)?;
            rates[side].push(starts.len() as f64 / start.elapsed().as_secs_f64());
        }
        let (batched, single) = (rates[0][pair - 1], rates[1][pair - 1]);
        ratios.push(batched / single);
        println!(
            "pair {pair}: batched {batched:.2} episodes/s, one call per env {single:.2} episodes/s"
        );
    }
    println!(
        "median episodes/s over {pairs} pairs ({k} envs, {} episodes each): batched {:.2}, one call per env {:.2}",
        starts.len(),
        median(&rates[0]),
        median(&rates[1])
    );
    println!("ratio {:.3}", median(&ratios));
    Ok(())
}
