//! The commands behind the CLI, callable (and testable) without it.

use crate::compile_cache::{CompileCache, Origin};
use crate::config::{Config, Objective, Override};
use crate::runtime::{Client, Device};
use crate::train::{synthetic_batch, Learner, Schedule};
use anyhow::{Context, Result};
use std::path::Path;

pub fn check(
    config: &Path,
    overrides: &[Override],
    artifacts_dir: &Path,
    device: Device,
) -> Result<()> {
    let (config, artifacts) = Config::open(config, overrides, artifacts_dir)?;
    let client = Client::open(device)?;
    for key in config.shape_keys() {
        let set = artifacts.shape_set(&key)?;
        for graph in set.graphs.keys() {
            artifacts.compile(&client, set, graph)?;
        }
        println!("ok  {}  ({} parameters)", key.key(), set.total_params());
    }
    let origins = artifacts.compile_origins();
    let count = |origin| origins.get(&origin).copied().unwrap_or(0);
    println!(
        "graphs: {} compiled, {} from the compile cache, {} recompiled over a bad cache entry ({})",
        count(Origin::Compiled),
        count(Origin::Cached),
        count(Origin::Replaced),
        artifacts.cache.location()
    );
    Ok(())
}

/// `idx cache`: where the compile cache is and its size; with `clear`, empties it.
pub fn cache(clear: bool) -> Result<()> {
    let cache = CompileCache::from_env();
    if clear {
        let removed = cache.clear()?;
        println!("removed {removed} entries from {}", cache.location());
        return Ok(());
    }
    println!("{}", cache.describe()?);
    Ok(())
}

pub fn train_synthetic(
    config: &Path,
    artifacts_dir: &Path,
    device: Device,
    objective: Objective,
    steps: Option<u64>,
) -> Result<()> {
    let (config, artifacts) = Config::open(config, &[], artifacts_dir)?;
    let pretrain = config
        .pretrain
        .as_ref()
        .context("the config has no pretrain section")?;
    let steps = steps.unwrap_or(pretrain.steps);
    let set = artifacts.shape_set(&config.pretrain_key(objective)?)?;
    let client = Client::open(device)?;
    let schedule = Schedule {
        lr: pretrain.lr,
        total_steps: steps,
    };
    let mut learner = Learner::new(&artifacts, &client, set, config.seed, schedule)?;
    println!(
        "{}: {} parameters, {} steps on synthetic data",
        set.shape.key(),
        set.total_params(),
        steps
    );
    let report_every = (steps / 10).max(1);
    let start = std::time::Instant::now();
    for step in 1..=steps {
        let batch = synthetic_batch(
            &set.batch,
            config.seed.wrapping_mul(1_000_003).wrapping_add(step),
        )?;
        let metrics = learner.step(&batch.upload(&client)?)?;
        if step == 1 || step % report_every == 0 {
            let named: Vec<String> = metrics
                .names
                .iter()
                .zip(&metrics.values)
                .map(|(n, v)| format!("{n} {v:.4}"))
                .collect();
            let rate = step as f64 / start.elapsed().as_secs_f64();
            println!("step {step:>6}  {}  ({rate:.1} steps/s)", named.join("  "));
        }
    }
    Ok(())
}

/// `idx generate`: every dataset the config's `data` section names, under `out` (default
/// `runs/<name>/data`), resuming any that an earlier call left unfinished.
pub fn generate(
    config: &Path,
    overrides: &[Override],
    out: Option<&Path>,
    threads: Option<usize>,
) -> Result<()> {
    let config = Config::load_with(config, overrides)?;
    let out = out.map_or_else(
        || config.default_run_dir(overrides).join("data"),
        Path::to_path_buf,
    );
    let data = config.data.as_ref().with_context(|| {
        format!(
            "{} has no `data` section, so there is nothing to generate",
            config.path.display()
        )
    })?;
    anyhow::ensure!(
        config.env.name.has_simulator(),
        "{}: env {:?} has no simulator to generate demonstrations with; `idx run` draws its \
         datasets from data.import",
        config.path.display(),
        config.env.name
    );
    let setup = crate::envs::setup(&config.env, (&config.render).into())?;
    let threads = threads.unwrap_or_else(crate::envs::default_threads);
    for plan in crate::data::plans(
        data,
        config.seed,
        &*setup.context_of,
        &*setup.finetune_context_of,
    ) {
        let start = std::time::Instant::now();
        let dir = out.join(&plan.name);
        let index =
            crate::data::generate(&dir, &plan, &config.env, &setup, threads, data.compress)?;
        let successes = index.episodes.iter().filter(|e| e.success).count();
        println!(
            "{:<18} {:>6} episodes  expert success {:>5.1}%  {:.1} s  {}",
            plan.name,
            index.episodes.len(),
            100.0 * successes as f64 / index.episodes.len().max(1) as f64,
            start.elapsed().as_secs_f64(),
            dir.display()
        );
    }
    Ok(())
}

/// `idx import kitchen`: relay data into an episode store, with a summary of what was kept.
pub fn import_kitchen(from: &Path, out: &Path, image_size: usize, fast: bool) -> Result<()> {
    let start = std::time::Instant::now();
    let render = crate::config::RenderConfig {
        fast,
        ..Default::default()
    };
    let summary = crate::data::import_kitchen(from, out, image_size, render)?;
    let index = &summary.index;
    let mut contexts = std::collections::BTreeMap::<String, usize>::new();
    for entry in &index.episodes {
        let names: Vec<&str> = entry
            .context
            .iter()
            .map(|&t| crate::envs::kitchen::SUBTASKS[t as usize].short)
            .collect();
        *contexts.entry(names.join("-")).or_default() += 1;
    }
    println!(
        "imported {} of {} episodes ({} transitions) into {} in {:.1} s",
        index.episodes.len(),
        summary.episodes_in_files,
        index.episodes.iter().map(|e| e.length).sum::<usize>(),
        out.display(),
        start.elapsed().as_secs_f64()
    );
    println!(
        "dropped as mislabelled (docs/reference.md §1.3): {:?}",
        summary.dropped_mislabelled
    );
    if summary.derived_orders {
        println!(
            "no completed_task_ids.npy: orders derived from the states; {} episode(s) reach fewer \
             than four subtasks and were dropped: {:?}",
            summary.dropped_incomplete.len(),
            summary.dropped_incomplete
        );
    }
    for (context, count) in contexts {
        println!("  {context:<12} {count:>4} episodes");
    }
    Ok(())
}

/// Every shape set that `configs` and the runs of `sweeps` need, by key: what `idx shapes` writes
/// for the exporter.
pub fn shapes_of(
    configs: &[std::path::PathBuf],
    sweeps: &[std::path::PathBuf],
    overrides: &[Override],
) -> Result<std::collections::BTreeMap<String, crate::artifacts::ShapeKey>> {
    let mut all: Vec<Config> = configs
        .iter()
        .map(|p| Config::load_with(p, overrides))
        .collect::<Result<_>>()?;
    for path in sweeps {
        let sweep = crate::sweep::Sweep::load_with(path, overrides)?;
        all.extend(sweep.runs.into_iter().map(|run| run.config));
    }
    Ok(all
        .iter()
        .flat_map(Config::shape_keys)
        .map(|key| (key.key(), key))
        .collect())
}

/// `idx shapes`: the JSON that `jax_export/export.py --shapes` reads; `overrides` apply to every
/// config (and every sweep's base configs).
pub fn shapes(
    configs: &[std::path::PathBuf],
    sweeps: &[std::path::PathBuf],
    overrides: &[Override],
    out: Option<&Path>,
) -> Result<()> {
    anyhow::ensure!(
        !configs.is_empty() || !sweeps.is_empty(),
        "idx shapes: name --configs or --sweeps"
    );
    let shape_sets: serde_json::Map<String, serde_json::Value> =
        shapes_of(configs, sweeps, overrides)?
            .iter()
            .map(|(key, shape)| (key.clone(), crate::batch_layout::export_spec(shape)))
            .collect();
    let plan = serde_json::json!({
        "configs": configs,
        "sweeps": sweeps,
        "shape_sets": shape_sets,
    });
    let text = serde_json::to_string_pretty(&plan)? + "\n";
    match out {
        Some(path) => crate::atomic_file::write_atomic(path, text.as_bytes()),
        None => {
            print!("{text}");
            Ok(())
        }
    }
}

/// `idx shape-set FIELDS`: one shape set as `idx shapes` writes it, from the JSON of its key's
/// fields (the optional ones may be left out), for the exporter's tests and tools that build a
/// shape set without a config.
pub fn shape_set(fields: &str) -> Result<String> {
    let shape: crate::artifacts::ShapeKey =
        serde_json::from_str(fields).context("idx shape-set: the shape key's fields as JSON")?;
    Ok(serde_json::to_string(&crate::batch_layout::export_spec(
        &shape,
    ))?)
}

/// `idx import-checkpoint`: a reference checkpoint into an idx checkpoint of the config's
/// pretraining shape set for `objective` (or of the manifest's `shape_key`).
pub fn import_checkpoint(
    reference: &Path,
    objective: Objective,
    config: Option<&Path>,
    overrides: &[Override],
    shape_key: Option<&str>,
    out: &Path,
    artifacts_dir: &Path,
) -> Result<()> {
    let artifacts = crate::artifacts::Artifacts::open(artifacts_dir)?;
    let set = match (config, shape_key) {
        (Some(config), _) => {
            let config = Config::load_with(config, overrides)?;
            artifacts.shape_set(&config.pretrain_key(objective)?)?
        }
        (None, Some(key)) => {
            let set =
                artifacts.manifest.shape_sets.get(key).with_context(|| {
                    format!("no shape set {key} in {}", artifacts.dir.display())
                })?;
            anyhow::ensure!(
                set.shape.objective == objective.name() || objective == Objective::Bc,
                "shape set {key} is not {}'s",
                objective.name()
            );
            set
        }
        (None, None) => anyhow::bail!("give --config or --shape-key"),
    };
    let imported = crate::reference::flax_checkpoint::import(reference, set, out)?;
    println!(
        "imported {} ({} arrays, step {}) into {} as {}",
        imported.source.display(),
        imported.arrays,
        imported.step,
        out.display(),
        set.shape.key()
    );
    if !imported.ignored_fields.is_empty() {
        println!(
            "  left out the reference-only fields {} (see docs/compare-reference.md)",
            imported.ignored_fields.join(", ")
        );
    }
    Ok(())
}

/// `idx video`: episodes of a store as MP4 videos in `out` (the first 3 where `episodes` is
/// empty), named by the env, context, seed, episode and outcome.
pub fn dataset_videos(store_dir: &Path, episodes: &[usize], out: &Path) -> Result<()> {
    crate::video::require_ffmpeg("idx video", "read the store from Python (docs/datasets.md)")?;
    let (store, index) = crate::data::Store::open(store_dir)?;
    let mut ids: Vec<usize> = match episodes.is_empty() {
        true => (0..index.episodes.len().min(3)).collect(),
        false => episodes.to_vec(),
    };
    ids.sort_unstable();
    ids.dedup();
    let size = store.info.image_size;
    let mut videos = Vec::new();
    for id in ids {
        let entry = index.episodes.get(id).with_context(|| {
            format!(
                "{}: no episode {id} (it holds {})",
                store_dir.display(),
                index.episodes.len()
            )
        })?;
        let episode = store.load(entry)?;
        let frames: Vec<Vec<u8>> = episode
            .frames
            .chunks(size * size * 3)
            .map(<[u8]>::to_vec)
            .collect();
        let name = crate::video::video_name(
            &snake_case(&store.info.env),
            &entry.context,
            entry.seed,
            id,
            entry.success,
        );
        videos.push((out.join(name), frames));
    }
    crate::video::write_mp4s(&videos, size, size)?;
    for (path, frames) in &videos {
        println!("wrote {} ({} frames)", path.display(), frames.len());
    }
    Ok(())
}

/// A store's env name (`PointMass`) as configs spell it (`point_mass`), as rollout videos are named.
fn snake_case(name: &str) -> String {
    let mut out = String::new();
    for (i, c) in name.chars().enumerate() {
        if c.is_ascii_uppercase() && i > 0 {
            out.push('_');
        }
        out.push(c.to_ascii_lowercase());
    }
    out
}

/// Where an import writes without `--out`: `data/<the dataset's name>` (a file's without its
/// extension).
pub fn default_import_dir(from: &Path) -> std::path::PathBuf {
    let name = from
        .file_stem()
        .map_or_else(|| "imported".into(), |n| n.to_string_lossy().into_owned());
    Path::new("data").join(name)
}

/// `idx import lerobot`, with a summary of what was imported.
pub fn import_lerobot(
    from: &Path,
    out: &Path,
    options: &crate::lerobot::ImportOptions,
) -> Result<()> {
    let start = std::time::Instant::now();
    let index = crate::lerobot::import_lerobot(from, out, options)?;
    print_import(&index, &from.display().to_string(), out, start);
    Ok(())
}

/// `idx import robomimic`, with a summary of what was imported.
pub fn import_robomimic(
    from: &[std::path::PathBuf],
    out: &Path,
    options: &crate::robomimic::ImportOptions,
) -> Result<()> {
    let start = std::time::Instant::now();
    let index = crate::robomimic::import_robomimic(from, out, options)?;
    let names: Vec<String> = from.iter().map(|p| p.display().to_string()).collect();
    print_import(&index, &names.join(", "), out, start);
    Ok(())
}

/// What an import of a dataset in another format wrote: episodes, transitions and tasks.
fn print_import(index: &crate::data::Index, from: &str, out: &Path, start: std::time::Instant) {
    let mut tasks = std::collections::BTreeMap::<i64, usize>::new();
    for entry in &index.episodes {
        *tasks.entry(entry.context[0] as i64).or_default() += 1;
    }
    println!(
        "imported {} episodes ({} transitions, {} tasks) of {} into {} in {:.1} s",
        index.episodes.len(),
        index.episodes.iter().map(|e| e.length).sum::<usize>(),
        tasks.len(),
        from,
        out.display(),
        start.elapsed().as_secs_f64()
    );
    for (task, count) in tasks {
        println!("  task {task:>4}: {count:>6} episodes");
    }
}

/// `idx export lerobot`, with a summary of what was written.
pub fn export_lerobot(
    store: &Path,
    out: &Path,
    codec: crate::lerobot::VideoCodec,
    fps: u32,
) -> Result<()> {
    let start = std::time::Instant::now();
    let options = crate::lerobot::ExportOptions { codec, fps };
    let done = crate::lerobot::export_lerobot(store, out, &options)?;
    println!(
        "wrote {} episodes ({} frames, {} tasks, {:.2} MB of video) to {} in {:.1} s",
        done.episodes,
        done.frames,
        done.tasks,
        done.video_bytes as f64 / 1e6,
        out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
