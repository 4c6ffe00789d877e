//! Measured rates for `idx plan`: seconds per train step of a shape set, per call of an inference
//! graph, and per env-step of lockstep environments (physics and rendering). Each is measured once
//! per device and kept in `rates.json` (under `$IDX_CACHE`, else beside the artifacts), so a
//! second plan of the same shapes measures nothing. A measurement runs the real graphs on
//! synthetic batches, and the real environments on random actions, for about a second each.
//! Memory is kept the same way: each graph's device bytes by XLA's buffer assignment, the
//! resident bytes a set of environments adds, and the process's own when its client has opened.

use super::Work;
use crate::artifacts::{Artifacts, ShapeKey};
use crate::config::Config;
use crate::envs::VecEnv;
use crate::runtime::{Client, Device};
use crate::seeded::SplitMix64;
use crate::train::{synthetic_batch, Inference, Learner, Schedule};
use anyhow::{Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How long each measurement runs, at least (after one untimed warm-up).
const MEASURE: Duration = Duration::from_millis(1500);

/// Every device's kept rates in `path` (none where it does not exist yet), by identity, then item.
pub fn read_rates(path: &Path) -> Result<BTreeMap<String, BTreeMap<String, f64>>> {
    match std::fs::read(path) {
        Ok(bytes) => serde_json::from_slice(&bytes)
            .with_context(|| format!("{} is unreadable", path.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(BTreeMap::new()),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

/// Lockstep environments stepped together: a dataset's generation or a policy's evaluation.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvLoad {
    pub envs: usize,
    pub threads: usize,
}

impl EnvLoad {
    /// `data::generate`'s environments: two per worker thread.
    pub fn generation(_config: &Config, threads: usize) -> EnvLoad {
        EnvLoad {
            envs: threads * crate::data::ENVS_PER_THREAD,
            threads,
        }
    }

    /// Evaluation's `eval.num_envs` environments.
    pub fn evaluation(config: &Config, threads: usize) -> EnvLoad {
        EnvLoad {
            envs: config.eval.num_envs as usize,
            threads,
        }
    }
}

/// The rates measured on one device, and where they are kept.
pub struct Rates<'a> {
    artifacts: &'a Artifacts,
    client: Option<Client>,
    identity: String,
    path: PathBuf,
    /// Every device's table (so saving keeps the others'), by identity, then item.
    all: BTreeMap<String, BTreeMap<String, f64>>,
    /// Measure what is not kept yet (`idx plan`), or leave it unknown, NaN (the plan a run prints
    /// off a terminal measures nothing).
    measure: bool,
    /// This process's resident bytes once its client had opened.
    process_bytes: Option<f64>,
}

impl<'a> Rates<'a> {
    /// The rates of `device`, read from `rates.json` if it holds any.
    pub fn open(artifacts: &'a Artifacts, device: Device) -> Result<Rates<'a>> {
        Rates::with_client(artifacts, Client::open(device)?, true)
    }

    /// The rates of `client`'s device; with `measure` false, what `rates.json` does not hold yet
    /// is unknown (NaN) instead of measured.
    pub fn with_client(
        artifacts: &'a Artifacts,
        client: Client,
        measure: bool,
    ) -> Result<Rates<'a>> {
        let process_bytes = resident_bytes();
        let dir = crate::compile_cache::CompileCache::from_env()
            .dir()
            .map_or_else(|| artifacts.dir.clone(), Path::to_path_buf);
        let path = dir.join("rates.json");
        let all = read_rates(&path).unwrap_or_else(|e| {
            eprintln!("plan: {e:#}; measuring again");
            BTreeMap::new()
        });
        let (platform, version) = client.platform()?;
        let threads = crate::envs::default_threads();
        // The plugin's platform and version, and the env worker threads (rendering on CPU).
        let identity = if version.is_empty() || version == platform {
            format!("{platform}, {threads} threads")
        } else {
            format!("{platform} {version}, {threads} threads")
        };
        Ok(Rates {
            artifacts,
            client: Some(client),
            identity,
            path,
            all,
            measure,
            process_bytes,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn device(&self) -> Device {
        self.client().device
    }

    pub fn device_name(&self) -> &str {
        &self.identity
    }

    pub fn save(&self) -> Result<()> {
        if let Some(dir) = self.path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        crate::atomic_file::write_atomic_shared(&self.path, &serde_json::to_vec_pretty(&self.all)?)
    }

    /// Estimated seconds of one piece of `config`'s work.
    pub fn seconds(&mut self, config: &Config, work: &Work) -> Result<f64> {
        Ok(match work {
            Work::Generate {
                load, env_steps, ..
            } => *env_steps as f64 * self.env_step(config, load)?,
            Work::Train { shape, steps } => *steps as f64 * self.train_step(shape)?,
            Work::Encode { shape, calls } => *calls as f64 * self.call(shape, "encode")?,
            Work::Rollout {
                load,
                env_steps,
                calls,
                policy,
                ..
            } => {
                let mut per_call = 0.0;
                for (shape, graph) in policy {
                    per_call += self.call(shape, graph)?;
                }
                *env_steps as f64 * self.env_step(config, load)? + *calls as f64 * per_call
            }
        })
    }

    /// A cached value, or `measure`'s (then cached), or NaN where this plan measures nothing.
    /// A negative value is kept for "the plugin cannot tell", and read back as NaN.
    fn cached(&mut self, item: String, measure: impl FnOnce(&Self) -> Result<f64>) -> Result<f64> {
        if let Some(&value) = self.all.get(&self.identity).and_then(|t| t.get(&item)) {
            return Ok(if value < 0.0 { f64::NAN } else { value });
        }
        if !self.measure {
            return Ok(f64::NAN);
        }
        eprintln!("plan: measuring {item}");
        let value = measure(self).with_context(|| format!("measuring {item}"))?;
        self.keep(item, value);
        Ok(if value < 0.0 { f64::NAN } else { value })
    }

    fn keep(&mut self, item: String, value: f64) {
        self.all
            .entry(self.identity.clone())
            .or_default()
            .insert(item, value);
    }

    /// Bytes one graph of a shape set holds on the device while it runs (XLA's buffer
    /// assignment: arguments, outputs, temporaries and code), NaN where the plugin cannot tell.
    pub fn graph_memory(&mut self, shape: &ShapeKey, graph: &str) -> Result<f64> {
        self.cached(format!("memory {graph} {}", shape.key()), |rates| {
            let set = rates.artifacts.shape_set(shape)?;
            let executable = rates.artifacts.compile(rates.client(), set, graph)?;
            Ok(executable
                .memory_stats()?
                .map_or(-1.0, |stats| stats.while_running() as f64))
        })
    }

    /// The resident bytes of an idx process before any work: the XLA client and its plugin. It
    /// costs only a reading, so it is kept even where this plan measures nothing else.
    pub fn process_memory(&mut self) -> Result<f64> {
        let item = "memory process".to_string();
        if let (false, Some(bytes)) = (self.kept(&item), self.process_bytes) {
            self.keep(item.clone(), bytes);
        }
        self.cached(item, |_| Ok(-1.0))
    }

    fn kept(&self, item: &str) -> bool {
        self.all
            .get(&self.identity)
            .is_some_and(|t| t.contains_key(item))
    }

    /// The resident bytes `load`'s lockstep environments add (models, data, renderers).
    pub fn env_memory(&mut self, config: &Config, load: &EnvLoad) -> Result<f64> {
        let item = env_memory_item(config, load);
        self.cached(item, |_| Ok(started_envs(config, load)?.2))
    }

    fn client(&self) -> &Client {
        self.client.as_ref().expect("opened with the rates")
    }

    /// Seconds per train step of a shape set.
    fn train_step(&mut self, shape: &ShapeKey) -> Result<f64> {
        self.cached(format!("train {}", shape.key()), |rates| {
            let set = rates.artifacts.shape_set(shape)?;
            let schedule = Schedule {
                lr: 1e-4,
                total_steps: 1_000_000,
            };
            let mut learner = Learner::new(rates.artifacts, rates.client(), set, 0, schedule)?;
            let batch = synthetic_batch(&set.batch, 1)?.upload(rates.client())?;
            learner.step(&batch)?;
            per_repeat(|| learner.step(&batch).map(|_| ()))
        })
    }

    /// Seconds per call of one inference graph (`encode` or `act`) at the set's inference batch.
    fn call(&mut self, shape: &ShapeKey, graph: &'static str) -> Result<f64> {
        self.cached(format!("call {} {graph}", shape.key()), |rates| {
            let set = rates.artifacts.shape_set(shape)?;
            let schedule = Schedule {
                lr: 1e-4,
                total_steps: 1,
            };
            let learner = Learner::new(rates.artifacts, rates.client(), set, 0, schedule)?;
            let inference = Inference::new(rates.artifacts, rates.client(), set, graph)?;
            let input = vec![0u8; inference.input_bytes()?];
            inference.run(learner.params(), &input)?;
            per_repeat(|| inference.run(learner.params(), &input).map(|_| ()))
        })
    }

    /// Raw over zstd-compressed bytes of the frames of three expert episodes of the config's env
    /// (its first three contexts), as a store would hold them.
    pub fn frame_ratio(&mut self, config: &Config) -> Result<f64> {
        let level = crate::data::compressed::LEVEL;
        let item = format!("zstd-{level} ratio {}", frames_name(config));
        self.cached(item, |_| {
            let setup = crate::envs::setup(&config.env, (&config.render).into())?;
            let envs = VecEnv::new(setup.factory.clone(), 3, crate::envs::default_threads())?;
            let image_size = config.env.image_size as usize;
            let recording = crate::data::Recording {
                steps: setup.max_steps,
                image_size,
                action_dim: config.env.action_dim as usize,
                target_key: setup.target_key,
                stop_on_success: setup.stop_on_success,
            };
            let starts: Vec<_> = (0..3).map(|i| (i, (setup.context_of)(i))).collect();
            let (mut raw, mut packed) = (0, 0);
            for episode in crate::data::collect_expert(&envs, &starts, recording)? {
                let size = image_size as i64;
                let spec = crate::runtime::TensorSpec {
                    name: "pixels".into(),
                    shape: vec![(episode.len() + 1) as i64, size, size, 3],
                    dtype: "uint8".into(),
                };
                let npy = crate::npy::encode(&spec, &episode.frames)?;
                raw += npy.len();
                packed += crate::data::compressed::compress(&npy)?.len();
            }
            Ok(raw as f64 / packed as f64)
        })
    }

    /// Seconds per env-step of `load`'s lockstep environments (rendering included).
    fn env_step(&mut self, config: &Config, load: &EnvLoad) -> Result<f64> {
        let item = format!(
            "env-step {} {} envs {} threads",
            frames_name(config),
            load.envs,
            load.threads
        );
        let memory = std::cell::Cell::new(None);
        let seconds = self.cached(item, |_| {
            let (setup, envs, bytes) = started_envs(config, load)?;
            memory.set(Some(bytes));
            let action_dim = config.env.action_dim as usize;
            let mut rng = SplitMix64::new(0);
            let mut step = || -> Result<()> {
                let actions: Vec<Vec<f32>> = (0..load.envs)
                    .map(|_| (0..action_dim).map(|_| rng.range(-1.0, 1.0)).collect())
                    .collect();
                envs.step(&actions)?;
                envs.observe()?;
                Ok(())
            };
            // One untimed step first: Mesa compiles shader variants on a context's first frames.
            step()?;
            // Stay within one episode: an env refuses steps past its end.
            let start = Instant::now();
            let mut steps = 0;
            while steps + 2 < setup.max_steps && (steps < 2 || start.elapsed() < MEASURE) {
                step()?;
                steps += 1;
            }
            Ok(start.elapsed().as_secs_f64() / (steps * load.envs) as f64)
        })?;
        // The same environments' memory, measured on the way.
        if let Some(bytes) = memory.get() {
            let item = env_memory_item(config, load);
            if !self.kept(&item) {
                self.keep(item, bytes);
            }
        }
        Ok(seconds)
    }
}

/// `load`'s lockstep environments of `config`'s env, reset and observed once, with the resident
/// bytes they added (-1 where /proc cannot tell).
fn started_envs(config: &Config, load: &EnvLoad) -> Result<(crate::envs::EnvSetup, VecEnv, f64)> {
    let setup = crate::envs::setup(&config.env, (&config.render).into())?;
    let before = resident_bytes();
    let envs = VecEnv::new(setup.factory.clone(), load.envs, load.threads)?;
    let starts: Vec<(u64, Vec<f64>)> = (0..load.envs as u64)
        .map(|i| (i, (setup.context_of)(i)))
        .collect();
    envs.reset(&starts)?;
    envs.observe()?;
    let bytes = growth(before, resident_bytes());
    Ok((setup, envs, bytes))
}

fn env_memory_item(config: &Config, load: &EnvLoad) -> String {
    format!(
        "memory env {} {} envs {} threads",
        frames_name(config),
        load.envs,
        load.threads
    )
}

/// This process's resident bytes, where /proc tells.
fn resident_bytes() -> Option<f64> {
    crate::host_memory::resident().map(|b| b as f64)
}

/// The bytes added between two readings, -1 (unknown) where either is missing.
fn growth(before: Option<f64>, after: Option<f64>) -> f64 {
    match (before, after) {
        (Some(before), Some(after)) => (after - before).max(0.0),
        _ => -1.0,
    }
}

/// The env, image size and rendering of a config's frames: how they are drawn changes their cost
/// (MuJoCo's defaults cost many times the fast settings' time on llvmpipe) and how they compress.
fn frames_name(config: &Config) -> String {
    let render = &config.render;
    format!(
        "{:?} {}px{}{}",
        config.env.name,
        config.env.image_size,
        if render.crop_viewport {
            " crop_viewport"
        } else {
            ""
        },
        if render.fast { "" } else { " mujoco_defaults" },
    )
}

/// The median seconds of `run`, repeated for about `MEASURE` (once, for a call slower than that:
/// the paper's shapes on a CPU take seconds per step).
fn per_repeat(mut run: impl FnMut() -> Result<()>) -> Result<f64> {
    let start = Instant::now();
    let mut times = Vec::new();
    while times.is_empty() || (start.elapsed() < MEASURE && times.len() < 50) {
        let t = Instant::now();
        run()?;
        times.push(t.elapsed().as_secs_f64());
    }
    Ok(crate::bench::median(&times))
}
