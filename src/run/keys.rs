//! Seeds and keys: the per-step seed of every sampling stream, and the keys that name a sweep's
//! shared datasets and encoders by everything that determines them.

use super::*;

/// A seed for `stream` at `step`, a pure function of both: resumed stages see the same batches.
pub fn step_seed(base: u64, stream: u64, step: u64) -> u64 {
    let mut rng = SplitMix64::new(base ^ stream.wrapping_mul(0xD6E8_FEB8_6659_FD93));
    rng.next_u64() ^ step.wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

/// The seed of a pretraining stage's training batch at `step`: the stage's stream, doubled so
/// that its validation batches (`validation_batch_seed`) draw from a stream of their own.
pub fn training_batch_seed(seed: u64, stream: u64, step: u64) -> u64 {
    step_seed(seed, 2 * stream, step)
}

/// The seed of a pretraining stage's validation batch at `step`.
pub fn validation_batch_seed(seed: u64, stream: u64, step: u64) -> u64 {
    step_seed(seed, 2 * stream + 1, step)
}

/// The env's identity in the keys of shared stages: its config, and how it renders (frames drawn
/// another way are other data; `RenderConfig::key` keeps the names datasets already have).
/// The pretraining data and encoders leave out `env.finetune_task`: which task a run finetunes on
/// does not change them (their plans carry every episode's context), so the five evaluation tasks
/// of a Meta-World split share one encoder per objective.
fn env_key(config: &Config, pretraining: bool) -> Result<String> {
    let mut env = config.env.clone();
    if pretraining {
        env.finetune_task = 0;
    }
    Ok(serde_json::to_string(&env)? + &config.render.key())
}

/// A sweep's shared dataset directory: its plan's name and a digest of the env and the plan.
pub fn shared_dataset(config: &Config, plan: &DatasetPlan) -> Result<String> {
    let env = env_key(config, plan.name.starts_with("pretrain"))?;
    Ok(format!(
        "{}-{}",
        plan.name,
        short_key(&[&env, &plan.hash()])
    ))
}

/// The key of a sweep's shared pretraining stages: a stage's result depends on the env, its two
/// datasets (by directory name), the schedule, the batch, the crop and the seed (the objective
/// and n-step name its directory).
pub fn shared_pretrain_key(
    config: &Config,
    pretrain_set: Option<&std::ffi::OsStr>,
    eval_set: Option<&std::ffi::OsStr>,
) -> Result<String> {
    let pretrain = config
        .pretrain
        .as_ref()
        .map(|p| (p.steps, p.lr, p.batch_size, &p.batch_overrides, p.crop));
    let data = config.data.as_ref();
    let parts = [
        env_key(config, true)?,
        format!("{pretrain_set:?}"),
        format!("{eval_set:?}"),
        format!(
            "{pretrain:?} {} {}",
            config.seed,
            data.is_some_and(|d| d.success_only)
        ),
        // Absent, the key is the one runs had before the cap existed.
        data.and_then(|d| d.max_episodes)
            .map_or(String::new(), |n| format!("max_episodes {n}")),
        // An imported store's datasets are named alike whatever the store; absent, as before.
        data.and_then(|d| d.import.as_ref())
            .map_or(String::new(), |p| format!("import {}", p.display())),
        // Encoders taken from checkpoints are those checkpoints; absent, as before.
        config
            .pretrain
            .as_ref()
            .filter(|p| !p.from_checkpoint.is_empty())
            .map_or(String::new(), |p| format!("from {:?}", p.from_checkpoint)),
    ];
    Ok(short_key(
        &parts.iter().map(String::as_str).collect::<Vec<_>>(),
    ))
}

/// A short hex digest of `parts`, naming a shared stage.
pub(super) fn short_key(parts: &[&str]) -> String {
    crate::atomic_file::sha256_hex(parts.join("\n").as_bytes())[..12].to_string()
}

/// The sampling stream of a pretraining stage: fixed by its objective and horizon, not by its
/// place in the config, so a stage trained alone (a sweep's run) equals the same stage trained
/// beside others.
pub fn pretrain_stream(key: &ShapeKey) -> u64 {
    objective_stream(&key.objective, key.nstep)
}

/// [`pretrain_stream`] from the objective's name and horizon.
pub fn objective_stream(objective: &str, nstep: u32) -> u64 {
    stream_of(objective) ^ u64::from(nstep) << 56
}

/// A sampling stream named by `name`, the same wherever the stage sits in a config.
pub(super) fn stream_of(name: &str) -> u64 {
    let digest = crate::atomic_file::sha256_hex(name.as_bytes());
    u64::from_str_radix(&digest[..16], 16).expect("hex digits")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::DatasetPlan;

    #[test]
    fn the_evaluation_tasks_of_a_split_share_pretraining_and_not_finetuning() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/metaworld_ml45.yaml");
        let task = |t: u32| {
            let set = format!("env.finetune_task={t}").parse().unwrap();
            Config::load_with(&path, &[set]).unwrap()
        };
        let (first, last) = (task(0), task(4));
        let plan = |name: &str| DatasetPlan {
            name: name.into(),
            episodes: Vec::new(),
        };
        let name = |config: &Config, set: &str| shared_dataset(config, &plan(set)).unwrap();
        for set in ["pretrain", "pretrain-eval"] {
            assert_eq!(name(&first, set), name(&last, set), "{set}");
        }
        assert_ne!(name(&first, "finetune-0"), name(&last, "finetune-0"));
        let key = |config: &Config| {
            let set = std::ffi::OsString::from(name(config, "pretrain"));
            shared_pretrain_key(config, Some(&set), None).unwrap()
        };
        assert_eq!(key(&first), key(&last));
        let relay = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/kitchen_relay.yaml");
        let imported = |store: &str| {
            let set = format!("data.import={store}").parse().unwrap();
            let config = Config::load_with(&relay, &[set]).unwrap();
            shared_pretrain_key(&config, None, None).unwrap()
        };
        assert_ne!(
            imported("a"),
            imported("b"),
            "another import, another encoder"
        );
    }
}
