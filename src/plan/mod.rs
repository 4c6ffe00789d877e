//! `idx plan CONFIG|SWEEP`: what a run or a sweep will do, and how long it should take on a device.
//!
//! The work is counted from the config exactly as `idx run` lays it out: the datasets to generate
//! (episodes, env-steps, frames), each training stage's steps and batch (pretraining, finetuning
//! heads, probes), the frames encoded into frozen features, and the evaluation rollouts. A sweep's
//! shared datasets, encoders and probes are counted once, by the keys its runs share them under.
//! Each part's time comes from a rate measured on the device (`rates`), so an estimate is counts
//! divided by rates; start-up, compilation (cached) and writing files are not in it.

mod memory;
pub(crate) mod rates;
mod start;

use crate::artifacts::{Artifacts, ShapeKey};
use crate::config::{Config, Objective, Override, Representation};
use crate::runtime::Device;
use anyhow::{Context, Result};
use std::collections::BTreeSet;
use std::io::Write;
use std::path::Path;

pub use memory::StageMemory;
pub use rates::{EnvLoad, Rates};
pub use start::{before_start, Start};

/// One piece of work of a run, in the units its rate is measured in.
#[derive(Clone, Debug, PartialEq)]
pub enum Work {
    /// Expert episodes stepped and rendered into a dataset, and the frames it stores.
    Generate {
        load: EnvLoad,
        env_steps: u64,
        frames: u64,
    },
    /// Train steps of one exported shape set.
    Train { shape: ShapeKey, steps: u64 },
    /// Frames through a frozen encoder's `encode` graph, in calls of its inference batch.
    Encode { shape: ShapeKey, calls: u64 },
    /// Policy rollouts: env-steps of lockstep environments, and one policy call per step of the
    /// lockstep group through each of `policy`'s graphs.
    Rollout {
        load: EnvLoad,
        episodes: u64,
        env_steps: u64,
        calls: u64,
        policy: Vec<(ShapeKey, &'static str)>,
    },
}

/// A named piece of work, with the key under which a sweep's runs would share it.
#[derive(Clone, Debug)]
pub struct Part {
    pub stage: &'static str,
    /// The dataset, objective or representation it belongs to.
    pub name: String,
    pub what: String,
    pub work: Work,
    pub shared_as: Option<String>,
}

/// Everything one run does, in order.
pub fn parts_of(config: &Config) -> Result<Vec<Part>> {
    let setup = crate::envs::setup(&config.env, (&config.render).into())?;
    let data = config
        .data
        .as_ref()
        .with_context(|| format!("{}: a run needs a `data` section", config.path.display()))?;
    let threads = crate::envs::default_threads();
    let steps = setup.max_steps as u64;
    let mut parts = Vec::new();
    let mut dataset_names = std::collections::BTreeMap::new();
    if data.import.is_none() {
        for plan in crate::data::plans(
            data,
            config.seed,
            &*setup.context_of,
            &*setup.finetune_context_of,
        ) {
            if config.pretrain.is_none() && plan.name.starts_with("pretrain") {
                continue;
            }
            let shared = crate::run::shared_dataset(config, &plan)?;
            dataset_names.insert(plan.name.clone(), shared.clone());
            parts.push(Part {
                stage: "generate",
                name: plan.name.clone(),
                what: format!("{}: {} episodes", plan.name, plan.episodes.len()),
                work: Work::Generate {
                    load: EnvLoad::generation(config, threads),
                    env_steps: plan.episodes.len() as u64 * steps,
                    frames: plan.episodes.len() as u64 * (steps + 1),
                },
                shared_as: Some(format!("data {shared}")),
            });
        }
    }
    let keys = config.shape_keys();
    if let Some(pretrain) = &config.pretrain {
        let name = |set: &str| dataset_names.get(set).map(std::ffi::OsStr::new);
        let stage_key =
            crate::run::shared_pretrain_key(config, name("pretrain"), name("pretrain-eval"))?;
        for key in keys
            .iter()
            .filter(|k| Objective::from_name(&k.objective).is_some())
        {
            parts.push(Part {
                stage: "pretrain",
                name: format!("{}-n{}", key.objective, key.nstep),
                what: format!("{} n={}: batch {}", key.objective, key.nstep, key.batch),
                work: Work::Train {
                    shape: key.clone(),
                    // An encoder from a checkpoint trains no steps here.
                    steps: Objective::from_name(&key.objective)
                        .filter(|o| pretrain.from_checkpoint.contains_key(o))
                        .map_or(pretrain.steps, |_| 0),
                },
                shared_as: Some(format!("pretrain {stage_key} {}", key.key())),
            });
        }
        if let Some(probe) = &config.probe {
            let objectives = &pretrain.objectives;
            parts.extend(probe_parts(
                config, probe, objectives, &keys, &stage_key, steps,
            )?);
        }
    }
    if let Some(finetune) = &config.finetune {
        parts.extend(finetune_parts(config, finetune, &keys, steps, threads)?);
    }
    Ok(parts)
}

/// The probes (run/probe.rs): each encoder's features of the probe and validation episodes, and
/// a head for every ordered pair of sides (the state and each encoder).
fn probe_parts(
    config: &Config,
    probe: &crate::config::ProbeConfig,
    objectives: &[Objective],
    keys: &[ShapeKey],
    stage_key: &str,
    steps: u64,
) -> Result<Vec<Part>> {
    let mut objectives = objectives.to_vec();
    objectives.dedup();
    let mut parts = Vec::new();
    let sides = objectives.len() + 1;
    let state = config.env.state_dim;
    for objective in &objectives {
        let encoder = config.pretrain_key(*objective)?;
        let episodes = probe.episodes + validation_episodes(config);
        parts.push(Part {
            stage: "probe",
            name: objective.name().to_string(),
            what: format!("{} features of {episodes} episodes", objective.name()),
            work: Work::Encode {
                calls: calls(episodes as u64 * (steps + 1), encoder.infer_batch),
                shape: encoder,
            },
            shared_as: Some(format!(
                "probe {stage_key} {:?} encode {}",
                probe,
                objective.name()
            )),
        });
    }
    // Every ordered pair of sides (the state and each encoder): feature → feature,
    // feature → state, state → feature, state → state.
    let head = |input: u32, output: u32, objective: &str| {
        keys.iter()
            .find(|k| {
                k.objective == objective
                    && k.state_dim == input
                    && k.action_dim == output
                    && k.batch == probe.batch_size
                    && k.heads == 1
            })
            .cloned()
            .with_context(|| format!("no probe shape set {objective} {input}→{output}"))
    };
    let r = (sides - 1) as u64;
    for (count, shape, what) in [
        (
            r * r,
            head(64, 64, "finetune_bc")?,
            "representation → representation",
        ),
        (r, head(64, state, "finetune_bc")?, "representation → state"),
        (r, head(state, 64, "states")?, "state → representation"),
        (1, head(state, state, "states")?, "state → state"),
    ] {
        if count == 0 {
            continue;
        }
        parts.push(Part {
            stage: "probe",
            name: what.to_string(),
            what: format!("{count} × {what}: batch {}", probe.batch_size),
            work: Work::Train {
                shape,
                steps: count * probe.steps,
            },
            shared_as: Some(format!("probe {stage_key} {:?} {what}", probe)),
        });
    }
    Ok(parts)
}

/// Each representation's heads (one per finetuning seed): the features of their demos, their
/// train steps, and their evaluation rollouts.
fn finetune_parts(
    config: &Config,
    finetune: &crate::config::FinetuneConfig,
    keys: &[ShapeKey],
    steps: u64,
    threads: usize,
) -> Result<Vec<Part>> {
    let mut parts = Vec::new();
    let infer = config.eval.num_envs;
    let heads = config.finetune_seed_indices().len() as u64;
    let eval_load = EnvLoad::evaluation(config, threads);
    for &representation in &finetune.representations {
        let shape = head_shape(config, keys, representation)?;
        let encoder = match representation.encoder() {
            Some(objective) => Some(config.pretrain_key(objective)?),
            None if representation.brings_weights() => Some(config.resnet_key()),
            None => None,
        };
        let name = representation.name();
        if let Some(encoder) = &encoder {
            let episodes = finetune.episodes as u64 * heads;
            parts.push(Part {
                stage: "finetune",
                name: name.to_string(),
                what: format!("{name}: features of {episodes} demos"),
                work: Work::Encode {
                    shape: encoder.clone(),
                    calls: calls(episodes * (steps + 1), encoder.infer_batch),
                },
                shared_as: None,
            });
        }
        parts.push(Part {
            stage: "finetune",
            name: name.to_string(),
            what: format!("{name}: {heads} heads, batch {}", finetune.batch_size),
            work: Work::Train {
                shape: shape.clone(),
                steps: heads * finetune.steps_for(representation),
            },
            shared_as: None,
        });
        if !config.env.name.has_simulator() {
            // Evaluated offline: one pass over the validation split, no rollouts.
            continue;
        }
        let episodes = heads * config.eval.episodes as u64;
        let mut policy: Vec<(ShapeKey, &'static str)> = encoder
            .map(|e| {
                (
                    ShapeKey {
                        infer_batch: infer,
                        ..e
                    },
                    "encode",
                )
            })
            .into_iter()
            .collect();
        policy.push((shape, "act"));
        parts.push(Part {
            stage: "evaluate",
            name: name.to_string(),
            what: format!("{name}: {episodes} rollouts of ≤{steps} steps on {infer} envs"),
            work: Work::Rollout {
                load: eval_load.clone(),
                episodes,
                env_steps: episodes * steps,
                calls: episodes.div_ceil(infer.max(1) as u64) * steps,
                policy,
            },
            shared_as: None,
        });
    }
    Ok(parts)
}

/// Calls of an inference graph of batch `batch` for `rows` rows.
fn calls(rows: u64, batch: u32) -> u64 {
    rows.div_ceil(batch.max(1) as u64)
}

/// Episodes of the pretraining validation split (`data::split`'s).
fn validation_episodes(config: &Config) -> usize {
    let Some(data) = &config.data else { return 0 };
    let contexts = data.pretrain_episodes / data.episodes_per_context.max(1);
    contexts.min(data.eval_contexts) * (data.episodes_per_context / 2).max(1)
}

/// The shape set a representation's policy head trains and acts with (one head, unbatched).
fn head_shape(
    config: &Config,
    keys: &[ShapeKey],
    representation: Representation,
) -> Result<ShapeKey> {
    let batch = config.finetune.as_ref().map_or(0, |f| f.batch_size);
    let objective = match representation {
        Representation::PixelsAug => "pixels_aug",
        Representation::States => "states",
        _ => "finetune_bc",
    };
    let width = representation.feature_width();
    keys.iter()
        .find(|k| {
            k.objective == objective
                && k.batch == batch
                && k.heads == 1
                && k.action_dim == config.env.action_dim
                && width.is_none_or(|w| k.state_dim == w)
        })
        .cloned()
        .with_context(|| format!("no finetuning shape set for {}", representation.name()))
}

/// A plan's parts with their estimated seconds, shared parts counted once.
pub struct Estimate {
    pub runs: usize,
    pub rows: Vec<(Part, f64)>,
    pub shared_skipped: usize,
    /// The generated datasets' frames in bytes: raw, and as stored (`data.compress` at each env's
    /// measured zstd ratio).
    pub frames_raw: f64,
    pub frames_stored: f64,
    /// Each dataset to generate, once: its directory name under a sweep's shared root (its plan
    /// hash), its name in a run, and its stored bytes.
    pub datasets: Vec<Dataset>,
    /// The stage peaks of the run that needs the most host memory, and its name.
    pub memory: Vec<StageMemory>,
    pub memory_run: String,
}

pub struct Dataset {
    pub shared: String,
    pub name: String,
    pub stored_bytes: f64,
}

impl Estimate {
    pub fn total(&self) -> f64 {
        self.rows.iter().map(|(_, s)| s).sum()
    }

    /// The estimate for scripts: every part with its seconds (and train steps), the stages'
    /// totals, the datasets' bytes, and the largest run's memory by stage (null where unmeasured).
    pub fn to_json(&self, device: &str) -> serde_json::Value {
        let parts: Vec<serde_json::Value> = self
            .rows
            .iter()
            .map(|(part, seconds)| {
                let steps = match &part.work {
                    Work::Train { steps, .. } => Some(*steps),
                    _ => None,
                };
                serde_json::json!({
                    "stage": part.stage,
                    "name": part.name,
                    "what": part.what,
                    "work": describe(&part.work),
                    "steps": steps,
                    "seconds": seconds,
                })
            })
            .collect();
        let stages: serde_json::Map<String, serde_json::Value> = self
            .by_stage()
            .into_iter()
            .map(|(stage, seconds)| (stage.to_string(), seconds.into()))
            .collect();
        let memory: Vec<serde_json::Value> = self
            .memory
            .iter()
            .map(|m| {
                serde_json::json!({
                    "stage": m.stage,
                    "host_bytes": m.host,
                    "device_bytes": m.device,
                })
            })
            .collect();
        let (host, device_bytes) = memory::peak(&self.memory);
        serde_json::json!({
            "device": device,
            "runs": self.runs,
            "total_seconds": self.total(),
            "stages": stages,
            "frames_raw_bytes": self.frames_raw,
            "frames_stored_bytes": self.frames_stored,
            "peak_host_bytes": host,
            "peak_device_bytes": device_bytes,
            "memory_run": self.memory_run,
            "memory": memory,
            "parts": parts,
        })
    }

    pub fn by_stage(&self) -> Vec<(&'static str, f64)> {
        let mut stages: Vec<(&'static str, f64)> = Vec::new();
        for (part, seconds) in &self.rows {
            match stages.iter_mut().find(|(s, _)| *s == part.stage) {
                Some((_, total)) => *total += seconds,
                None => stages.push((part.stage, *seconds)),
            }
        }
        stages
    }
}

/// Estimates every run's parts from `rates`, counting shared parts once.
pub fn estimate(configs: &[Config], rates: &mut Rates) -> Result<Estimate> {
    let mut seen = BTreeSet::new();
    let mut rows = Vec::new();
    let mut shared_skipped = 0;
    let (mut frames_raw, mut frames_stored) = (0.0, 0.0);
    let mut datasets = Vec::new();
    let (mut memory, mut memory_run) = (Vec::new(), String::new());
    let device = rates.device();
    for config in configs {
        let parts = parts_of(config)?;
        for part in parts.clone() {
            if let Some(key) = &part.shared_as {
                if !seen.insert(key.clone()) {
                    shared_skipped += 1;
                    continue;
                }
            }
            // The rate first: measuring the frames' ratio makes environments whose freed memory
            // the env-step's own would reuse, hiding it from the memory measured with the rate.
            let seconds = rates.seconds(config, &part.work)?;
            if let Work::Generate { frames, .. } = part.work {
                let raw = frames as f64 * (config.env.image_size as f64).powi(2) * 3.0;
                let compress = config.data.as_ref().is_none_or(|d| d.compress);
                let stored = match compress {
                    true => raw / rates.frame_ratio(config)?,
                    false => raw,
                };
                frames_raw += raw;
                frames_stored += stored;
                let shared = part.shared_as.as_deref().unwrap_or_default();
                datasets.push(Dataset {
                    shared: shared.trim_start_matches("data ").to_string(),
                    name: part.name.clone(),
                    stored_bytes: stored,
                });
            }
            rows.push((part, seconds));
        }
        // After the rates: measuring an env-step measures its environments' memory on the way.
        let stages = memory::of_run(config, &parts, device, rates)?;
        let host = |stages: &[StageMemory]| memory::peak(stages).0;
        if memory.is_empty() || host(&stages) > host(&memory) || host(&stages).is_nan() {
            (memory, memory_run) = (stages, config.name.clone());
        }
    }
    Ok(Estimate {
        runs: configs.len(),
        rows,
        shared_skipped,
        frames_raw,
        frames_stored,
        datasets,
        memory,
        memory_run,
    })
}

/// The configs of a run (one) or a sweep (every run), with `--set` applied.
fn configs_of(path: &Path, overrides: &[Override]) -> Result<Vec<Config>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let is_sweep = serde_yaml::from_str::<serde_yaml::Value>(&text)
        .ok()
        .and_then(|v| v.get("grids").cloned())
        .is_some();
    if is_sweep {
        let sweep = crate::sweep::Sweep::load_with(path, overrides)?;
        Ok(sweep.runs.into_iter().map(|r| r.config).collect())
    } else {
        Ok(vec![Config::load_with(path, overrides)?])
    }
}

/// `idx plan`: prints the work of a config or sweep and its estimated time, memory and disk on
/// `device`, for `workers` runs at once.
pub fn plan(
    path: &Path,
    overrides: &[Override],
    artifacts_dir: &Path,
    device: Device,
    options: &PlanOptions,
) -> Result<()> {
    let configs = configs_of(path, overrides)?;
    let artifacts = Artifacts::open(artifacts_dir)?;
    for config in &configs {
        config.check_exported(&artifacts).with_context(|| {
            format!(
                "{} needs a graph that is not exported",
                config.path.display()
            )
        })?;
    }
    let mut rates = Rates::open(&artifacts, device)?;
    let estimate = estimate(&configs, &mut rates)?;
    rates.save()?;
    let mut out = std::io::stdout().lock();
    print_header(&mut out, path, &estimate, &rates)?;
    if options.details {
        for (part, seconds) in &estimate.rows {
            writeln!(
                out,
                "  {:<9} {:<58} {}  {}",
                part.stage,
                part.what,
                describe(&part.work),
                hms(*seconds)
            )?;
        }
    }
    print_figures(
        &mut out,
        &estimate,
        rates.device(),
        options.workers,
        options.details,
    )?;
    if let Some(json) = &options.json {
        let text = serde_json::to_vec_pretty(&estimate.to_json(rates.device_name()))?;
        crate::atomic_file::write_atomic(json, &text)?;
    }
    Ok(())
}

/// `idx plan`'s choices beside the config.
pub struct PlanOptions {
    /// Print every part, and every stage's memory.
    pub details: bool,
    /// Also write the estimate as JSON here.
    pub json: Option<std::path::PathBuf>,
    /// Runs at once on the node (a sweep's `--workers`): the node's totals.
    pub workers: usize,
}

fn print_header(
    out: &mut dyn Write,
    path: &Path,
    estimate: &Estimate,
    rates: &Rates,
) -> Result<()> {
    writeln!(
        out,
        "plan: {} ({} run{}) on {}; rates from {}",
        path.display(),
        estimate.runs,
        if estimate.runs == 1 { "" } else { "s" },
        rates.device_name(),
        rates.path().display()
    )?;
    Ok(())
}

/// The plan's work, disk, memory and time, as `idx plan` and every run print them.
fn print_figures(
    out: &mut dyn Write,
    estimate: &Estimate,
    device: Device,
    workers: usize,
    details: bool,
) -> Result<()> {
    let mut totals = Totals::default();
    for (part, _) in &estimate.rows {
        totals.add(&part.work);
    }
    writeln!(
        out,
        "work: {} env-steps rendered for data, {} train steps, {} encoder calls, {} rollout env-steps",
        totals.generate, totals.train, totals.encode, totals.rollout
    )?;
    if estimate.shared_skipped > 0 {
        writeln!(
            out,
            "shared parts counted once: {} repeats left out",
            estimate.shared_skipped
        )?;
    }
    match estimate.frames_stored.is_nan() {
        true => writeln!(
            out,
            "disk: {} of dataset frames raw; their zstd size is not measured yet on this env \
             (`idx plan` measures it)",
            size(estimate.frames_raw)
        ),
        false => writeln!(
            out,
            "disk: {} of dataset frames raw, {} as stored ({:.0}x: zstd at each env's measured \
             ratio, where data.compress)",
            size(estimate.frames_raw),
            size(estimate.frames_stored),
            estimate.frames_raw / estimate.frames_stored.max(1.0)
        ),
    }?;
    let (host, device_bytes) = memory::peak(&estimate.memory);
    let on = match estimate.runs {
        1 => String::new(),
        _ => format!(" (of its runs, {}'s)", estimate.memory_run),
    };
    match device {
        Device::Cpu => writeln!(
            out,
            "memory: peak host RAM {}, peak device memory {}{on}; on the CPU the device's \
             buffers are host memory, counted in the host figure",
            size(host),
            size(device_bytes)
        ),
        _ => writeln!(
            out,
            "memory: peak host RAM {}, device memory {}{on}",
            size(host),
            size(device_bytes)
        ),
    }?;
    if details {
        for stage in &estimate.memory {
            writeln!(
                out,
                "  {:<9} host {:>9}  device {:>9}",
                stage.stage,
                size(stage.host),
                size(stage.device)
            )?;
        }
    }
    if workers > 1 {
        let per_gpu = match device {
            Device::Cpu => String::new(),
            _ => format!(", device memory {} on each GPU", size(device_bytes)),
        };
        writeln!(
        out,
            "node, {workers} runs at once: host RAM up to {} ({workers} x the largest run's peak){per_gpu}",
            size(workers as f64 * host)
        )?;
    }
    for (stage, seconds) in estimate.by_stage() {
        writeln!(out, "  {stage:<9} {}", hms(seconds))?;
    }
    match estimate.total().is_nan() {
        true => writeln!(
            out,
            "total     not measured yet on this device: `idx plan` measures its rates once"
        ),
        false => writeln!(
            out,
            "total     {} (one process at a time on this device)",
            hms(estimate.total())
        ),
    }?;
    Ok(())
}

#[derive(Default)]
struct Totals {
    generate: u64,
    train: u64,
    encode: u64,
    rollout: u64,
}

impl Totals {
    fn add(&mut self, work: &Work) {
        match work {
            Work::Generate { env_steps, .. } => self.generate += env_steps,
            Work::Train { steps, .. } => self.train += steps,
            Work::Encode { calls, .. } => self.encode += calls,
            Work::Rollout { env_steps, .. } => self.rollout += env_steps,
        }
    }
}

fn describe(work: &Work) -> String {
    match work {
        Work::Generate {
            env_steps, load, ..
        } => {
            format!("{env_steps} env-steps on {} envs", load.envs)
        }
        Work::Train { shape, steps } => format!("{steps} steps of {}", shape.key()),
        Work::Encode { shape, calls } => format!("{calls} calls of {}", shape.key()),
        Work::Rollout {
            env_steps, calls, ..
        } => format!("{env_steps} env-steps, {calls} policy calls"),
    }
}

/// Bytes as `12.3 GB`, `45.6 MB` or `7.8 kB`, or `unmeasured`.
fn size(bytes: f64) -> String {
    if bytes.is_nan() {
        "unmeasured".into()
    } else if bytes >= 1e9 {
        format!("{:.1} GB", bytes / 1e9)
    } else if bytes >= 1e6 {
        format!("{:.1} MB", bytes / 1e6)
    } else {
        format!("{:.1} kB", bytes / 1e3)
    }
}

/// Seconds as `1h02m`, `3m05s` or `12.3s`.
pub fn hms(seconds: f64) -> String {
    if seconds.is_nan() {
        return "unmeasured".into();
    }
    let s = seconds.max(0.0);
    if s >= 3600.0 {
        format!(
            "{}h{:02}m",
            (s / 3600.0) as u64,
            ((s % 3600.0) / 60.0) as u64
        )
    } else if s >= 60.0 {
        format!("{}m{:02}s", (s / 60.0) as u64, (s % 60.0) as u64)
    } else {
        format!("{s:.1}s")
    }
}
