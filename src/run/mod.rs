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
mod heads;
mod policy_data;
mod probe;
mod summary;
mod train_loop;

pub use csv_log::{column_by_step, last_value};
pub use evaluate::{evaluate, Policy, PolicyInput, Rollout};
pub use policy_data::{encode_frames, feature_rows, pixel_rows, state_rows, Rows};
pub use probe::{read_probes, ProbeResult};
pub use summary::{mean_and_stderr, summarize, RepresentationSummary, SeedResult};
pub use train_loop::{train, train_fed, Done, Stage};

use crate::artifacts::{Artifacts, ShapeKey, ShapeSet};
use crate::config::{Config, Objective, Representation};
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

/// A seed for `stream` at `step`, a pure function of both: resumed stages see the same batches.
pub fn step_seed(base: u64, stream: u64, step: u64) -> u64 {
    let mut rng = SplitMix64::new(base ^ stream.wrapping_mul(0xD6E8_FEB8_6659_FD93));
    rng.next_u64() ^ step.wrapping_mul(0x9E37_79B9_7F4A_7C15)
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
}

pub fn run(config_path: &Path, options: &RunOptions) -> Result<Vec<RepresentationSummary>> {
    // A config mistake is reported before the plugin starts.
    crate::config::Config::load_with(config_path, &options.overrides)?;
    let client = Client::open(options.device)?;
    let run = Run::open(config_path, options, &client)?;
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
        let dir = options
            .out
            .clone()
            .unwrap_or_else(|| config.default_run_dir());
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let resolved = serde_yaml::to_string(&config)?;
        let resolved_path = dir.join("config.yaml");
        ensure!(
            crate::atomic_file::write_or_compare(&resolved_path, resolved.as_bytes())?,
            "{} holds a run of another config ({}); choose another --out or delete it",
            dir.display(),
            resolved_path.display()
        );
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
                    crate::data::generate(&path, &plan, &config.env, &setup, threads)?;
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
        })
    }
}

/// The run's datasets drawn from an imported kitchen store (`data.import`) by the reference's
/// protocol: finetuning on split `env.finetune_task`'s ordering, pretraining on the other
/// contexts (all of them with `env.in_distribution`).
fn select_imported(
    import: &Path,
    dir: &Path,
    config: &Config,
    data: &crate::config::DataConfig,
    setup: &EnvSetup,
) -> Result<Vec<String>> {
    let (source, index) = Store::open(import).with_context(|| {
        format!(
            "{}: data.import names no imported dataset; run `idx import kitchen --from <relay \
             dir> --out {}` first",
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
    let held_out = match config.env.in_distribution {
        true => Vec::new(),
        false => crate::envs::kitchen::subtasks::eval_contexts(),
    };
    let finetune = (setup.finetune_context_of)(0);
    let mut names = Vec::new();
    for selection in crate::data::relay_selections(&index, data, config.seed, &finetune, &held_out)?
    {
        let path = dir.join("data").join(&selection.name);
        let _lock = StageLock::acquire(&path)?;
        crate::data::materialize(&source, &index, &selection, &path)?;
        names.push(selection.name);
    }
    Ok(names)
}

/// Trains a head on (observation, target) rows, batches drawn from `seed`'s streams per step.
fn train_on_rows(
    stage: &Stage,
    learner: &mut Learner,
    seed: u64,
    train_rows: &Rows,
    val_rows: &Rows,
) -> Result<()> {
    let specs = learner.set.batch.clone();
    train(
        stage,
        learner,
        &|step| {
            let mut rng = SplitMix64::new(step_seed(seed, 0, step));
            train_rows.sample(&specs, &mut rng)
        },
        &|step| {
            let mut rng = SplitMix64::new(step_seed(seed, 1, step));
            val_rows.sample(&specs, &mut rng)
        },
    )
}

/// The env's identity in the keys of shared stages: its config, and how it renders where that is
/// not the default (frames drawn another way are other data; default keys stay as they were).
/// The pretraining data and encoders leave out `env.finetune_task`: which task a run finetunes on
/// does not change them (their plans carry every episode's context), so the five evaluation tasks
/// of a Meta-World split share one encoder per objective.
fn env_key(config: &Config, pretraining: bool) -> Result<String> {
    let mut env = config.env.clone();
    if pretraining {
        env.finetune_task = 0;
    }
    let mut key = serde_json::to_string(&env)?;
    if config.render != crate::config::RenderConfig::default() {
        key.push_str(&serde_json::to_string(&config.render)?);
    }
    Ok(key)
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
fn short_key(parts: &[&str]) -> String {
    crate::atomic_file::sha256_hex(parts.join("\n").as_bytes())[..12].to_string()
}

/// Every finetuned representation needs its encoder pretrained.
fn check_stages(config: &Config) -> Result<()> {
    let Some(finetune) = &config.finetune else {
        return Ok(());
    };
    for representation in &finetune.representations {
        if let Some(objective) = representation.encoder() {
            let pretrained = config
                .pretrain
                .as_ref()
                .is_some_and(|p| p.objectives.contains(&objective));
            ensure!(
                pretrained,
                "{}: finetune.representations has {} but pretrain.objectives does not",
                config.path.display(),
                objective.name()
            );
        }
    }
    Ok(())
}

/// The first `cap` episodes of a permutation drawn from `seed`, in store order: caps nest, the
/// subset of a smaller cap lying inside a larger one's.
fn capped(entries: Vec<EpisodeEntry>, cap: usize, seed: u64) -> Vec<EpisodeEntry> {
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
fn stream_of(name: &str) -> u64 {
    let digest = crate::atomic_file::sha256_hex(name.as_bytes());
    u64::from_str_radix(&digest[..16], 16).expect("hex digits")
}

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
    fn dataset_dir(&self, dataset: &str) -> Result<&Path> {
        self.datasets
            .get(dataset)
            .map(PathBuf::as_path)
            .with_context(|| format!("the run has no dataset {dataset}"))
    }

    /// Where stages that several runs may share live: the sweep's shared root, or the run's own
    /// directory.
    fn stage_root(&self) -> &Path {
        self.shared.as_ref().map_or(&self.dir, |s| &s.root)
    }

    /// The directory of one pretraining stage: the run's own, or the sweep's shared one.
    fn pretrain_dir(&self, key: &ShapeKey) -> PathBuf {
        match &self.shared {
            Some(shared) => shared
                .root
                .join("pretrain")
                .join(format!("{}-n{}-{}", key.objective, key.nstep, shared.key)),
            None => pretrain_dir(&self.dir, key),
        }
    }

    /// The store of `dataset` and the entries of its first `limit` episodes that training uses.
    fn entries(&self, dataset: &str, limit: Option<usize>) -> Result<(Store, Vec<EpisodeEntry>)> {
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

    fn load(&self, dataset: &str, limit: Option<usize>) -> Result<Vec<Episode>> {
        let (store, entries) = self.entries(dataset, limit)?;
        store.load_all(&entries)
    }

    /// A pretraining dataset in memory, or streamed from disk if its pixels exceed
    /// `data.in_memory_gb`; the training set capped to `data.max_episodes`.
    fn source(&self, dataset: &str) -> Result<Box<dyn EpisodeSource>> {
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

    fn pretrain_keys(&self) -> Vec<ShapeKey> {
        let objectives: Vec<&str> = self
            .config
            .pretrain
            .iter()
            .flat_map(|p| p.objectives.iter().map(|o| o.name()))
            .collect();
        self.config
            .shape_keys()
            .into_iter()
            .filter(|k| objectives.contains(&k.objective.as_str()))
            .collect()
    }

    /// `pretrain_stages.json`: where each of this run's encoders lives, relative to the stage
    /// root (the sweep's shared directory, else the run's), so a report can read their logs.
    fn record_stages(&self, keys: &[ShapeKey]) -> Result<()> {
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

    fn pretrain_all(&self) -> Result<()> {
        let Some(pretrain) = &self.config.pretrain else {
            return Ok(());
        };
        let keys = self.pretrain_keys();
        self.record_stages(&keys)?;
        if keys
            .iter()
            .all(|k| train_loop::done_path(&self.pretrain_dir(k)).exists())
        {
            eprintln!("pretraining: every stage done, skipped");
            return Ok(());
        }
        let train_episodes = self.source("pretrain")?;
        let val_episodes = self.source("pretrain-eval")?;
        let train_sampler = TransitionSampler::new(train_episodes.as_ref())?;
        let val_sampler = TransitionSampler::new(val_episodes.as_ref())?;
        let device_dataset = self.device_dataset(&keys, train_episodes.as_ref())?;
        for key in &keys {
            let set = self.artifacts.shape_set(key)?;
            let dir = self.pretrain_dir(key);
            // Another run of a sweep may be training this very stage; wait for it.
            let _lock = StageLock::acquire(&dir)?;
            if train_loop::done_path(&dir).exists() {
                eprintln!("{}: done, skipped", dir.display());
                continue;
            }
            let schedule = Schedule {
                lr: pretrain.lr,
                total_steps: pretrain.steps,
            };
            let seed = self.config.seed;
            let mut learner = Learner::new(&self.artifacts, &self.client, set, seed, schedule)?;
            let stage = Stage {
                dir: dir.clone(),
                label: format!("pretrain {}-n{}", key.objective, key.nstep),
                steps: pretrain.steps,
                checkpoint_every: pretrain.checkpoint_every,
                resume: self.resume,
                head_dirs: Vec::new(),
            };
            let stream = pretrain_stream(key);
            let train_rng = |step| SplitMix64::new(step_seed(seed, 2 * stream, step));
            let val_batch = |step| {
                let mut rng = SplitMix64::new(step_seed(seed, 2 * stream + 1, step));
                val_sampler.sample(&set.batch, &mut rng)
            };
            let objective = Objective::from_name(&key.objective).expect("a pretraining key");
            if let Some(source) = pretrain.from_checkpoint.get(&objective) {
                train_loop::from_checkpoint(&stage, &mut learner, source, &val_batch)?;
                self.write_probe(set, &dir, &learner, val_episodes.as_ref())?;
                continue;
            }
            match (&device_dataset, self.config.gather_key(key)) {
                (Some(dataset), Some(gather_key)) => {
                    let gather_set = self.artifacts.shape_set(&gather_key)?;
                    let gather = Gather::new(
                        &self.artifacts,
                        &self.client,
                        gather_set,
                        dataset,
                        &set.batch,
                    )?;
                    // Only the row index goes to the sampling thread; the arrays stay here.
                    let rows = &dataset.rows;
                    train_fed(
                        &stage,
                        &mut learner,
                        &|step| gather.sample(rows, &train_sampler, &mut train_rng(step)),
                        &val_batch,
                        &|indices| gather.batch(&self.client, dataset, indices),
                    )?;
                }
                _ => train(
                    &stage,
                    &mut learner,
                    &|step| train_sampler.sample(&set.batch, &mut train_rng(step)),
                    &val_batch,
                )?,
            }
            self.write_probe(set, &dir, &learner, val_episodes.as_ref())?;
        }
        Ok(())
    }

    /// The pretraining set uploaded to the device, when `pretrain.device_frames` asks for it.
    fn device_dataset(
        &self,
        keys: &[ShapeKey],
        episodes: &dyn EpisodeSource,
    ) -> Result<Option<DeviceDataset>> {
        let Some(gather_key) = keys.first().and_then(|k| self.config.gather_key(k)) else {
            return Ok(None);
        };
        let set = self.artifacts.shape_set(&gather_key)?;
        let origin = format!("pretrain.device_frames of {}", self.config.path.display());
        let dataset = DeviceDataset::upload(&self.client, set, episodes, &origin)?;
        eprintln!(
            "pretrain: {} observations on the device ({} rows allocated); batches are gathered there",
            dataset.rows.rows(),
            gather_key.frames
        );
        Ok(Some(dataset))
    }

    /// Encodings of a fixed batch of validation frames by the trained encoder, so that anyone can
    /// check a reloaded checkpoint against them.
    fn write_probe(
        &self,
        set: &ShapeSet,
        dir: &Path,
        learner: &Learner,
        episodes: &dyn EpisodeSource,
    ) -> Result<()> {
        let encode = Inference::new(&self.artifacts, &self.client, set, "encode")?;
        // The first frames of the first validation episode.
        let mut frames = Vec::new();
        for t in 0..encode.batch() {
            episodes.frame_into(0, t.min(episodes.len(0)), &mut frames)?;
        }
        let features = encode_frames(&encode, learner.params(), &frames)?;
        let pixels_spec = crate::artifacts::TensorSpec {
            name: "pixels".into(),
            shape: encode.input.shape.clone(),
            dtype: "uint8".into(),
        };
        let mut encodings = encode.output.clone();
        encodings.name = "encodings".into();
        let features = crate::runtime::bytes_of(&features).to_vec();
        for (file, spec, bytes) in [
            ("probe_pixels.npy", &pixels_spec, frames),
            ("probe_encodings.npy", &encodings, features),
        ] {
            crate::atomic_file::write_atomic(&dir.join(file), &crate::npy::encode(spec, &bytes)?)?;
        }
        Ok(())
    }

    /// The plain (one-head) policy shape set of `representation`.
    fn head_set(&self, representation: Representation) -> Result<&ShapeSet> {
        let objective = match representation {
            Representation::PixelsAug => "pixels_aug",
            Representation::States => "states",
            _ => "finetune_bc",
        };
        let finetune = self
            .config
            .finetune
            .as_ref()
            .context("no finetune section")?;
        let key = self
            .config
            .shape_keys()
            .into_iter()
            .find(|k| {
                // Not a probe's head (other widths and batch) nor a vmapped one.
                k.objective == objective
                    && k.heads == 1
                    && k.action_dim == self.config.env.action_dim
                    && k.batch == finetune.batch_size
                    && representation
                        .feature_width()
                        .is_none_or(|width| k.state_dim == width)
            })
            .context("the config's finetuning shapes")?;
        self.artifacts.shape_set(&key)
    }

    /// The evaluation starts (seed, context) of the head finetuned on dataset `seed_index`: fresh
    /// seeded initial states on the finetuning contexts.
    fn eval_starts(&self, seed_index: usize, episodes: usize) -> Result<Vec<(u64, Vec<f64>)>> {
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
    fn contexts(&self, dataset: &str, limit: usize) -> Result<Vec<Vec<f64>>> {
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
