//! Which episodes each stage reads: imported kitchen data by the reference's protocol, seeded
//! episode caps, the stores behind a dataset, and the evaluation starts of each head.

use super::*;

/// The run's datasets drawn from an imported kitchen store (`data.import`) by the reference's
/// protocol: finetuning on split `env.finetune_task`'s ordering, pretraining on the other
/// contexts (all of them with `env.in_distribution`).
pub(super) fn select_imported(
    import: &Path,
    dir: &Path,
    config: &Config,
    data: &crate::config::DataConfig,
    setup: &EnvSetup,
) -> Result<Vec<String>> {
    let (source, index) = Store::open(import).with_context(|| {
        let command = match config.env.name {
            EnvName::Imported => "lerobot --from <dataset dir> --camera <key>",
            _ => "kitchen --from <relay dir>",
        };
        format!(
            "{}: data.import names no imported dataset; run `idx import {command} --out {}` first",
            config.path.display(),
            import.display()
        )
    })?;
    ensure!(
        source.info.image_size == config.env.image_size as usize,
        "{}: images are {}², the config's env.image_size is {}; import again with --image-size {}",
        import.display(),
        source.info.image_size,
        config.env.image_size,
        config.env.image_size
    );
    let finetune = (setup.finetune_context_of)(0);
    let held_out = match (config.env.in_distribution, config.env.name) {
        (true, _) => Vec::new(),
        (false, EnvName::Imported) => vec![finetune.clone()],
        (false, _) => crate::envs::kitchen::subtasks::eval_contexts(),
    };
    if config.env.name == EnvName::Imported {
        check_imported_store(import, config, &index, &finetune)?;
    } else {
        // Imports from before the rendering was recorded were drawn with the fast settings.
        let rendered = source.info.rendered.as_deref().unwrap_or("fast");
        ensure!(
            rendered == config.render.label(),
            "{}: its frames were drawn with {rendered} rendering, the config draws (and evaluates) \
             with {}; import again with the config's rendering (`idx import kitchen --fast` draws \
             the fast way), or set render.fast to match",
            import.display(),
            config.render.label()
        );
    }
    let mut names = Vec::new();
    let validation = match config.env.name {
        EnvName::Imported => dataset_validation(import, &index, &finetune)?,
        _ => Vec::new(),
    };
    let selections = crate::data::relay_selections(
        &index,
        data,
        config.seed,
        &finetune,
        &held_out,
        &validation,
    )?;
    for selection in selections {
        let path = dir.join("data").join(&selection.name);
        let _lock = StageLock::acquire(&path)?;
        crate::data::materialize(&source, &index, &selection, &path)?;
        names.push(selection.name);
    }
    Ok(names)
}

/// The positions of the finetuning task's episodes that the dataset itself sets aside for
/// validation: a robomimic file's `mask/valid` (its demo numbers are the episodes' seeds, as
/// import.json records them); none for other imports.
fn dataset_validation(
    import: &Path,
    index: &crate::data::Index,
    finetune: &[f64],
) -> Result<Vec<usize>> {
    let path = import.join("import.json");
    let Ok(bytes) = std::fs::read(&path) else {
        return Ok(Vec::new());
    };
    let provenance: serde_json::Value = serde_json::from_slice(&bytes)
        .with_context(|| format!("{} is not JSON", path.display()))?;
    let task = finetune.first().copied().unwrap_or_default() as u64;
    let valid: Vec<u64> = (provenance["files"].as_array().into_iter().flatten())
        .filter(|file| file["task"].as_u64() == Some(task))
        .flat_map(|file| {
            file["splits"]["valid"]
                .as_array()
                .cloned()
                .unwrap_or_default()
        })
        .filter_map(|name| name.as_str()?.strip_prefix("demo_")?.parse().ok())
        .collect();
    Ok((0..index.episodes.len())
        .filter(|&p| {
            index.episodes[p].context == finetune && valid.contains(&index.episodes[p].seed)
        })
        .collect())
}

/// An imported dataset's shapes against the config's, and its tasks against `env.finetune_task`
/// (and, unless in distribution, whether any other task is left to pretrain on).
fn check_imported_store(
    import: &Path,
    config: &Config,
    index: &crate::data::Index,
    finetune: &[f64],
) -> Result<()> {
    let (info, env) = (&index.info, &config.env);
    let declared = (
        env.action_dim as usize,
        env.state_dim as usize,
        env.target_dim as usize,
    );
    ensure!(
        declared == (info.action_dim, info.state_dim, info.target_dim),
        "{}: the dataset has action_dim {}, state_dim {}, target_dim {}, but {} declares {}, {}, {}",
        import.display(),
        info.action_dim,
        info.state_dim,
        info.target_dim,
        config.path.display(),
        declared.0,
        declared.1,
        declared.2
    );
    // An imported episode's context is its task index (its context id, its episode index).
    let mut tasks: Vec<u64> = (index.episodes.iter())
        .filter_map(|e| e.context.first().map(|&t| t as u64))
        .collect();
    tasks.sort_unstable();
    tasks.dedup();
    ensure!(
        index.episodes.iter().any(|e| e.context == finetune),
        "{}: env.finetune_task is {}, but the dataset's tasks are {tasks:?}",
        config.path.display(),
        env.finetune_task
    );
    ensure!(
        env.in_distribution || tasks.len() > 1,
        "{}: the dataset holds one task ({}), so nothing is left to pretrain on once it is held \
         out for finetuning; set env.in_distribution: true to pretrain on it too",
        config.path.display(),
        tasks.first().copied().unwrap_or_default()
    );
    Ok(())
}

/// The first `cap` episodes of a permutation drawn from `seed`, in store order: caps nest, the
/// subset of a smaller cap lying inside a larger one's.
pub(super) fn capped(entries: Vec<EpisodeEntry>, cap: usize, seed: u64) -> Vec<EpisodeEntry> {
    let mut rng = SplitMix64::new(seed ^ stream_of("max_episodes"));
    let mut order: Vec<usize> = (0..entries.len()).collect();
    // Fisher-Yates, from the back.
    for i in (1..order.len()).rev() {
        order.swap(i, rng.below(i as u64 + 1) as usize);
    }
    let mut keep = vec![false; entries.len()];
    for &i in order.iter().take(cap) {
        keep[i] = true;
    }
    entries
        .into_iter()
        .zip(keep)
        .filter_map(|(entry, kept)| kept.then_some(entry))
        .collect()
}

impl Run {
    /// The store of `dataset` and the entries of its first `limit` episodes that training uses.
    pub(super) fn entries(
        &self,
        dataset: &str,
        limit: Option<usize>,
    ) -> Result<(Store, Vec<EpisodeEntry>)> {
        let (store, index) = Store::open(self.dataset_dir(dataset)?)?;
        let success_only = self.config.data.as_ref().is_some_and(|d| d.success_only);
        let entries: Vec<EpisodeEntry> = index
            .episodes
            .into_iter()
            .take(limit.unwrap_or(usize::MAX))
            .filter(|e| e.success || !success_only)
            .collect();
        ensure!(
            !entries.is_empty(),
            "{dataset}: no episodes to train on (data.success_only drops failed ones)"
        );
        Ok((store, entries))
    }

    pub(super) fn load(&self, dataset: &str, limit: Option<usize>) -> Result<Vec<Episode>> {
        let (store, entries) = self.entries(dataset, limit)?;
        store.load_all(&entries)
    }

    /// A pretraining dataset in memory, or streamed from disk if its pixels exceed
    /// `data.in_memory_gb`; the training set capped to `data.max_episodes`.
    pub(super) fn source(&self, dataset: &str) -> Result<Box<dyn EpisodeSource>> {
        let (store, mut entries) = self.entries(dataset, None)?;
        let cap = self.config.data.as_ref().and_then(|d| d.max_episodes);
        if let (Some(cap), "pretrain") = (cap, dataset) {
            entries = capped(entries, cap, self.config.seed);
            eprintln!(
                "pretrain: a seeded subset of {} episodes (data.max_episodes)",
                entries.len()
            );
        }
        let frame = store.info.image_size.pow(2) * 3;
        let bytes: usize = entries.iter().map(|e| (e.length + 1) * frame).sum();
        let limit = self.config.data.as_ref().map_or(8.0, |d| d.in_memory_gb);
        if bytes as f64 > limit * 1e9 {
            eprintln!(
                "{dataset}: {:.1} GB of pixels, more than data.in_memory_gb = {limit}: streaming from disk",
                bytes as f64 / 1e9
            );
            return Ok(Box::new(StreamedStore::open(&store, &entries)?));
        }
        Ok(Box::new(store.load_all(&entries)?))
    }

    /// The evaluation starts (seed, context) of the head finetuned on dataset `seed_index`: fresh
    /// seeded initial states on the finetuning contexts.
    pub(super) fn eval_starts(
        &self,
        seed_index: usize,
        episodes: usize,
    ) -> Result<Vec<(u64, Vec<f64>)>> {
        let mut seeds = SplitMix64::new(step_seed(self.config.seed, 7, seed_index as u64));
        let count = self.config.eval.episodes;
        if self.setup.eval_draws_layouts {
            // Task splits evaluate the finetuning task on fresh seeded layouts (docs/reference.md §10),
            // from task ids of their own stream, not the demos'.
            let mut ids = SplitMix64::new(step_seed(self.config.seed, 8, seed_index as u64));
            return Ok((0..count)
                .map(|_| {
                    let context = (self.setup.finetune_context_of)(ids.next_u64() >> 33);
                    (seeds.next_u64() >> 33, context)
                })
                .collect());
        }
        let contexts = self.contexts(&format!("finetune-{seed_index}"), episodes)?;
        Ok((0..count)
            .map(|e| (seeds.next_u64() >> 33, contexts[e % contexts.len()].clone()))
            .collect())
    }

    /// The distinct contexts among a dataset's first `limit` episodes, in order.
    pub(super) fn contexts(&self, dataset: &str, limit: usize) -> Result<Vec<Vec<f64>>> {
        let (_, index) = Store::open(self.dataset_dir(dataset)?)?;
        let mut contexts: Vec<Vec<f64>> = Vec::new();
        for entry in index.episodes.iter().take(limit) {
            if !contexts.contains(&entry.context) {
                contexts.push(entry.context.clone());
            }
        }
        Ok(contexts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn entries(count: usize) -> Vec<EpisodeEntry> {
        (0..count)
            .map(|id| EpisodeEntry {
                id,
                dir: format!("{id:06}"),
                length: 10,
                context_id: id as u64,
                context: Vec::new(),
                seed: id as u64,
                success: true,
                sha256: BTreeMap::new(),
            })
            .collect()
    }

    fn ids(entries: &[EpisodeEntry]) -> Vec<usize> {
        entries.iter().map(|e| e.id).collect()
    }

    #[test]
    fn episode_caps_are_seeded_nested_subsets_in_store_order() {
        let small = ids(&capped(entries(100), 10, 0));
        let large = ids(&capped(entries(100), 40, 0));
        assert_eq!((small.len(), large.len()), (10, 40));
        assert!(small.windows(2).all(|w| w[0] < w[1]), "store order");
        assert!(small.iter().all(|id| large.contains(id)), "nested");
        assert_eq!(small, ids(&capped(entries(100), 10, 0)), "seeded");
        assert_ne!(small, ids(&capped(entries(100), 10, 1)));
        assert_ne!(small, (0..10).collect::<Vec<_>>(), "not simply the first");
        assert_eq!(ids(&capped(entries(5), 10, 0)), vec![0, 1, 2, 3, 4]);
    }
}
