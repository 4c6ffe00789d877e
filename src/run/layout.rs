//! The run directory's layout: where each dataset and stage lives, in the run's own directory or
//! a sweep's shared root.

use super::*;

/// The run directory's map from each encoder (`id-n1`) to its stage directory, relative to the
/// stage root.
pub const PRETRAIN_STAGES: &str = "pretrain_stages.json";

/// The directory of one pretraining stage.
pub fn pretrain_dir(run_dir: &Path, key: &ShapeKey) -> PathBuf {
    run_dir
        .join("pretrain")
        .join(format!("{}-n{}", key.objective, key.nstep))
}

pub fn finetune_dir(run_dir: &Path, representation: Representation, seed_index: usize) -> PathBuf {
    run_dir
        .join("finetune")
        .join(representation.name())
        .join(format!("seed-{seed_index}"))
}

impl Run {
    pub(super) fn dataset_dir(&self, dataset: &str) -> Result<&Path> {
        self.datasets
            .get(dataset)
            .map(PathBuf::as_path)
            .with_context(|| format!("the run has no dataset {dataset}"))
    }

    /// Where stages that several runs may share live: the sweep's shared root, or the run's own
    /// directory.
    pub(super) fn stage_root(&self) -> &Path {
        self.shared.as_ref().map_or(&self.dir, |s| &s.root)
    }

    /// The directory of one pretraining stage: the run's own, or the sweep's shared one.
    pub(super) fn pretrain_dir(&self, key: &ShapeKey) -> PathBuf {
        match &self.shared {
            Some(shared) => shared
                .root
                .join("pretrain")
                .join(format!("{}-n{}-{}", key.objective, key.nstep, shared.key)),
            None => pretrain_dir(&self.dir, key),
        }
    }

    /// `pretrain_stages.json`: where each of this run's encoders lives, relative to the stage
    /// root (the sweep's shared directory, else the run's), so a report can read their logs.
    pub(super) fn record_stages(&self, keys: &[ShapeKey]) -> Result<()> {
        let root = self.stage_root();
        let stages: BTreeMap<String, String> = keys
            .iter()
            .map(|k| {
                let dir = self.pretrain_dir(k);
                let relative = dir.strip_prefix(root).unwrap_or(&dir);
                let name = format!("{}-n{}", k.objective, k.nstep);
                (name, relative.to_string_lossy().into_owned())
            })
            .collect();
        let json = serde_json::to_vec_pretty(&stages)?;
        crate::atomic_file::write_atomic(&self.dir.join(PRETRAIN_STAGES), &json)
    }
}
