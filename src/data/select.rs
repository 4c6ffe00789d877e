//! Datasets selected from an imported store (the relay kitchen data) by the reference's protocol
//! (docs/reference.md §1.3): pretraining draws `data.pretrain_episodes` episodes of the contexts that
//! are not evaluation orderings (all of them in distribution) with the run seed; finetuning set i
//! draws `data.finetune_episodes` of the split's ordering with seed 10⁶ + i. Each validation split
//! is the rest, in index order, at most 50 episodes. The draws use idx's seeded generator, not
//! NumPy's, so the episode ids differ from the reference's.

use super::{finetune_seed, DatasetInfo, Index, Store};
use crate::atomic_file::sha256_hex;
use crate::config::DataConfig;
use crate::seeded::SplitMix64;
use anyhow::{ensure, Result};
use std::path::Path;

/// The reference's `eval_eps` for the kitchen.
const EVAL_EPISODES: usize = 50;

/// A dataset to build: its name (`pretrain`, `finetune-0-eval`, …) and the import's episodes.
pub struct Selection {
    pub name: String,
    pub positions: Vec<usize>,
}

/// `count` positions of `pool` drawn without replacement, then the rest in order, capped; the rest
/// must not be empty unless the validation split comes from elsewhere (`rest_needed` false).
fn draw(
    name: &str,
    pool: &[usize],
    count: usize,
    seed: u64,
    rest_needed: bool,
) -> Result<[Selection; 2]> {
    ensure!(
        pool.len() >= count && (pool.len() > count || !rest_needed),
        "{name}: the imported data has {} episodes of these contexts, but {count} are asked for \
         and the validation split needs at least one more",
        pool.len()
    );
    let mut order = pool.to_vec();
    let mut rng = SplitMix64::new(seed);
    for i in 0..count {
        let j = i + rng.below((order.len() - i) as u64) as usize;
        order.swap(i, j);
    }
    let train = order[..count].to_vec();
    let rest: Vec<usize> = pool
        .iter()
        .copied()
        .filter(|p| !train.contains(p))
        .take(EVAL_EPISODES)
        .collect();
    Ok([
        Selection {
            name: name.to_string(),
            positions: train,
        },
        Selection {
            name: format!("{name}-eval"),
            positions: rest,
        },
    ])
}

/// Every dataset a run needs, from `index`'s episodes. `validation` lists positions the dataset
/// itself sets aside for validation (a robomimic file's `mask/valid`): they are then each
/// finetuning set's validation split, and neither pretrained nor finetuned on.
pub fn relay_selections(
    index: &Index,
    data: &DataConfig,
    seed: u64,
    finetune_context: &[f64],
    held_out: &[Vec<f64>],
    validation: &[usize],
) -> Result<Vec<Selection>> {
    let positions = |keep: &dyn Fn(&[f64]) -> bool| -> Vec<usize> {
        (0..index.episodes.len())
            .filter(|&p| keep(&index.episodes[p].context) && !validation.contains(&p))
            .collect()
    };
    let pretrain = positions(&|c| !held_out.iter().any(|h| h.as_slice() == c));
    let finetune = positions(&|c| c == finetune_context);
    let mut out = Vec::new();
    out.extend(draw(
        "pretrain",
        &pretrain,
        data.pretrain_episodes,
        seed,
        true,
    )?);
    for i in 0..data.finetune_seeds {
        let name = format!("finetune-{i}");
        let own_validation = validation.is_empty();
        let [train, mut rest] = draw(
            &name,
            &finetune,
            data.finetune_episodes,
            finetune_seed(i),
            own_validation,
        )?;
        if !own_validation {
            rest.positions = validation.iter().copied().take(EVAL_EPISODES).collect();
        }
        out.extend([train, rest]);
    }
    Ok(out)
}

/// Builds (or finds finished) the dataset `selection` of `source` in `dir`, linking its files.
pub fn materialize(
    source: &Store,
    index: &Index,
    selection: &Selection,
    dir: &Path,
) -> Result<Index> {
    let ids: Vec<String> = selection
        .positions
        .iter()
        .map(|&p| index.episodes[p].context_id.to_string())
        .collect();
    let info = DatasetInfo {
        episodes: selection.positions.len(),
        plan_hash: sha256_hex(format!("{} {}", index.info.plan_hash, ids.join(",")).as_bytes()),
        ..source.info.clone()
    };
    let store = Store::create(dir, info)?;
    if let Ok((_, done)) = Store::open(dir) {
        if done.info == store.info {
            return Ok(done);
        }
    }
    let written = store.written()?;
    for (id, &p) in selection.positions.iter().enumerate() {
        if !written.contains(&id) {
            store.link(id, source, &index.episodes[p])?;
        }
    }
    store.finish()
}
