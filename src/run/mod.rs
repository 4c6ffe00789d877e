//! `idx run`: a config to success rates. Stages: generate (or reuse) the datasets, pretrain each
//! encoder, finetune a policy per representation and finetuning seed, evaluate it in simulation,
//! and summarize. Finished stages are skipped on a rerun; `--resume` continues an interrupted one.
//!
//! ```text
//! runs/<name>/config.yaml                      the resolved config
//!             data/<dataset>/                  episode stores (see `data::Store`)
//!             pretrain/<objective>-n<k>/       train.csv val.csv checkpoint.* probe_*.npy done.json
//!             probe/<source>-to-<target>/      with a `probe` section: train.csv val.csv done.json
//!             probes.json                      each probe's last train and validation loss
//!             finetune/<representation>/seed-<i>/   train.csv val.csv checkpoint.* done.json
//!                                              eval.csv eval.json
//!             summary.json
//! ```
//!
//! With `RunOptions::shared` (a sweep's runs), datasets and pretrained encoders live instead under
//! `<shared>/data/<dataset>-<key>/` and `<shared>/pretrain/<objective>-n<k>-<key>/`, where the key
//! hashes everything that determines the stage's result, so every run that needs the same stage
//! finds one copy. Each shared stage is built under a [`StageLock`].

mod csv_log;
mod evaluate;
mod fits;
pub(crate) mod heads;
mod keys;
mod layout;
mod policy_data;
mod probe;
mod selection;
mod stage_log;
mod stages;
mod summary;
mod train_loop;
mod videos;

pub use csv_log::{column_by_step, last_value};
pub use evaluate::{evaluate, evaluate_recorded, Policy, PolicyInput, Recorder, Rollout};
pub use fits::check_workers_device_frames;
pub use keys::{
    objective_stream, pretrain_stream, shared_dataset, shared_pretrain_key, step_seed,
    training_batch_seed, validation_batch_seed,
};
pub use layout::{finetune_dir, pretrain_dir, PRETRAIN_STAGES};
pub use policy_data::{encode_frames, feature_rows, pixel_rows, state_rows, Rows};
pub use probe::{read_probes, ProbeResult};
pub use summary::{mean_and_stderr, summarize, OfflineResult, RepresentationSummary, SeedResult};
pub use train_loop::{train, train_fed, Done, Stage};

use crate::artifacts::{Artifacts, ShapeKey, ShapeSet};
use crate::config::{Config, EnvName, Objective, Representation};
use crate::data::{
    DatasetPlan, DeviceDataset, Episode, EpisodeEntry, EpisodeSource, Gather, Store, StreamedStore,
    TransitionSampler,
};
use crate::envs::EnvSetup;
use crate::runtime::{Client, Device};
use crate::seeded::SplitMix64;
use crate::stage_lock::StageLock;
use crate::train::{Inference, Learner, Schedule};
use anyhow::{ensure, Context, Result};
use keys::*;
use selection::*;
use stages::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Clone)]
pub struct RunOptions {
    pub out: Option<PathBuf>,
    pub resume: bool,
    pub threads: Option<usize>,
    pub device: Device,
    pub artifacts_dir: PathBuf,
    /// Stop after pretraining.
    pub pretrain_only: bool,
    /// Keep datasets and pretrained encoders under this shared root, keyed by what determines
    /// them (a sweep's runs share them).
    pub shared: Option<PathBuf>,
    /// `--set` overrides of the config file (recorded in the run's resolved config.yaml).
    pub overrides: Vec<crate::config::Override>,
}

/// Where a sweep's runs keep the stages they share, and the key of this run's pretraining
/// (see the module docs).
struct SharedStages {
    root: PathBuf,
    key: String,
}

struct Run {
    config: Config,
    artifacts: Artifacts,
    client: Client,
    dir: PathBuf,
    /// Each dataset's directory, by name (`pretrain`, `finetune-0`, …).
    datasets: BTreeMap<String, PathBuf>,
    /// A sweep's shared stages, if this run is one of its runs.
    shared: Option<SharedStages>,
    resume: bool,
    threads: usize,
    setup: EnvSetup,
    /// Held while this process works in `dir`: a second process on it is refused.
    _in_use: StageLock,
}

pub fn run(config_path: &Path, options: &RunOptions) -> Result<Vec<RepresentationSummary>> {
    // A config mistake is reported before the plugin starts.
    crate::config::Config::load_with(config_path, &options.overrides)?;
    run_on(&Client::open(options.device)?, config_path, options)
}

/// [`run`] on a client already open for `options.device`.
pub fn run_on(
    client: &Client,
    config_path: &Path,
    options: &RunOptions,
) -> Result<Vec<RepresentationSummary>> {
    let run = Run::open(config_path, options, client)?;
    run.pretrain_all()?;
    run.probe_all()?;
    if options.pretrain_only {
        return Ok(Vec::new());
    }
    heads::finetune_heads(std::slice::from_ref(&run))?;
    let summary = summarize(&run.dir, &run.config)?;
    summary::print_table(&summary);
    Ok(summary)
}

/// Several runs of a sweep in one process, each in its directory (`<dir>/config.yaml`): each
/// run's own stages, then every run's heads finetuned together, so that heads of different runs
/// on one encoder share vmapped learners (see `heads`).
pub fn run_group(dirs: &[PathBuf], options: &RunOptions) -> Result<()> {
    let client = Client::open(options.device)?;
    let mut runs = Vec::new();
    for dir in dirs {
        let options = RunOptions {
            out: Some(dir.clone()),
            ..options.clone()
        };
        let run = Run::open(&dir.join("config.yaml"), &options, &client)?;
        run.pretrain_all()?;
        run.probe_all()?;
        runs.push(run);
    }
    heads::finetune_heads(&runs)?;
    for run in &runs {
        eprintln!("{}:", run.config.name);
        summary::print_table(&summarize(&run.dir, &run.config)?);
    }
    Ok(())
}

/// Whether the resolved config at `path` is `resolved` written by an idx whose configs had fewer
/// keys (such as `eval.videos` or `log`): read with today's defaults, it is the same config. Then
/// the file is rewritten in today's form.
fn same_config_written_before(path: &Path, resolved: &str) -> Result<bool> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let same = serde_yaml::from_str::<Config>(&text)
        .ok()
        .and_then(|old| serde_yaml::to_string(&old).ok())
        .is_some_and(|old| old == resolved);
    if same {
        crate::atomic_file::write_atomic(path, resolved.as_bytes())?;
    }
    Ok(same)
}

/// A run directory whose resolved config has no `render` section comes from an idx that drew
/// frames with the fast settings by default; this idx would draw its missing frames (and its
/// evaluation) the reference's way, so the run is refused rather than mixed.
fn refuse_fast_rendered_run(resolved_path: &Path) -> Result<()> {
    let Ok(text) = std::fs::read_to_string(resolved_path) else {
        return Ok(());
    };
    let stored: serde_yaml::Value = serde_yaml::from_str(&text)
        .with_context(|| format!("{} is not YAML", resolved_path.display()))?;
    ensure!(
        stored.get("render").is_some(),
        "{} was written by an idx that drew frames without shadows, reflections and multisampling \
         by default; idx now draws them as MuJoCo's defaults do (the reference's pixels), and \
         does not mix the two in one run. Choose another --out (with `--set render.fast=true` to \
         draw as that run did) or delete it",
        resolved_path.display()
    );
    Ok(())
}

impl Run {
    /// The run's config resolved and written to its directory, and its datasets generated.
    fn open(config_path: &Path, options: &RunOptions, client: &Client) -> Result<Run> {
        let (config, artifacts) =
            crate::config::Config::open(config_path, &options.overrides, &options.artifacts_dir)?;
        let data = config.data.clone().with_context(|| {
            format!(
                "{}: `idx run` needs a `data` section (what to generate)",
                config.path.display()
            )
        })?;
        check_stages(&config)?;
        fits::check_device_frames(&config, client)?;
        let dir = options
            .out
            .clone()
            .unwrap_or_else(|| config.default_run_dir(&options.overrides));
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        // A sweep's worker waits (another sweep on the same grid, or a killed worker still
        // exiting); anyone else is refused.
        let in_use = match options.shared {
            Some(_) => StageLock::acquire(&dir.join(".run"))?,
            None => StageLock::try_acquire(&dir.join(".run"))?.with_context(|| {
                format!(
                    "{} is in use by another idx process (a run, or a sweep's worker): wait for \
                     it to end, or choose another --out",
                    dir.display()
                )
            })?,
        };
        let resolved = serde_yaml::to_string(&config)?;
        let resolved_path = dir.join("config.yaml");
        refuse_fast_rendered_run(&resolved_path)?;
        ensure!(
            crate::atomic_file::write_or_compare(&resolved_path, resolved.as_bytes())?
                || same_config_written_before(&resolved_path, &resolved)?,
            "{} holds a run of another config ({}); choose another --out or delete it",
            dir.display(),
            resolved_path.display()
        );
        if config.finetune.is_some() && config.eval.videos > 0 {
            // Before hours of pretraining, not after: the run directory keeps this config.
            crate::video::require_ffmpeg(
                "eval.videos",
                "set eval.videos: 0 (with a new --out: a run directory keeps its config)",
            )?;
        }
        crate::interrupt::install();
        let setup = crate::envs::setup(&config.env, (&config.render).into())?;
        let threads = options.threads.unwrap_or_else(crate::envs::default_threads);
        let mut datasets = BTreeMap::new();
        match &data.import {
            Some(import) => {
                for name in select_imported(import, &dir, &config, &data, &setup)? {
                    datasets.insert(name.clone(), dir.join("data").join(name));
                }
            }
            None => {
                for plan in crate::data::plans(
                    &data,
                    config.seed,
                    &*setup.context_of,
                    &*setup.finetune_context_of,
                ) {
                    // Runs without an encoder to pretrain (a sweep's baselines) need no pretraining data.
                    if config.pretrain.is_none() && plan.name.starts_with("pretrain") {
                        continue;
                    }
                    let path = match &options.shared {
                        Some(root) => root.join("data").join(shared_dataset(&config, &plan)?),
                        None => dir.join("data").join(&plan.name),
                    };
                    let _lock = StageLock::acquire(&path)?;
                    let compress = data.compress;
                    crate::data::generate(&path, &plan, &config.env, &setup, threads, compress)?;
                    datasets.insert(plan.name.clone(), path);
                }
            }
        }
        // The datasets' directory names (their plan hashes), not their paths: the same sweep
        // reached by a relative or an absolute --out shares its encoders.
        let name = |set: &str| datasets.get(set).and_then(|p| p.file_name());
        let shared = match &options.shared {
            Some(root) => Some(SharedStages {
                root: root.clone(),
                key: shared_pretrain_key(&config, name("pretrain"), name("pretrain-eval"))?,
            }),
            None => None,
        };
        Ok(Run {
            client: client.clone(),
            config,
            artifacts,
            dir,
            datasets,
            shared,
            resume: options.resume,
            threads,
            setup,
            _in_use: in_use,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_config_written_before_newer_keys_is_the_same_config() {
        let config = Config::load(Path::new("configs/smoke.yaml")).unwrap();
        let resolved = serde_yaml::to_string(&config).unwrap();
        // The same config as an idx without `eval.videos` and `log` wrote it.
        let older: String = (resolved.lines())
            .filter(|l| !l.trim_start().starts_with("videos:"))
            .take_while(|l| !l.starts_with("log:"))
            .map(|l| format!("{l}\n"))
            .collect();
        assert_ne!(older, resolved);
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("config.yaml");
        std::fs::write(&path, &older).unwrap();
        assert!(same_config_written_before(&path, &resolved).unwrap());
        assert_eq!(std::fs::read_to_string(&path).unwrap(), resolved);
        // Another config is not.
        let other = resolved.replace("seed: 0", "seed: 1");
        assert!(!same_config_written_before(&path, &other).unwrap());
    }
}
