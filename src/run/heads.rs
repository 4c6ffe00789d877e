//! Finetuning and evaluating BC heads, many at once. Every pending (run, representation, seed) of
//! the given runs is a head. Heads that agree on everything but their data, context and seed (one
//! encoder, one head shape, one schedule, one simulator) form a class; a class trains in chunks of W heads, each
//! chunk one vmapped learner (`finetune.head_batches`), and rolls out in one loop over W × K
//! environments. Each head draws exactly the batches, initial parameters and evaluation starts it
//! would draw alone, so a chunk's heads are the independent heads (tests/heads.rs).
//!
//! W is `finetune.head_width` where the config fixes it; otherwise it is measured per device and
//! shape: a few train steps at each exported width, the fastest per head wins (on CPU, vmap can
//! lose to a loop; docs/reference.md §11). Measurements are kept in `head_widths.json` beside the shared
//! stages (or in the run's directory), so a sweep measures once.
//!
//! ```text
//! finetune/<representation>/seed-<i>/   train.csv val.csv eval.csv eval.json (every head)
//!                                        checkpoint.* done.json (a head trained alone)
//!                                        head.json (a head of a chunk: where its weights are)
//! <root>/finetune/<representation>-heads-<key>/   a chunk's checkpoint.* done.json
//! ```

use super::videos::{HeadVideos, Videos};
use super::{
    evaluate_recorded, feature_rows, finetune_dir, pixel_rows, short_key, state_rows, step_seed,
    train, Policy, PolicyInput, Rollout, Rows, Run, SeedResult, Stage,
};
use crate::artifacts::ShapeSet;
use crate::config::Representation;
use crate::data::HostBatch;
use crate::envs::VecEnv;
use crate::runtime::Buffer;
use crate::seeded::SplitMix64;
use crate::stage_lock::StageLock;
use crate::train::{load_params, Inference, Learner, Schedule};
use anyhow::{ensure, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::btree_map::{BTreeMap, Entry};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// One head: a run's policy for one representation and finetuning seed.
#[derive(Clone, Copy)]
struct Head<'a> {
    run: &'a Run,
    representation: Representation,
    seed_index: usize,
}

impl Head<'_> {
    fn dir(&self) -> PathBuf {
        finetune_dir(&self.run.dir, self.representation, self.seed_index)
    }

    fn seed(&self) -> u64 {
        self.run.config.seed ^ crate::data::finetune_seed(self.seed_index)
    }

    fn finetune(&self) -> &crate::config::FinetuneConfig {
        self.run
            .config
            .finetune
            .as_ref()
            .expect("a head's run finetunes")
    }

    fn schedule(&self) -> Schedule {
        Schedule {
            lr: self.finetune().lr,
            total_steps: self.finetune().steps_for(self.representation),
        }
    }

    /// What heads must share to train as one learner and roll out in one loop.
    fn class(&self) -> Result<String> {
        let run = self.run;
        let encoder = match self.representation.encoder() {
            Some(objective) => Some(run.pretrain_dir(&run.config.pretrain_key(objective)?)),
            None => self.finetune().weights.get(&self.representation).cloned(),
        };
        let finetune = self.finetune();
        Ok(format!(
            "{} {:?} {:?} {} {} {} {}",
            run.head_set(self.representation)?.shape.key(),
            encoder,
            self.schedule(),
            finetune.checkpoint_every,
            rollout_env(&run.config.env)?,
            run.config.eval.episodes,
            run.config.seed,
        ))
    }
}

/// The env a head rolls out in. The finetuning context (`env.finetune_task`) is left out: it picks
/// the head's datasets and evaluation starts, never the simulator, so heads of several contexts
/// share one pool of environments (each head's starts carry its contexts).
fn rollout_env(env: &crate::config::EnvConfig) -> Result<String> {
    let mut env = env.clone();
    env.finetune_task = 0;
    Ok(serde_json::to_string(&env)?)
}

/// A head with its data loaded: training and validation rows, and its evaluation starts.
struct Loaded<'a> {
    head: Head<'a>,
    train_rows: Rows,
    val_rows: Rows,
    starts: Vec<(u64, Vec<f64>)>,
}

/// The frozen encoder a class's heads read, if any.
struct Encoder {
    encode: Inference,
    params: Vec<Buffer>,
}

/// Trains and evaluates every pending head of `runs`, batching what can be batched.
pub(super) fn finetune_heads(runs: &[Run]) -> Result<()> {
    let mut classes: BTreeMap<String, Vec<Head>> = BTreeMap::new();
    for run in runs {
        let Some(finetune) = &run.config.finetune else {
            continue;
        };
        for seed_index in run.config.finetune_seed_indices() {
            for &representation in &finetune.representations {
                let head = Head {
                    run,
                    representation,
                    seed_index,
                };
                if !head.dir().join("eval.json").exists() {
                    classes.entry(head.class()?).or_default().push(head);
                }
            }
        }
    }
    // One pool of environments per env and width in use, reused by every chunk of that width.
    let mut pools: BTreeMap<(String, usize), VecEnv> = BTreeMap::new();
    for heads in classes.values() {
        let first = heads[0];
        let run = first.run;
        let single = run.head_set(first.representation)?;
        let encoder = open_encoder(first)?;
        let mut rest = heads.as_slice();
        let mut width = None;
        while !rest.is_empty() {
            let loaded = load(rest[0], encoder.as_ref())?;
            let chosen = match width {
                Some(w) => w,
                None => *width.insert(choose_width(run, single, &loaded, heads.len())?),
            };
            // The widest exported width that fits what is left, down to a plain head.
            let w = widths(run, single)
                .into_iter()
                .filter(|&w| w <= chosen && w <= rest.len())
                .max()
                .unwrap_or(1);
            let mut chunk = vec![loaded];
            for &head in &rest[1..w] {
                chunk.push(load(head, encoder.as_ref())?);
            }
            rest = &rest[w..];
            let k = run.config.eval.num_envs as usize;
            let envs = match run.config.env.name.has_simulator() {
                false => None,
                true => Some(match pools.entry((rollout_env(&run.config.env)?, w)) {
                    Entry::Occupied(pool) => pool.into_mut(),
                    Entry::Vacant(slot) => {
                        slot.insert(VecEnv::new(run.setup.factory.clone(), w * k, run.threads)?)
                    }
                }),
            };
            train_and_evaluate(&chunk, single, encoder.as_ref(), envs.as_deref())?;
        }
    }
    Ok(())
}

/// The frozen encoder `head` reads: a pretrained one, or the ResNet-18 on brought weights.
fn open_encoder(head: Head) -> Result<Option<Encoder>> {
    let run = head.run;
    let (set, params) = match head.representation.encoder() {
        Some(objective) => {
            let set = run
                .artifacts
                .shape_set(&run.config.pretrain_key(objective)?)?;
            let params = load_params(&run.client, set, &run.pretrain_dir(&set.shape))?;
            (set, params)
        }
        None if head.representation.brings_weights() => {
            let set = run.artifacts.shape_set(&run.config.resnet_key())?;
            let name = head.representation.name();
            let path = &head.finetune().weights[&head.representation];
            let params =
                crate::weights::load_resnet(&run.client, set, path).with_context(|| {
                    format!("{}: finetune.weights.{name}", run.config.path.display())
                })?;
            (set, params)
        }
        None => return Ok(None),
    };
    Ok(Some(Encoder {
        encode: Inference::new(&run.artifacts, &run.client, set, "encode")?,
        params,
    }))
}

/// The head widths `single`'s config exports, 1 (the plain head) among them.
fn widths(run: &Run, single: &ShapeSet) -> Vec<usize> {
    let finetune = run.config.finetune.as_ref().expect("finetuning");
    let exported = finetune
        .head_batches
        .iter()
        .map(|&w| w as usize)
        .filter(|&w| set_of_width(run, single, w).is_ok());
    std::iter::once(1).chain(exported).collect()
}

/// The set of `single` vmapped over `width` heads.
fn set_of_width<'a>(run: &'a Run, single: &'a ShapeSet, width: usize) -> Result<&'a ShapeSet> {
    if width == 1 {
        return Ok(single);
    }
    let key = crate::artifacts::ShapeKey {
        heads: width as u32,
        ..single.shape.clone()
    };
    run.artifacts.shape_set(&key)
}

fn load<'a>(head: Head<'a>, encoder: Option<&Encoder>) -> Result<Loaded<'a>> {
    let run = head.run;
    let name = format!("finetune-{}", head.seed_index);
    let episodes = head.finetune().episodes;
    let train_episodes = run.load(&name, Some(episodes))?;
    let val_episodes = run.load(&format!("{name}-eval"), None)?;
    let rows = |episodes: &[crate::data::Episode]| -> Result<Rows> {
        Ok(match (encoder, head.representation) {
            (Some(e), _) => feature_rows(episodes, &e.encode, &e.params)?,
            (None, Representation::PixelsAug) => pixel_rows(episodes),
            (None, _) => state_rows(episodes),
        })
    };
    Ok(Loaded {
        train_rows: rows(&train_episodes)?,
        val_rows: rows(&val_episodes)?,
        starts: run.eval_starts(head.seed_index, episodes)?,
        head,
    })
}

/// The measured cost of one train step per head, by width, for one device and shape.
#[derive(Default, Serialize, Deserialize)]
pub struct WidthTimes {
    seconds_per_head_step: BTreeMap<usize, f64>,
}

/// The measured head widths in `path` (none where it does not exist yet). Every time must be a
/// positive number of seconds: the fastest width is chosen by them.
pub fn read_head_widths(path: &Path) -> Result<BTreeMap<String, WidthTimes>> {
    let all: BTreeMap<String, WidthTimes> = match std::fs::read(path) {
        Ok(bytes) => serde_json::from_slice(&bytes)
            .with_context(|| format!("{}: not a head width table", path.display()))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => BTreeMap::new(),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    for (key, times) in &all {
        for (width, &seconds) in &times.seconds_per_head_step {
            ensure!(
                seconds.is_finite() && seconds > 0.0 && *width > 0,
                "{}: {key}: width {width} has {seconds} s per head step, not a measured time; \
                 delete the file to measure again",
                path.display()
            );
        }
    }
    Ok(all)
}

/// `finetune.head_width`, or the measured fastest width per head among those that `jobs` heads
/// can fill.
fn choose_width(run: &Run, single: &ShapeSet, sample: &Loaded, jobs: usize) -> Result<usize> {
    let finetune = run.config.finetune.as_ref().expect("finetuning");
    if let Some(width) = finetune.head_width {
        return Ok(width as usize);
    }
    let candidates: Vec<usize> = widths(run, single)
        .into_iter()
        .filter(|&w| w <= jobs)
        .collect();
    if candidates.len() == 1 {
        return Ok(1);
    }
    let path = run.stage_root().join("head_widths.json");
    // One measurement at a time, so that two sweep workers do not time each other.
    let _lock = StageLock::acquire(&path)?;
    let mut all = read_head_widths(&path)?;
    let key = format!("{} {}", run.client.device.name(), single.shape.key());
    let times = all.entry(key.clone()).or_default();
    for &width in &candidates {
        if let Entry::Vacant(slot) = times.seconds_per_head_step.entry(width) {
            slot.insert(time_step(
                run,
                set_of_width(run, single, width)?,
                sample,
                width,
            )?);
        }
    }
    let per_head = |w: &usize| times.seconds_per_head_step[w];
    let best = *candidates
        .iter()
        .min_by(|a, b| per_head(a).total_cmp(&per_head(b)))
        .expect("1 is a candidate");
    let table: Vec<String> = candidates
        .iter()
        .map(|w| format!("{w}: {:.3} ms", per_head(w) * 1e3))
        .collect();
    eprintln!(
        "head width for {key}: {best} (train step per head {})",
        table.join(", ")
    );
    crate::atomic_file::write_atomic(&path, &serde_json::to_vec_pretty(&all)?)?;
    Ok(best)
}

/// The median wall time of one train step of `set` divided by its `width` heads.
fn time_step(run: &Run, set: &ShapeSet, sample: &Loaded, width: usize) -> Result<f64> {
    let seeds: Vec<u64> = (0..width as u64).collect();
    let schedule = sample.head.schedule();
    let mut learner = Learner::with_seeds(&run.artifacts, &run.client, set, &seeds, schedule)?;
    let mut rng = SplitMix64::new(0);
    let parts = vec![sample.train_rows.sample(&set.batch, &mut rng)?; width];
    let batch = HostBatch::stack(&parts, &set.stacked_batch()?)?.upload(&run.client)?;
    const STEPS: usize = 10;
    let mut times = Vec::new();
    for _ in 0..4 {
        let start = Instant::now();
        for _ in 0..STEPS {
            learner.step(&batch)?;
        }
        times.push(start.elapsed().as_secs_f64() / (STEPS * width) as f64);
    }
    // The first round warms up; the median of the rest.
    times.remove(0);
    times.sort_by(f64::total_cmp);
    Ok(times[times.len() / 2])
}

/// One chunk of heads: one learner, one rollout loop over `envs` (width × K environments), or,
/// without a simulator, the offline evaluation.
fn train_and_evaluate(
    chunk: &[Loaded],
    single: &ShapeSet,
    encoder: Option<&Encoder>,
    envs: Option<&VecEnv>,
) -> Result<()> {
    let first = &chunk[0].head;
    let run = first.run;
    let width = chunk.len();
    let set = set_of_width(run, single, width)?;
    let name = first.representation.name();
    let seeds: Vec<u64> = chunk.iter().map(|l| l.head.seed()).collect();
    let schedule = first.schedule();
    let mut learner = Learner::with_seeds(&run.artifacts, &run.client, set, &seeds, schedule)?;
    let head_dirs: Vec<PathBuf> = chunk.iter().map(|l| l.head.dir()).collect();
    let members: Vec<String> = chunk.iter().map(|l| member_name(&l.head)).collect();
    let stage = Stage {
        dir: match width {
            1 => head_dirs[0].clone(),
            _ => run.stage_root().join("finetune").join(format!(
                "{name}-heads-{}",
                short_key(&members.iter().map(String::as_str).collect::<Vec<_>>())
            )),
        },
        label: match width {
            1 => format!("finetune {}", members[0]),
            _ => format!("finetune {width} {name} heads"),
        },
        steps: schedule.total_steps,
        checkpoint_every: first.finetune().checkpoint_every,
        resume: run.resume,
        head_dirs: if width == 1 {
            Vec::new()
        } else {
            head_dirs.clone()
        },
        tensorboard: run.config.log.tensorboard,
    };
    let stacked = set.stacked_batch()?;
    let batch_of = |stream: u64, step: u64| -> Result<HostBatch> {
        let parts = chunk
            .iter()
            .map(|l| {
                let rows = if stream == 0 {
                    &l.train_rows
                } else {
                    &l.val_rows
                };
                let mut rng = SplitMix64::new(step_seed(l.head.seed(), stream, step));
                rows.sample(&single.batch, &mut rng)
            })
            .collect::<Result<Vec<_>>>()?;
        HostBatch::stack(&parts, &stacked)
    };
    train(&stage, &mut learner, &|s| batch_of(0, s), &|s| {
        batch_of(1, s)
    })?;
    if width > 1 {
        for (index, dir) in head_dirs.iter().enumerate() {
            let pointer = HeadPointer {
                chunk: stage.dir.clone(),
                index,
                heads: members.clone(),
            };
            crate::atomic_file::write_atomic(
                &dir.join("head.json"),
                &serde_json::to_vec_pretty(&pointer)?,
            )?;
        }
    }

    let act = Inference::new(&run.artifacts, &run.client, set, "act")?;
    let Some(envs) = envs else {
        let errors = offline_errors(&act, learner.params(), chunk)?;
        for (loaded, error) in chunk.iter().zip(errors) {
            write_offline_evaluation(&loaded.head, &loaded.val_rows, error, learner.steps_done)?;
        }
        return Ok(());
    };
    // Evaluation: head h drives environments h·K..(h+1)·K of each group (see `evaluate`).
    let input = match (encoder, first.representation) {
        (Some(e), _) => PolicyInput::Encoded(&e.encode, &e.params),
        (None, Representation::PixelsAug) => PolicyInput::Pixels,
        (None, _) => PolicyInput::States,
    };
    let policy = Policy {
        input,
        act: &act,
        params: learner.params(),
    };
    let k = envs.len / width;
    let episodes = chunk[0].starts.len();
    let groups = episodes.div_ceil(k);
    let mut starts = Vec::with_capacity(groups * width * k);
    for group in 0..groups {
        for loaded in chunk {
            let part = &loaded.starts[group * k..((group + 1) * k).min(episodes)];
            starts.extend_from_slice(part);
            // A short last group is padded with its last start; those rollouts are dropped.
            starts.extend(std::iter::repeat_n(
                part[part.len() - 1].clone(),
                k - part.len(),
            ));
        }
    }
    let parts = chunk.iter().map(|loaded| HeadVideos {
        dir: loaded.head.dir(),
        per_outcome: loaded.head.run.config.eval.videos,
        starts: &loaded.starts,
    });
    let task = serde_json::to_value(run.config.env.name)?;
    let mut videos = Videos::new(
        parts.collect(),
        task.as_str().unwrap_or("env"),
        k,
        run.setup.max_steps,
        run.config.env.image_size as usize,
    )?;
    let rollouts = evaluate_recorded(&policy, envs, &starts, run.setup.max_steps, &mut videos)?;
    let written = videos.finish()?;
    for ((h, loaded), videos) in chunk.iter().enumerate().zip(written) {
        let own: Vec<Rollout> = (0..groups)
            .flat_map(|g| {
                let from = (g * width + h) * k;
                rollouts[from..from + k.min(episodes - g * k)].to_vec()
            })
            .collect();
        write_evaluation(&loaded.head, &own, learner.steps_done, videos)?;
    }
    Ok(())
}

/// Each head's action MSE over every transition of its validation split (`finetune-<i>-eval`),
/// from its `act` outputs, which training's loss compares with the demonstrated actions too. Head
/// h of a vmapped chunk reads rows h·K..(h+1)·K of each call; short splits repeat their last row,
/// whose outputs are dropped.
fn offline_errors(act: &Inference, params: &[Buffer], chunk: &[Loaded]) -> Result<Vec<f64>> {
    let k = act.batch() / chunk.len();
    let width = act.output_width();
    let longest = chunk.iter().map(|l| l.val_rows.len()).max().unwrap_or(0);
    let mut sums = vec![0.0f64; chunk.len()];
    for start in (0..longest).step_by(k) {
        let mut obs = Vec::new();
        for loaded in chunk {
            let rows = &loaded.val_rows;
            ensure!(!rows.is_empty(), "no validation transitions to evaluate on");
            for i in start..start + k {
                let r = i.min(rows.len() - 1);
                obs.extend_from_slice(&rows.obs[r * rows.row_bytes..(r + 1) * rows.row_bytes]);
            }
        }
        let predicted = act.run(params, &obs)?;
        for (h, loaded) in chunk.iter().enumerate() {
            let rows = &loaded.val_rows;
            for i in start..(start + k).min(rows.len()) {
                let p = &predicted[(h * k + i - start) * width..][..width];
                let a = &rows.actions[i * rows.action_dim..][..rows.action_dim];
                sums[h] += (p.iter().zip(a))
                    .map(|(p, a)| f64::from(p - a).powi(2))
                    .sum::<f64>();
            }
        }
    }
    Ok((chunk.iter().zip(sums))
        .map(|(l, sum)| sum / l.val_rows.actions.len() as f64)
        .collect())
}

/// A head's offline evaluation (`eval.json`): no rollouts, the validation split's action MSE.
fn write_offline_evaluation(head: &Head, val_rows: &Rows, error: f64, step: u64) -> Result<()> {
    let dir = head.dir();
    let result = SeedResult {
        seed_index: head.seed_index,
        episodes: 0,
        successes: 0,
        videos: Vec::new(),
        offline: Some(super::OfflineResult {
            transitions: val_rows.len(),
            action_mse: error,
        }),
    };
    if head.run.config.log.tensorboard {
        if let Some(mut events) = crate::tensorboard::EventLog::replacing(&dir, "eval/")? {
            events.scalars(step, &[("eval/action_mse".to_string(), error as f32)])?;
        }
    }
    eprintln!(
        "evaluate {} offline: action MSE {error:.5} over {} validation transitions",
        member_name(head),
        val_rows.len()
    );
    crate::atomic_file::write_atomic(&dir.join("eval.json"), &serde_json::to_vec_pretty(&result)?)
}

/// A head of a chunk: the chunk's checkpoint holds its weights at `index` of the head axis.
#[derive(Serialize, Deserialize)]
struct HeadPointer {
    chunk: PathBuf,
    index: usize,
    heads: Vec<String>,
}

/// `<run>/<representation>/seed-<i>`, naming a head across runs.
fn member_name(head: &Head) -> String {
    let run = head
        .run
        .dir
        .file_name()
        .map(Path::new)
        .unwrap_or(Path::new(""));
    format!(
        "{}/{}/seed-{}",
        run.display(),
        head.representation.name(),
        head.seed_index
    )
}

fn write_evaluation(
    head: &Head,
    rollouts: &[Rollout],
    step: u64,
    videos: Vec<String>,
) -> Result<()> {
    let dir = head.dir();
    let columns = ["episode", "seed", "success", "first_success_step"].map(String::from);
    let mut log = super::csv_log::CsvLog::open(&dir.join("eval.csv"), &columns, None)?;
    for (episode, rollout) in rollouts.iter().enumerate() {
        let first = rollout.first_success.map_or(-1.0, |s| s as f64);
        let success = if rollout.success { 1.0 } else { 0.0 };
        log.row(step, &[episode as f64, rollout.seed as f64, success, first])?;
    }
    let result = SeedResult {
        seed_index: head.seed_index,
        episodes: rollouts.len(),
        successes: rollouts.iter().filter(|r| r.success).count(),
        videos,
        offline: None,
    };
    if head.run.config.log.tensorboard {
        write_evaluation_events(&dir, step, &result)?;
    }
    eprintln!(
        "evaluate {}: success {}/{}",
        member_name(head),
        result.successes,
        result.episodes
    );
    crate::atomic_file::write_atomic(&dir.join("eval.json"), &serde_json::to_vec_pretty(&result)?)
}

/// The evaluation's scalars in the head's event file: appended, so that a TensorBoard following
/// the file sees them, in place of any an earlier, interrupted evaluation wrote.
fn write_evaluation_events(dir: &Path, step: u64, result: &SeedResult) -> Result<()> {
    let Some(mut events) = crate::tensorboard::EventLog::replacing(dir, "eval/")? else {
        return Ok(());
    };
    let scalars = [
        ("eval/success_rate".to_string(), result.rate() as f32),
        ("eval/successes".to_string(), result.successes as f32),
        ("eval/episodes".to_string(), result.episodes as f32),
    ];
    events.scalars(step, &scalars)
}
