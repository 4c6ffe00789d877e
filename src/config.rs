//! Run configs (`configs/*.yaml`): the schema, with unknown keys refused, and loading with `--set`
//! overrides (`overrides`). The rules a config's values must meet are in `validate`, and the
//! exported graphs a config needs in `graph_plan`.

use crate::artifacts::{Artifacts, DEFAULT_CROP_PAD};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod domain;
mod graph_plan;
mod overrides;
mod validate;
pub use domain::{EnvName, Objective, Representation, FEATURES, RESNET_FEATURES};
pub use overrides::{is_dotted_key, run_name, Override};

/// A config's YAML text with `overrides` applied, each checked against the schema as it is set.
pub fn apply_overrides(text: &str, path: &Path, overrides: &[Override]) -> Result<String> {
    overrides::apply::<Config>(text, path, overrides)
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
    /// The random crop of the objectives that crop (ID, BC, FD-i, Cont); FD-e never crops, and
    /// Pixels+Aug keeps the reference's crop.
    #[serde(default, skip_serializing_if = "CropConfig::is_reference")]
    pub crop: CropConfig,
    /// Objectives whose encoder is not trained here but taken from an idx checkpoint directory
    /// (a pretraining stage's, or one `idx import-checkpoint` made from a reference checkpoint),
    /// e.g. `{id: ckpt/id}`. The stage's `steps` do not apply; its probe and every finetuning
    /// stage use the checkpoint's encoder. Relative paths are from the working directory.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub from_checkpoint: BTreeMap<Objective, PathBuf>,
}

/// `pretrain.crop`: the reference crops o and o' independently after an 8 px edge pad. `pad: 0`
/// turns crops off; `shared: true` draws one crop for both frames (the reference's `single_aug`,
/// off there by default), which only ID and FD-i can use.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(deny_unknown_fields)]
pub struct CropConfig {
    #[serde(default = "reference_crop_pad")]
    pub pad: u32,
    #[serde(default)]
    pub shared: bool,
}

impl Default for CropConfig {
    fn default() -> CropConfig {
        CropConfig {
            pad: DEFAULT_CROP_PAD,
            shared: false,
        }
    }
}

impl CropConfig {
    pub fn is_reference(&self) -> bool {
        *self == CropConfig::default()
    }

    /// `crop8`, `crop0`, `crop8s`: the crop in a sweep run's name.
    pub fn label(&self) -> String {
        format!("crop{}{}", self.pad, if self.shared { "s" } else { "" })
    }
}

fn reference_crop_pad() -> u32 {
    DEFAULT_CROP_PAD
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
    /// (docs/reference.md §10: the reference's, where the paper says 10k everywhere).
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
    /// README's "Bring your own weights"): idx does not bundle them; bring them.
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

/// The datasets a run generates (docs/reference.md §2, the paper's Table 2).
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
    /// Store generated frames zstd-compressed (lossless; src/data/compressed.rs), or raw `.npy`
    /// (false), which numpy can memory-map. Either reads back the same arrays.
    #[serde(default = "yes")]
    pub compress: bool,
}

fn yes() -> bool {
    true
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
    /// Videos of each finetuned policy's first `videos` successful and first `videos` failed
    /// rollouts, from the camera frames the pixel policies see (H.264 MP4 through ffmpeg); 0 for none.
    #[serde(default = "two_videos")]
    pub videos: usize,
}

fn two_videos() -> usize {
    2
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
    /// Always written into a run's resolved config, so that a run directory says how its frames
    /// were drawn (and one from before the reference's rendering was the default is refused).
    #[serde(default)]
    pub render: RenderConfig,
    #[serde(default)]
    pub log: LogConfig,
    #[serde(skip)]
    pub path: PathBuf,
}

/// What a run writes besides its results.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LogConfig {
    /// TensorBoard event files beside every stage's train.csv and val.csv, and the evaluation's
    /// success rate, so that `tensorboard --logdir runs/` shows a sweep.
    #[serde(default = "yes")]
    pub tensorboard: bool,
}

impl Default for LogConfig {
    fn default() -> Self {
        LogConfig { tensorboard: true }
    }
}

/// How frames are drawn, where a faster way gives other pixels. The default draws exactly the
/// reference's frames: MuJoCo's own rendering defaults (shadows, reflections, the model's
/// multisampling), as dm_control, mujoco-py, Meta-World and gymnasium-robotics draw them
/// (docs/deviations.md, "Rendering").
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RenderConfig {
    /// Draw without shadows, reflections and multisampling: 10-30x fewer render-seconds per
    /// frame on a CPU's llvmpipe, and other pixels (a mean difference of 14-26 of 255 per value);
    /// for CPU-scale studies and tests, not for comparing against the paper.
    #[serde(default)]
    pub fast: bool,
    /// Meta-World: draw only the kept 120×120 window of the 320×240 frame, through a shifted
    /// viewport. Faster, but a few pixels per frame differ from the full frame's (mostly by one
    /// level), so it changes the data; for throughput studies, not the paper's configs.
    #[serde(default)]
    pub crop_viewport: bool,
}

impl RenderConfig {
    /// How frames were drawn, as an imported store records it.
    pub fn label(&self) -> &'static str {
        match (self.fast, self.crop_viewport) {
            (true, false) => "fast",
            (true, true) => "fast, crop_viewport",
            (false, false) => "mujoco_defaults",
            (false, true) => "mujoco_defaults, crop_viewport",
        }
    }

    /// The rendering's part of a shared stage's key. Each setting keeps the text it had when
    /// `render.mujoco_defaults: true` chose the reference's rendering and the fast one was the
    /// default, so datasets drawn before keep their names and are found again.
    pub fn key(&self) -> String {
        match (self.fast, self.crop_viewport) {
            (true, false) => String::new(),
            (true, true) => r#"{"crop_viewport":true}"#.into(),
            (false, crop) => format!(r#"{{"crop_viewport":{crop},"mujoco_defaults":true}}"#),
        }
    }
}

impl EnvName {
    /// The Meta-World envs (one task or a split), which render a crop of a larger frame.
    pub fn is_metaworld(self) -> bool {
        matches!(
            self,
            EnvName::PickPlace | EnvName::Door | EnvName::MetaworldMl45 | EnvName::MetaworldR3m
        )
    }
}

/// The representation probes of docs/reference.md §6: BC heads (MLP 256-256, dropout 0.1, tanh output)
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

    /// Loads a config and its artifacts, checking that every graph it needs was exported, before
    /// any other work starts.
    pub fn open(
        path: &Path,
        overrides: &[Override],
        artifacts_dir: &Path,
    ) -> Result<(Config, Artifacts)> {
        let config = Config::load_with(path, overrides)?;
        let artifacts = Artifacts::open(artifacts_dir)?;
        config.check_exported(&artifacts).with_context(|| {
            format!(
                "{} needs a graph that is not exported",
                config.path.display()
            )
        })?;
        Ok((config, artifacts))
    }

    /// Every shape set the config needs is in the manifest (the error says how to export it).
    pub fn check_exported(&self, artifacts: &Artifacts) -> Result<()> {
        for key in self.shape_keys() {
            artifacts.shape_set(&key)?;
        }
        Ok(())
    }

    /// Where the config's run lives unless `--out` says otherwise: `runs/<name>`, with the
    /// `--set` overrides it was loaded with in the name ([`overrides::run_name`]).
    pub fn default_run_dir(&self, overrides: &[Override]) -> PathBuf {
        Path::new("runs").join(overrides::run_name(&self.name, overrides))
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
    fn the_crop_reaches_the_shape_keys_of_the_objectives_that_crop() {
        let keys = |sets: &[&str]| -> Vec<String> {
            let config = with_sets(sets).unwrap();
            config.shape_keys().iter().map(|k| k.key()).collect()
        };
        let reference = keys(&[]);
        assert!(reference.iter().all(|k| !k.contains("-c")), "{reference:?}");
        let padded = keys(&[
            "pretrain.objectives=[id, bc, fd_i, fd_e, cont]",
            "finetune.representations=[id, pixels_aug]",
            "pretrain.crop.pad=4",
        ]);
        for objective in ["id", "bc", "fd_i", "cont"] {
            let prefix = format!("{objective}-");
            assert!(
                padded
                    .iter()
                    .any(|k| k.starts_with(&prefix) && k.ends_with("-c4")),
                "{objective}: {padded:?}"
            );
        }
        // FD-e never crops, and Pixels+Aug keeps its own crop.
        for objective in ["fd_e-", "pixels_aug-"] {
            let key = padded.iter().find(|k| k.starts_with(objective));
            assert!(key.is_some_and(|k| !k.contains("-c")), "{padded:?}");
        }
        let shared = keys(&["pretrain.objectives=[id, bc]", "pretrain.crop.shared=true"]);
        assert!(shared
            .iter()
            .any(|k| k.starts_with("id-") && k.ends_with("-c8s")));
        // BC sees one frame: a shared crop is the reference's graph.
        assert!(shared
            .iter()
            .any(|k| k.starts_with("bc-") && !k.contains("-c")));
        let err = format!(
            "{:#}",
            with_sets(&[
                "pretrain.objectives=[id, cont]",
                "pretrain.crop.shared=true"
            ])
            .unwrap_err()
        );
        assert!(
            err.contains("pretrain.crop.shared") && err.contains("cont"),
            "{err}"
        );
        let err = format!("{:#}", with_sets(&["pretrain.crop.pad=20"]).unwrap_err());
        assert!(
            err.contains("pretrain.crop.pad") && err.contains("half"),
            "{err}"
        );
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
    fn the_cropped_viewport_is_for_metaworld_and_is_recorded() {
        let err = format!(
            "{:#}",
            with_sets(&["render.crop_viewport=true"]).unwrap_err()
        );
        assert!(
            err.contains("--set render.crop_viewport=true") && err.contains("Meta-World"),
            "{err}"
        );
        let text = SMOKE.replace("synthetic", "pick_place");
        let plain = parse(&text).unwrap();
        let resolved = serde_yaml::to_string(&plain).unwrap();
        assert!(resolved.contains("crop_viewport: false"), "{resolved}");
        let overrides = ["render.crop_viewport=true".parse().unwrap()];
        let config = Config::parse_with(&text, Path::new("test.yaml"), &overrides).unwrap();
        assert!(config.render.crop_viewport);
        let resolved = serde_yaml::to_string(&config).unwrap();
        assert!(resolved.contains("crop_viewport: true"), "{resolved}");
    }

    #[test]
    fn an_encoder_from_a_checkpoint_must_be_pretrained_and_exist() {
        let err = format!(
            "{:#}",
            with_sets(&["pretrain.from_checkpoint={fd_e: /nowhere}"]).unwrap_err()
        );
        assert!(
            err.contains("pretrain.from_checkpoint.fd_e") && err.contains("pretrain.objectives"),
            "{err}"
        );
        let err = format!(
            "{:#}",
            with_sets(&["pretrain.from_checkpoint={id: /nowhere}"]).unwrap_err()
        );
        assert!(
            err.contains("/nowhere") && err.contains("idx import-checkpoint"),
            "{err}"
        );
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
