//! Which episodes a dataset holds: the reference's generator protocol (docs/reference.md §2), seeded.
//!
//! A dataset of C contexts × P episodes draws, per context, a task id (which fixes the context) and
//! an initial-state seed; its validation split revisits the first min(20, C) contexts with fresh
//! initial-state seeds, max(P / 2, 1) episodes each. Pretraining uses the run seed; finetuning
//! dataset i uses seed 10⁶ + i (one context, or Meta-World's 20 task seeds of one episode).

use crate::atomic_file::hex;
use crate::config::DataConfig;
use crate::seeded::SplitMix64;
use serde::Serialize;
use sha2::{Digest, Sha256};

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlannedEpisode {
    pub context_id: u64,
    pub context: Vec<f64>,
    pub seed: u64,
}

#[derive(Clone, Debug, Serialize)]
pub struct DatasetPlan {
    /// Also the dataset's directory name: `pretrain`, `pretrain-eval`, `finetune-0`, ….
    pub name: String,
    pub episodes: Vec<PlannedEpisode>,
}

impl DatasetPlan {
    pub fn hash(&self) -> String {
        hex(&Sha256::digest(
            serde_json::to_vec(self).expect("plans serialize"),
        ))
    }
}

/// The finetuning dataset seed of index `i`, as the reference's 10⁶ + i.
pub fn finetune_seed(i: usize) -> u64 {
    1_000_000 + i as u64
}

/// A 31-bit draw, as the reference's `rng.integers(2**31 - 1)`.
fn draw(rng: &mut SplitMix64) -> u64 {
    rng.next_u64() >> 33
}

/// The training split and its validation split for `contexts` × `per_context` episodes.
pub fn split(
    name: &str,
    seed: u64,
    contexts: usize,
    per_context: usize,
    eval_contexts: usize,
    context_of: &dyn Fn(u64) -> Vec<f64>,
) -> (DatasetPlan, DatasetPlan) {
    let mut rng = SplitMix64::new(seed);
    let episodes = |task_id: u64, init_seed: u64, count: usize| {
        let mut seeds = SplitMix64::new(init_seed);
        (0..count)
            .map(|_| PlannedEpisode {
                context_id: task_id,
                context: context_of(task_id),
                seed: draw(&mut seeds),
            })
            .collect::<Vec<_>>()
    };
    let mut train = Vec::new();
    let mut task_ids = Vec::new();
    for _ in 0..contexts {
        let task_id = draw(&mut rng);
        let init_seed = draw(&mut rng);
        train.extend(episodes(task_id, init_seed, per_context));
        task_ids.push(task_id);
    }
    let mut eval = Vec::new();
    for &task_id in task_ids.iter().take(eval_contexts) {
        eval.extend(episodes(task_id, draw(&mut rng), (per_context / 2).max(1)));
    }
    (
        DatasetPlan {
            name: name.to_string(),
            episodes: train,
        },
        DatasetPlan {
            name: format!("{name}-eval"),
            episodes: eval,
        },
    )
}

/// Every dataset a run needs: pretraining and each finetuning seed, with their validation splits.
/// `context_of` gives pretraining contexts, `finetune_context_of` finetuning ones.
pub fn plans(
    data: &DataConfig,
    seed: u64,
    context_of: &dyn Fn(u64) -> Vec<f64>,
    finetune_context_of: &dyn Fn(u64) -> Vec<f64>,
) -> Vec<DatasetPlan> {
    let contexts = data.pretrain_episodes / data.episodes_per_context;
    let (train, eval) = split(
        "pretrain",
        seed,
        contexts,
        data.episodes_per_context,
        data.eval_contexts,
        context_of,
    );
    let mut out = vec![train, eval];
    for i in 0..data.finetune_seeds {
        let (train, eval) = split(
            &format!("finetune-{i}"),
            finetune_seed(i),
            data.finetune_contexts,
            data.finetune_episodes / data.finetune_contexts,
            data.finetune_contexts,
            finetune_context_of,
        );
        out.extend([train, eval]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn context(task_id: u64) -> Vec<f64> {
        vec![task_id as f64]
    }

    #[test]
    fn splits_follow_the_reference_protocol() {
        let (train, eval) = split("pretrain", 0, 30, 2, 20, &context);
        assert_eq!(train.episodes.len(), 60);
        // 20 of the 30 contexts, max(2 / 2, 1) = 1 episode each, with fresh initial states.
        assert_eq!(eval.episodes.len(), 20);
        assert_eq!(eval.episodes[0].context_id, train.episodes[0].context_id);
        assert_ne!(eval.episodes[0].seed, train.episodes[0].seed);
        assert_eq!(train.episodes[0].context_id, train.episodes[1].context_id);
        assert_ne!(train.episodes[0].seed, train.episodes[1].seed);
        let (again, _) = split("pretrain", 0, 30, 2, 20, &context);
        assert_eq!(again.hash(), train.hash());
        let (finetune, finetune_eval) = split("finetune-0", finetune_seed(0), 1, 10, 1, &context);
        assert_eq!(
            (finetune.episodes.len(), finetune_eval.episodes.len()),
            (10, 5)
        );
    }
}
