//! Run configs (`configs/*.yaml`): parsing with unknown-key rejection, validation with file:line
//! errors, and the exported graphs a config needs.

use crate::artifacts::ShapeKey;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod overrides;
pub use overrides::Override;

#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Deserialize,
    Serialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// Inverse dynamics.
    Id,
    /// Behavior cloning.
    Bc,
    /// Implicit (contrastive) forward dynamics.
    FdI,
    /// Explicit forward dynamics (pixel reconstruction).
    FdE,
    /// Static contrastive (two crops of one frame).
    Cont,
}

impl Objective {
    pub fn name(self) -> &'static str {
        match self {
            Objective::Id => "id",
            Objective::Bc => "bc",
            Objective::FdI => "fd_i",
            Objective::FdE => "fd_e",
            Objective::Cont => "cont",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Representation {
    Id,
    Bc,
    FdI,
    FdE,
    Cont,
    PixelsAug,
    States,
    /// A frozen ImageNet ResNet-18 (timm's), on weights the user brings (`finetune.weights`).
    Imagenet,
    /// A frozen R3M ResNet-18, on weights the user brings (`finetune.weights`).
    R3m,
}

/// The width of the frozen encoders' features: the pretrained ones, and the brought ResNet-18.
pub const FEATURES: u32 = 64;
pub const RESNET_FEATURES: u32 = 512;

impl Representation {
    /// Whether the representation is a frozen network on weights the user brings.
    pub fn brings_weights(self) -> bool {
        matches!(self, Representation::Imagenet | Representation::R3m)
    }

    /// The width of the features the policy head reads, for a frozen encoder.
    pub fn feature_width(self) -> Option<u32> {
        match self {
            Representation::PixelsAug | Representation::States => None,
            r if r.brings_weights() => Some(RESNET_FEATURES),
            _ => Some(FEATURES),
        }
    }

    /// The pretraining objective behind a representation; none for the scratch baselines.
    pub fn encoder(self) -> Option<Objective> {
        Some(match self {
            Representation::Id => Objective::Id,
            Representation::Bc => Objective::Bc,
            Representation::FdI => Objective::FdI,
            Representation::FdE => Objective::FdE,
            Representation::Cont => Objective::Cont,
            Representation::PixelsAug
            | Representation::States
            | Representation::Imagenet
            | Representation::R3m => return None,
        })
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EnvName {
    Synthetic,
    PointMass,
    PickPlace,
    Door,
    MetaworldMl45,
    MetaworldR3m,
    Kitchen,
}

impl EnvName {
    /// Whether the first frame reveals the context (the paper's "inferrable": door and the
    /// Meta-World splits show which task it is); in the others it is latent.
    pub fn context_is_inferrable(self) -> bool {
        matches!(
            self,
            EnvName::Door | EnvName::MetaworldMl45 | EnvName::MetaworldR3m
        )
    }
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct EnvConfig {
    pub name: EnvName,
    pub image_size: u32,
    pub action_dim: u32,
    pub target_dim: u32,
    pub state_dim: u32,
    /// Which of a Meta-World split's five evaluation tasks the finetuning datasets use (the
    /// reference's `finetune_{I}`); 0 elsewhere.
    #[serde(default)]
    pub finetune_task: u32,
    /// Add the evaluation tasks to pretraining (the reference's `door-all` and `all` splits), for
    /// the in-distribution ablation; only for envs with held-out tasks.
    #[serde(default)]
    pub in_distribution: bool,
    /// Kitchen: subtasks count only in the context's order (D4RL accepts any order).
    #[serde(default)]
    pub ordered_success: bool,
    /// Kitchen: success reads the true state, not D4RL's noisy observation.
    #[serde(default)]
    pub noise_free_success: bool,
    /// Kitchen: standard deviation of Gaussian noise on the scripted demonstrator's actions.
    #[serde(default)]
    pub action_noise: f64,
    /// Cut every episode (generated and evaluated) to at most this many control steps; absent:
    /// the env's own length (point mass 100, Meta-World 249, kitchen 280). Only for shortened
    /// smoke runs of paper configs: it changes the data and the success rates.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub episode_steps: Option<usize>,
}

impl Default for EnvConfig {
    fn default() -> EnvConfig {
        EnvConfig {
            name: EnvName::PointMass,
            image_size: 84,
            action_dim: 2,
            target_dim: 2,
            state_dim: 2,
            finetune_task: 0,
            in_distribution: false,
            ordered_success: false,
            noise_free_success: false,
            action_noise: 0.0,
            episode_steps: None,
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PretrainConfig {
    pub objectives: Vec<Objective>,
    #[serde(default = "one_step")]
    pub nsteps: Vec<u32>,
    pub steps: u64,
    pub batch_size: u32,
    #[serde(default)]
    pub batch_overrides: BTreeMap<Objective, u32>,
    pub lr: f32,
    /// Steps between checkpoints, from which `idx run --resume` continues.
    #[serde(default = "thousand")]
    pub checkpoint_every: u64,
    /// Upload the pretraining set once into device arrays of this many observations and gather
    /// each batch inside an exported graph (`data::DeviceDataset`, `data::Gather`); absent:
    /// batches are sampled and copied from the host every step. `make export` exports the gather
    /// at this size.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub device_frames: Option<u32>,
}

fn thousand() -> u64 {
    1000
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct FinetuneConfig {
    pub representations: Vec<Representation>,
    /// Demonstrations per finetuning dataset that train the policy: the first `episodes` of the
    /// `data.finetune_episodes` generated (a nested, seeded subset).
    pub episodes: usize,
    pub steps: u64,
    /// Per-representation step counts, e.g. the kitchen's 30k for the scratch baselines
    /// (DESIGN.md §3: the reference's, where the paper says 10k everywhere).
    #[serde(default)]
    pub steps_overrides: BTreeMap<Representation, u64>,
    pub batch_size: u32,
    pub lr: f32,
    #[serde(default = "thousand")]
    pub checkpoint_every: u64,
    /// Widths at which `make export` also exports the finetuning head vmapped over that many
    /// independent heads (`idx bench heads`, batched sweeps).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub head_batches: Vec<u32>,
    /// How many heads one vmapped learner trains: 1 (never batch) or one of `head_batches`.
    /// Absent: chosen per device and shape by measuring a few train steps at each width
    /// (`run::heads`), the fastest per head.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub head_width: Option<u32>,
    /// Which finetuning datasets (indices below `data.finetune_seeds`) this run finetunes on; all
    /// of them when absent. A sweep gives each of its runs one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seeds: Option<Vec<usize>>,
    /// The ResNet-18 weights of `imagenet` and `r3m` (safetensors in torchvision's names; see the
    /// README's "Bring your own weights"): they cannot be downloaded here.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub weights: BTreeMap<Representation, std::path::PathBuf>,
}

impl FinetuneConfig {
    pub fn steps_for(&self, representation: Representation) -> u64 {
        self.steps_overrides
            .get(&representation)
            .copied()
            .unwrap_or(self.steps)
    }
}

/// The datasets a run generates (REFERENCE.md §2, the paper's Table 2).
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// Pretraining episodes, over `pretrain_episodes / episodes_per_context` contexts.
    pub pretrain_episodes: usize,
    #[serde(default = "one")]
    pub episodes_per_context: usize,
    /// Episodes generated per finetuning seed (one context each): the largest size of Table 2.
    pub finetune_episodes: usize,
    /// Contexts per finetuning dataset: 1 (point mass, pick-place: one goal) or, for Meta-World's
    /// task splits, one episode per task seed.
    #[serde(default = "one")]
    pub finetune_contexts: usize,
    /// Finetuning datasets, with dataset seeds 10⁶ + 0, 1, ….
    pub finetune_seeds: usize,
    /// Held-out contexts of the pretraining validation split (the reference's min(20, contexts)).
    #[serde(default = "twenty")]
    pub eval_contexts: usize,
    /// Train only on successful demonstrations; failures are always stored, flagged.
    #[serde(default)]
    pub success_only: bool,
    /// Pretrain on a seeded subset of this many of the pretraining set's episodes: the first N of
    /// a permutation fixed by the run seed, so a smaller cap's subset lies inside a larger one's.
    /// Absent: all of them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_episodes: Option<usize>,
    /// Pretraining sets with more pixel data than this (GB) are streamed from disk during training
    /// instead of being loaded into memory.
    #[serde(default = "eight")]
    pub in_memory_gb: f64,
    /// Kitchen: build the datasets from this imported store (`idx import kitchen`) by the
    /// reference's selection protocol instead of generating them with the demonstrator.
    #[serde(default)]
    pub import: Option<std::path::PathBuf>,
}

fn eight() -> f64 {
    8.0
}

fn one() -> usize {
    1
}

fn twenty() -> usize {
    20
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct EvalConfig {
    /// Environments stepped in lockstep, with one batched policy call per step.
    pub num_envs: u32,
    /// Rollouts per finetuned policy (the paper: 100, kitchen 50).
    #[serde(default = "hundred")]
    pub episodes: usize,
}

fn hundred() -> usize {
    100
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub name: String,
    #[serde(default)]
    pub seed: u64,
    pub env: EnvConfig,
    pub data: Option<DataConfig>,
    pub pretrain: Option<PretrainConfig>,
    pub finetune: Option<FinetuneConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub probe: Option<ProbeConfig>,
    pub eval: EvalConfig,
    #[serde(skip)]
    pub path: PathBuf,
}

/// The representation probes of REFERENCE.md §6: BC heads (MLP 256-256, dropout 0.1, tanh output)
/// that regress one representation, or the low-dimensional state, from another, on the pretraining
/// data; the metric is the last validation loss on `pretrain-eval`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeConfig {
    /// Pretraining episodes the probes train on (the first ones; the reference's 200).
    pub episodes: usize,
    pub steps: u64,
    pub batch_size: u32,
    pub lr: f32,
    #[serde(default = "thousand")]
    pub checkpoint_every: u64,
}

fn one_step() -> Vec<u32> {
    vec![1]
}

impl Config {
    pub fn load(path: &Path) -> Result<Config> {
        Config::load_with(path, &[])
    }

    /// Loads `path` with `--set` overrides applied; errors about an overridden key name its
    /// `--set`, and the others the file's line.
    pub fn load_with(path: &Path, overrides: &[Override]) -> Result<Config> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading config {}", path.display()))?;
        Config::parse_with(&text, path, overrides)
    }

    pub fn parse(text: &str, path: &Path) -> Result<Config> {
        Config::parse_with(text, path, &[])
    }

    pub fn parse_with(text: &str, path: &Path, overrides: &[Override]) -> Result<Config> {
        // The file alone first, so that its own mistakes point at its lines.
        let mut config: Config = serde_yaml::from_str(text).map_err(|e| yaml_error(path, e))?;
        if !overrides.is_empty() {
            overrides::check_distinct(overrides)?;
            let merged = overrides::apply::<Config>(text, path, overrides)?;
            config = serde_yaml::from_str(&merged).map_err(|e| yaml_error(path, e))?;
        }
        config.path = path.to_path_buf();
        config.validate(text, overrides)?;
        Ok(config)
    }

    fn validate(&self, text: &str, overrides: &[Override]) -> Result<()> {
        let fail = |key: &str, why: String| -> Result<()> {
            match overrides::set_by(overrides, key) {
                Some(item) => bail!("{}: {item}: `{key}` {why}", self.path.display()),
                None => bail!(
                    "{}:{}: `{key}` {why}",
                    self.path.display(),
                    line_of(text, key)
                ),
            }
        };
        let env = &self.env;
        if env.image_size < 32 {
            fail(
                "env.image_size",
                format!(
                    "is {}, but the conv encoder needs at least 32 px",
                    env.image_size
                ),
            )?;
        }
        let splits = [EnvName::MetaworldMl45, EnvName::MetaworldR3m];
        let tasks = match env.name {
            _ if splits.contains(&env.name) => 5,
            EnvName::Kitchen => 3,
            _ => 1,
        };
        if env.finetune_task >= tasks {
            fail(
                "env.finetune_task",
                format!(
                    "is {}, but {:?} has {tasks} finetuning task(s), numbered from 0",
                    env.finetune_task, env.name
                ),
            )?;
        }
        let kitchen_only = [
            ("env.ordered_success", env.ordered_success),
            ("env.noise_free_success", env.noise_free_success),
            ("env.action_noise", env.action_noise != 0.0),
        ];
        for (key, set) in kitchen_only {
            if set && env.name != EnvName::Kitchen {
                fail(
                    key,
                    format!(
                        "is set, but only the kitchen has it (env is {:?})",
                        env.name
                    ),
                )?;
            }
        }
        if env.episode_steps == Some(0) {
            fail("env.episode_steps", "must be at least 1".into())?;
        }
        if !(0.0..=1.0).contains(&env.action_noise) {
            fail(
                "env.action_noise",
                format!(
                    "is {}, expected a standard deviation in [0, 1]",
                    env.action_noise
                ),
            )?;
        }
        if self.data.as_ref().is_some_and(|d| d.import.is_some()) && env.name != EnvName::Kitchen {
            fail(
                "data.import",
                format!(
                    "is set, but only kitchen data is imported (env is {:?})",
                    env.name
                ),
            )?;
        }
        let held_out = [EnvName::Door, EnvName::Kitchen];
        if env.in_distribution && !splits.contains(&env.name) && !held_out.contains(&env.name) {
            fail(
                "env.in_distribution",
                format!(
                    "is set, but {:?} holds no tasks out of pretraining (its finetuning contexts \
                     are fresh draws from the pretraining distribution already); it applies to \
                     door, kitchen, metaworld_ml45 and metaworld_r3m",
                    env.name
                ),
            )?;
        }
        for (key, value) in [
            ("env.action_dim", env.action_dim),
            ("env.state_dim", env.state_dim),
        ] {
            if value == 0 {
                fail(key, "must be at least 1".into())?;
            }
        }
        if let Some(data) = &self.data {
            for (key, value) in [
                ("data.pretrain_episodes", data.pretrain_episodes),
                ("data.episodes_per_context", data.episodes_per_context),
                ("data.finetune_episodes", data.finetune_episodes),
                ("data.finetune_seeds", data.finetune_seeds),
                ("data.finetune_contexts", data.finetune_contexts),
                ("data.eval_contexts", data.eval_contexts),
                ("data.max_episodes", data.max_episodes.unwrap_or(1)),
            ] {
                if value == 0 {
                    fail(key, "must be at least 1".into())?;
                }
            }
            if !data
                .pretrain_episodes
                .is_multiple_of(data.episodes_per_context)
            {
                fail(
                    "data.episodes_per_context",
                    format!(
                        "is {}, which does not divide data.pretrain_episodes ({})",
                        data.episodes_per_context, data.pretrain_episodes
                    ),
                )?;
            }
            if !data
                .finetune_episodes
                .is_multiple_of(data.finetune_contexts)
            {
                fail(
                    "data.finetune_contexts",
                    format!(
                        "is {}, which does not divide data.finetune_episodes ({})",
                        data.finetune_contexts, data.finetune_episodes
                    ),
                )?;
            }
        }
        if self.eval.num_envs == 0 {
            fail("eval.num_envs", "must be at least 1".into())?;
        }
        if let Some(pretrain) = &self.pretrain {
            if pretrain.objectives.is_empty() {
                fail("pretrain.objectives", "is empty".into())?;
            }
            if pretrain.objectives.contains(&Objective::FdE)
                && (env.image_size < 24 || !env.image_size.is_multiple_of(4))
            {
                fail(
                    "env.image_size",
                    format!(
                        "is {}, but the FD-e decoder needs 4·s + 20 px",
                        env.image_size
                    ),
                )?;
            }
            if let Some(n) = pretrain.nsteps.iter().find(|&&n| n == 0 || n > 50) {
                fail(
                    "pretrain.nsteps",
                    format!("has {n}; n-step horizons must lie in 1..=50"),
                )?;
            }
            let batches = std::iter::once(pretrain.batch_size)
                .chain(pretrain.batch_overrides.values().copied());
            if batches.into_iter().any(|b| b < 2) {
                fail(
                    "pretrain.batch_size",
                    "must be at least 2 (InfoNCE needs negatives)".into(),
                )?;
            }
            check_schedule(&fail, "pretrain", pretrain.steps, pretrain.lr)?;
            if pretrain.checkpoint_every == 0 {
                fail("pretrain.checkpoint_every", "must be at least 1".into())?;
            }
            if pretrain.device_frames == Some(0) {
                fail("pretrain.device_frames", "must be at least 1".into())?;
            }
        }
        if let Some(finetune) = &self.finetune {
            if finetune.head_batches.iter().any(|&h| h < 2) {
                fail(
                    "finetune.head_batches",
                    "lists widths of at least 2 heads (1 is the plain head)".into(),
                )?;
            }
            for representation in &finetune.representations {
                if representation.brings_weights() && !finetune.weights.contains_key(representation)
                {
                    fail(
                        "finetune.representations",
                        format!(
                            "has {}, whose ResNet-18 weights cannot be downloaded here; give them \
                             as finetune.weights.{} (a safetensors file; README: Bring your own \
                             weights)",
                            crate::run::representation_name(*representation),
                            crate::run::representation_name(*representation)
                        ),
                    )?;
                }
            }
            if let Some(r) = finetune.weights.keys().find(|r| !r.brings_weights()) {
                fail(
                    "finetune.weights",
                    format!(
                        "has {}; only imagenet and r3m take brought weights",
                        crate::run::representation_name(*r)
                    ),
                )?;
            }
            if let Some(width) = finetune.head_width {
                if width != 1 && !finetune.head_batches.contains(&width) {
                    fail(
                        "finetune.head_width",
                        format!(
                            "is {width}; give 1 (no batching) or one of finetune.head_batches ({:?})",
                            finetune.head_batches
                        ),
                    )?;
                }
            }
            if finetune.batch_size == 0 {
                fail("finetune.batch_size", "must be at least 1".into())?;
            }
            check_schedule(&fail, "finetune", finetune.steps, finetune.lr)?;
            if finetune.checkpoint_every == 0 {
                fail("finetune.checkpoint_every", "must be at least 1".into())?;
            }
            if let Some(data) = &self.data {
                if let Some(seeds) = &finetune.seeds {
                    let mut sorted = seeds.clone();
                    sorted.sort_unstable();
                    sorted.dedup();
                    if seeds.is_empty() || sorted.len() != seeds.len() {
                        fail(
                            "finetune.seeds",
                            "must list distinct finetuning seeds".into(),
                        )?;
                    }
                    if let Some(s) = seeds.iter().find(|&&s| s >= data.finetune_seeds) {
                        fail(
                            "finetune.seeds",
                            format!(
                                "has {s}, but data.finetune_seeds is {} (seeds 0..{})",
                                data.finetune_seeds, data.finetune_seeds
                            ),
                        )?;
                    }
                }
                if finetune.episodes == 0 || finetune.episodes > data.finetune_episodes {
                    fail(
                        "finetune.episodes",
                        format!(
                            "is {}, but must lie in 1..={} (data.finetune_episodes)",
                            finetune.episodes, data.finetune_episodes
                        ),
                    )?;
                }
            }
        }
        if let Some(probe) = &self.probe {
            if self.pretrain.is_none() {
                fail(
                    "probe",
                    "needs a pretrain section: probes read the pretrained encoders".into(),
                )?;
            }
            if probe.episodes == 0 || probe.batch_size == 0 || probe.checkpoint_every == 0 {
                fail(
                    "probe",
                    "episodes, batch_size and checkpoint_every must be at least 1".into(),
                )?;
            }
            check_schedule(&fail, "probe", probe.steps, probe.lr)?;
        }
        if self.eval.episodes == 0 {
            fail("eval.episodes", "must be at least 1".into())?;
        }
        Ok(())
    }

    /// The shape sets this config's stages need; jax_export/shapes.py derives the same list.
    pub fn shape_keys(&self) -> Vec<ShapeKey> {
        let env = &self.env;
        let infer = self.eval.num_envs;
        let key = |objective: &str, image, target, state, nstep, batch| ShapeKey {
            objective: objective.into(),
            image_size: image,
            action_dim: env.action_dim,
            target_dim: target,
            state_dim: state,
            nstep,
            batch,
            infer_batch: infer,
            heads: 1,
            frames: 0,
        };
        let mut keys = Vec::new();
        if let Some(pretrain) = &self.pretrain {
            for objective in &pretrain.objectives {
                let batch = *pretrain
                    .batch_overrides
                    .get(objective)
                    .unwrap_or(&pretrain.batch_size);
                for &nstep in &pretrain.nsteps {
                    // Cont sees no action, so one graph serves every horizon.
                    let n = if *objective == Objective::Cont {
                        1
                    } else {
                        nstep
                    };
                    keys.push(key(
                        objective.name(),
                        env.image_size,
                        env.target_dim,
                        0,
                        n,
                        batch,
                    ));
                }
            }
            // One gather per batch layout of the pretraining stages (deduplicated below).
            let gathers: Vec<ShapeKey> = keys.iter().filter_map(|k| self.gather_key(k)).collect();
            keys.extend(gathers);
        }
        if let Some(finetune) = &self.finetune {
            let batch = finetune.batch_size;
            for representation in &finetune.representations {
                let Some(width) = representation.feature_width() else {
                    keys.push(match representation {
                        Representation::PixelsAug => {
                            key("pixels_aug", env.image_size, 0, 0, 1, batch)
                        }
                        _ => key("states", 0, 0, env.state_dim, 1, batch),
                    });
                    continue;
                };
                keys.push(key("finetune_bc", 0, 0, width, 1, batch));
                for &heads in &finetune.head_batches {
                    keys.push(ShapeKey {
                        heads,
                        ..key("finetune_bc", 0, 0, width, 1, batch)
                    });
                }
                if representation.brings_weights() {
                    keys.push(resnet_key(env.image_size, infer));
                }
            }
        }
        if let (Some(probe), Some(pretrain)) = (&self.probe, &self.pretrain) {
            // Regressions between the 64-d features and the state, each way (ProbePair).
            let batch = probe.batch_size;
            let head = |input: u32, output: u32| ShapeKey {
                action_dim: output,
                ..key("finetune_bc", 0, 0, input, 1, batch)
            };
            let states = |output: u32| ShapeKey {
                action_dim: output,
                ..key("states", 0, 0, env.state_dim, 1, batch)
            };
            if !pretrain.objectives.is_empty() {
                keys.extend([head(64, 64), head(64, env.state_dim), states(64)]);
            }
            keys.push(states(env.state_dim));
        }
        keys.sort_by_key(|k| k.key());
        keys.dedup();
        keys
    }

    /// The device-resident sampler's gather for a pretraining stage's batch layout, when
    /// `pretrain.device_frames` asks for one.
    pub fn gather_key(&self, pretrain_key: &ShapeKey) -> Option<ShapeKey> {
        let frames = self.pretrain.as_ref()?.device_frames?;
        Some(ShapeKey {
            objective: "gather".into(),
            state_dim: 0,
            infer_batch: 0,
            heads: 1,
            frames,
            ..pretrain_key.clone()
        })
    }

    /// The shape set of the frozen ResNet-18 behind `imagenet` and `r3m`.
    pub fn resnet_key(&self) -> ShapeKey {
        resnet_key(self.env.image_size, self.eval.num_envs)
    }

    /// The finetuning datasets (seed indices) this run finetunes on.
    pub fn finetune_seed_indices(&self) -> Vec<usize> {
        let all = self.data.as_ref().map_or(0, |d| d.finetune_seeds);
        match self.finetune.as_ref().and_then(|f| f.seeds.clone()) {
            Some(seeds) => seeds,
            None => (0..all).collect(),
        }
    }

    /// The pretraining shape set of one objective at its first n-step horizon.
    pub fn pretrain_key(&self, objective: Objective) -> Result<ShapeKey> {
        let nstep = self.pretrain.as_ref().map(|p| p.nsteps[0]).unwrap_or(1);
        let nstep = if objective == Objective::Cont {
            1
        } else {
            nstep
        };
        self.shape_keys()
            .into_iter()
            .find(|k| k.objective == objective.name() && k.nstep == nstep)
            .with_context(|| {
                format!(
                    "{} does not pretrain {} (see pretrain.objectives)",
                    self.path.display(),
                    objective.name()
                )
            })
    }
}

fn check_schedule(
    fail: &dyn Fn(&str, String) -> Result<()>,
    section: &str,
    steps: u64,
    lr: f32,
) -> Result<()> {
    if steps == 0 {
        fail(&format!("{section}.steps"), "must be at least 1".into())?;
    }
    if !(lr.is_finite() && lr > 0.0 && lr <= 1.0) {
        fail(
            &format!("{section}.lr"),
            format!("is {lr}, but must lie in (0, 1]"),
        )?;
    }
    Ok(())
}

/// A YAML parse error (unknown key, wrong type) as `file:line:column: message`.
pub(crate) fn yaml_error(path: &Path, e: serde_yaml::Error) -> anyhow::Error {
    let at = e
        .location()
        .map(|l| format!(":{}:{}", l.line(), l.column()))
        .unwrap_or_default();
    anyhow::anyhow!("{}{at}: {e}", path.display())
}

/// The 1-based line of a dotted key such as `pretrain.lr`: its last part, after its section's line.
pub(crate) fn line_of(text: &str, dotted: &str) -> usize {
    let mut from = 0;
    let mut line = 0;
    for part in dotted.split('.') {
        let hit = text.lines().enumerate().skip(from).find(|(_, l)| {
            let trimmed = l.trim_start();
            trimmed.starts_with(&format!("{part}:")) && !trimmed.starts_with('#')
        });
        match hit {
            Some((i, _)) => {
                from = i + 1;
                line = i + 1;
            }
            None => break,
        }
    }
    line.max(1)
}

/// The frozen ResNet-18's shape set: pixels in, 512-d features out, no training.
fn resnet_key(image_size: u32, infer_batch: u32) -> ShapeKey {
    ShapeKey {
        objective: "resnet18".into(),
        image_size,
        action_dim: 0,
        target_dim: 0,
        state_dim: 0,
        nstep: 1,
        batch: 0,
        infer_batch,
        heads: 1,
        frames: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMOKE: &str = "\
name: smoke
env:
  name: synthetic
  image_size: 32
  action_dim: 2
  target_dim: 2
  state_dim: 2
pretrain:
  objectives: [id, cont]
  nsteps: [1, 2]
  steps: 300
  batch_size: 16
  lr: 1.0e-2
finetune:
  representations: [id, states]
  episodes: 2
  steps: 300
  batch_size: 16
  lr: 1.0e-2
eval:
  num_envs: 4
";

    #[test]
    fn shipped_configs_parse() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            Config::load(&path).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
        }
    }

    fn parse(text: &str) -> Result<Config> {
        Config::parse(text, Path::new("test.yaml"))
    }

    fn with_sets(sets: &[&str]) -> Result<Config> {
        let overrides: Vec<Override> = sets.iter().map(|s| s.parse().unwrap()).collect();
        Config::parse_with(SMOKE, Path::new("test.yaml"), &overrides)
    }

    #[test]
    fn overrides_set_values_like_the_file() {
        let config = with_sets(&[
            "pretrain.steps=7",
            "finetune.lr=2.5e-3",
            "env.image_size=48",
        ])
        .unwrap();
        assert_eq!(config.pretrain.as_ref().unwrap().steps, 7);
        assert_eq!(config.finetune.as_ref().unwrap().lr, 2.5e-3);
        assert_eq!(config.env.image_size, 48);
        // The resolved config (what a run directory records) carries the overridden values.
        let resolved = serde_yaml::to_string(&config).unwrap();
        assert!(resolved.contains("steps: 7"), "{resolved}");
    }

    #[test]
    fn a_bad_override_names_its_key() {
        let err = format!("{:#}", with_sets(&["pretrain.stepz=7"]).unwrap_err());
        assert!(
            err.contains("--set pretrain.stepz=7") && err.contains("stepz"),
            "{err}"
        );
        let err = format!("{:#}", with_sets(&["pretrain.steps=many"]).unwrap_err());
        assert!(
            err.contains("--set pretrain.steps=many") && err.contains("invalid"),
            "{err}"
        );
        let err = format!("{:#}", with_sets(&["env.image_size=16"]).unwrap_err());
        assert!(
            err.contains("--set env.image_size=16") && err.contains("32 px"),
            "{err}"
        );
        let err = format!("{:#}", with_sets(&["env.image_size.x=1"]).unwrap_err());
        assert!(err.contains("`env.image_size` is not a section"), "{err}");
        let err = format!("{:#}", with_sets(&["seed=1", "seed=2"]).unwrap_err());
        assert!(err.contains("set twice"), "{err}");
    }

    #[test]
    fn smoke_config_parses() {
        let config = parse(SMOKE).unwrap();
        assert_eq!(config.env.image_size, 32);
        assert!(config
            .shape_keys()
            .iter()
            .any(|k| k.key() == "id-px32-a2-t2-s0-n2-b16-k4"));
    }

    #[test]
    fn unknown_key_names_file_and_line() {
        let text = SMOKE.replace(
            "  lr: 1.0e-2\nfinetune:",
            "  lr: 1.0e-2\n  learning_rte: 3\nfinetune:",
        );
        let err = format!("{:#}", parse(&text).unwrap_err());
        assert!(err.contains("test.yaml:"), "{err}");
        assert!(err.contains("learning_rte"), "{err}");
    }

    #[test]
    fn wrong_type_is_refused() {
        let text = SMOKE.replace("image_size: 32", "image_size: big");
        let err = format!("{:#}", parse(&text).unwrap_err());
        let line = text
            .lines()
            .position(|l| l.contains("image_size: big"))
            .unwrap()
            + 1;
        assert!(err.contains(&format!("test.yaml:{line}:")), "{err}");
        assert!(err.contains("env.image_size"), "{err}");
    }

    #[test]
    fn out_of_range_value_names_key_and_line() {
        let text = SMOKE.replace("  lr: 1.0e-2\nfinetune:", "  lr: -1.0\nfinetune:");
        let err = format!("{:#}", parse(&text).unwrap_err());
        let line = text.lines().position(|l| l == "  lr: -1.0").unwrap() + 1;
        assert!(
            err.contains(&format!("test.yaml:{line}: `pretrain.lr`")),
            "{err}"
        );
    }

    #[test]
    fn brought_weights_must_be_named() {
        let text = SMOKE.replace(
            "  representations: [id, states]",
            "  representations: [id, imagenet]",
        );
        let err = format!("{:#}", parse(&text).unwrap_err());
        let line = text
            .lines()
            .position(|l| l.contains("[id, imagenet]"))
            .unwrap()
            + 1;
        assert!(
            err.contains(&format!(
                "test.yaml:{line}: `finetune.representations` has imagenet"
            )) && err.contains("finetune.weights.imagenet"),
            "{err}"
        );
        let named = text.replace(
            "  representations: [id, imagenet]",
            "  representations: [id, imagenet]\n  weights: {imagenet: w.safetensors}",
        );
        let config = parse(&named).unwrap();
        assert!(config
            .shape_keys()
            .iter()
            .any(|k| k.key() == "resnet18-px32-a0-t0-s0-n1-b0-k4"));
        let wrong = named.replace("{imagenet: w.safetensors}", "{imagenet: w, id: x}");
        let err = format!("{:#}", parse(&wrong).unwrap_err());
        assert!(
            err.contains("only imagenet and r3m take brought weights"),
            "{err}"
        );
    }

    #[test]
    fn a_head_width_must_be_exported() {
        let text = SMOKE.replace(
            "  representations: [id, states]",
            "  representations: [id, states]\n  head_batches: [4]\n  head_width: 8",
        );
        let err = format!("{:#}", parse(&text).unwrap_err());
        let line = text.lines().position(|l| l == "  head_width: 8").unwrap() + 1;
        assert!(
            err.contains(&format!("test.yaml:{line}: `finetune.head_width` is 8")),
            "{err}"
        );
        assert!(parse(&text.replace("head_width: 8", "head_width: 4")).is_ok());
    }

    #[test]
    fn kitchen_switches_belong_to_the_kitchen() {
        let text = SMOKE.replace(
            "  image_size: 32",
            "  image_size: 32\n  ordered_success: true",
        );
        let err = format!("{:#}", parse(&text).unwrap_err());
        assert!(
            err.contains("`env.ordered_success` is set, but only the kitchen"),
            "{err}"
        );
    }

    #[test]
    fn in_distribution_needs_held_out_tasks() {
        let text = SMOKE.replace(
            "  image_size: 32",
            "  image_size: 32\n  in_distribution: true",
        );
        let err = format!("{:#}", parse(&text).unwrap_err());
        assert!(err.contains("`env.in_distribution`"), "{err}");
    }

    #[test]
    fn a_finetuning_task_must_exist_in_its_split() {
        let text = SMOKE.replace("  image_size: 32", "  image_size: 32\n  finetune_task: 1");
        let err = format!("{:#}", parse(&text).unwrap_err());
        let line = text
            .lines()
            .position(|l| l == "  finetune_task: 1")
            .unwrap()
            + 1;
        assert!(
            err.contains(&format!("test.yaml:{line}: `env.finetune_task`")),
            "{err}"
        );
    }
}
