//! `idx sweep`: a grid over base configs, run as `idx run` processes that share their datasets and
//! pretrained encoders. Runs that differ only in finetuning size, seed and context, and batch heads,
//! run as one process (`idx run-group`), so that their heads train as vmapped learners (`run::heads`).
//!
//! ```text
//! <out>/sweep.json                 the resolved grid: every run's facts (what `idx report` reads)
//!       runs/<id>/config.yaml      each run's resolved config, and its `idx run` directory
//!       runs/<id>/log.txt          the run's output, appended across attempts
//!       shared/data/…              datasets, one per distinct plan (see `run::RunOptions::shared`)
//!       shared/pretrain/…          encoders, one per distinct pretraining stage
//!       shared/finetune/…          chunks of batched heads; shared/head_widths.json
//!       sweep.sbatch               with --slurm: the job-array script
//! ```
//!
//! A run is finished when its `summary.json` exists; a rerun skips it. An unfinished run resumes
//! from its checkpoints (`idx run --resume`). A worker that fails or is killed fails its run only;
//! the others go on, and the sweep reports the failures at the end.

mod gpus;
pub use gpus::visible_gpus;
mod grid;
mod slurm;

pub use grid::{RunFacts, Sweep};

use crate::artifacts::Artifacts;
use crate::config::Override;
use crate::runtime::Device;
use anyhow::{bail, ensure, Context, Result};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;

pub struct SweepOptions {
    pub out: Option<PathBuf>,
    /// Runs at once, each an `idx run` process.
    pub workers: usize,
    /// Simulation threads per run.
    pub threads: Option<usize>,
    /// Run only shard `i` of `n` (runs `i`, `i + n`, … in grid order).
    pub shard: Option<(usize, usize)>,
    /// Write a SLURM job-array script with this many array tasks instead of running.
    pub slurm: Option<usize>,
    pub device: Device,
    pub artifacts_dir: PathBuf,
    /// `--set` overrides, applied to every base config before the grid's axes.
    pub overrides: Vec<Override>,
}

/// How one run of the sweep ended in this invocation.
#[derive(Clone, Debug, PartialEq)]
pub enum RunStatus {
    /// Finished by an earlier invocation.
    Skipped,
    Finished,
    /// Stopped by Ctrl-C or SIGTERM; a rerun resumes it from its checkpoints.
    Interrupted,
    Failed(String),
}

pub fn default_out(sweep: &Sweep) -> PathBuf {
    Path::new("runs").join(format!("sweep-{}", sweep.name))
}

/// Parses `i/n`, with `i < n`.
pub fn parse_shard(text: &str) -> Result<(usize, usize)> {
    let parsed = text
        .split_once('/')
        .and_then(|(i, n)| Some((i.parse().ok()?, n.parse().ok()?)));
    match parsed {
        Some((i, n)) if i < n => Ok((i, n)),
        _ => bail!("--shard {text}: expected I/N with 0 <= I < N, e.g. 0/4"),
    }
}

/// Resolves the grid, checks every run before any starts, then runs (or, with `--slurm`,
/// schedules) the pending ones. Returns each selected run's status.
pub fn sweep(path: &Path, options: &SweepOptions) -> Result<Vec<(String, RunStatus)>> {
    let sweep = Sweep::load_with(path, &options.overrides)?;
    let artifacts = Artifacts::open(&options.artifacts_dir)?;
    for run in &sweep.runs {
        run.config.check_exported(&artifacts).with_context(|| {
            format!(
                "{}: the run {} needs a graph that is not exported",
                path.display(),
                run.facts.id
            )
        })?;
    }
    let out = options.out.clone().unwrap_or_else(|| default_out(&sweep));
    if options.slurm.is_none() {
        let configs: Vec<&crate::config::Config> = sweep.runs.iter().map(|r| &r.config).collect();
        crate::run::check_workers_device_frames(&configs, options.device, options.workers)?;
    }
    write_plan(&out, &sweep)?;
    if let Some(tasks) = options.slurm {
        let script = slurm::write_script(path, &out, &sweep, tasks, options)?;
        println!(
            "{} runs in {tasks} array tasks; submit with: sbatch {}",
            sweep.runs.len(),
            script.display()
        );
        return Ok(Vec::new());
    }
    let selected: Vec<&grid::PlannedRun> = sweep
        .runs
        .iter()
        .enumerate()
        .filter(|(i, _)| options.shard.is_none_or(|(k, n)| i % n == k))
        .map(|(_, run)| run)
        .collect();
    let bar = crate::progress::bar(selected.len() as u64, &sweep.name, "runs");
    // One status per selected run, by its place in `selected`; workers take pending places in order.
    let statuses: Vec<Mutex<Option<RunStatus>>> = selected
        .iter()
        .map(|run| {
            let dir = run_dir(&out, &run.facts.id);
            let done = dir.join("summary.json").exists();
            if done {
                // A finished run's worker is done: a pid file a killed sweep left is stale.
                let _ = std::fs::remove_file(dir.join("worker.pid"));
            }
            Mutex::new(done.then_some(RunStatus::Skipped))
        })
        .collect();
    bar.inc(
        statuses
            .iter()
            .filter(|s| s.lock().expect("no panics").is_some())
            .count() as u64,
    );
    let groups = pending_groups(&selected, &statuses)?;
    let pending = Mutex::new(std::collections::VecDeque::from(groups));
    // With --device cuda each worker's processes see one GPU of their own.
    let gpus = match options.device {
        Device::Cuda => Some(gpus::for_workers(options.workers)?),
        _ => None,
    };
    crate::interrupt::install();
    std::thread::scope(|scope| {
        for worker in 0..options.workers.max(1) {
            let gpu = gpus.as_ref().map(|g| g[worker].as_str());
            let (pending, selected, statuses, bar, out) =
                (&pending, &selected, &statuses, &bar, &out);
            scope.spawn(move || work(pending, selected, statuses, bar, out, options, gpu));
        }
    });
    bar.finish_and_clear();
    // Runs an interrupt kept from starting have no status and are left out.
    let statuses: Vec<(String, RunStatus)> = selected
        .iter()
        .zip(statuses)
        .filter_map(|(run, status)| {
            let status = status.into_inner().expect("no panics")?;
            Some((run.facts.id.clone(), status))
        })
        .collect();
    print_statuses(&out, &statuses);
    let failed: Vec<&str> = statuses
        .iter()
        .filter(|(_, s)| matches!(s, RunStatus::Failed(_)))
        .map(|(id, _)| id.as_str())
        .collect();
    ensure!(
        failed.is_empty(),
        "{} of {} runs failed ({}); their logs are runs/<id>/log.txt under {}; rerun the same \
         `idx sweep` to retry them (finished runs are skipped)",
        failed.len(),
        statuses.len(),
        failed.join(", "),
        out.display()
    );
    ensure!(
        !crate::interrupt::requested(),
        "interrupted; rerun the same `idx sweep` to continue"
    );
    Ok(statuses)
}

/// The pending runs (those without a status) in groups that run as one process, so that their
/// heads batch (see `group_key`).
fn pending_groups(
    selected: &[&grid::PlannedRun],
    statuses: &[Mutex<Option<RunStatus>>],
) -> Result<Vec<Vec<usize>>> {
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut keys: Vec<Option<String>> = Vec::new();
    for i in (0..selected.len()).filter(|&i| statuses[i].lock().expect("no panics").is_none()) {
        let key = group_key(&selected[i].config)?;
        match keys.iter().position(|k| key.is_some() && k == &key) {
            Some(g) => groups[g].push(i),
            None => {
                groups.push(vec![i]);
                keys.push(key);
            }
        }
    }
    Ok(groups)
}

/// One worker: takes pending groups in order, runs each as one process, and records every run's
/// status, until none is left or an interrupt asks it to stop.
fn work(
    pending: &Mutex<std::collections::VecDeque<Vec<usize>>>,
    selected: &[&grid::PlannedRun],
    statuses: &[Mutex<Option<RunStatus>>],
    bar: &indicatif::ProgressBar,
    out: &Path,
    options: &SweepOptions,
    gpu: Option<&str>,
) {
    loop {
        if crate::interrupt::requested() {
            return;
        }
        let Some(group) = pending.lock().expect("no panics").pop_front() else {
            return;
        };
        let ids: Vec<&str> = group
            .iter()
            .map(|&i| selected[i].facts.id.as_str())
            .collect();
        for id in &ids {
            say(bar, format!("start  {id}"));
        }
        let ended = execute(out, &ids, options, gpu);
        for (&i, id) in group.iter().zip(&ids) {
            let done = run_dir(out, id).join("summary.json").exists();
            let status = match &ended {
                Ok(()) if done => RunStatus::Finished,
                _ if crate::interrupt::requested() => RunStatus::Interrupted,
                Ok(()) => RunStatus::Failed("wrote no summary.json".into()),
                Err(e) => RunStatus::Failed(format!("{e:#}")),
            };
            match &status {
                RunStatus::Failed(why) => say(bar, format!("FAILED {id}: {why}")),
                RunStatus::Interrupted => say(bar, format!("stopped {id}")),
                _ => say(bar, format!("done   {id}")),
            }
            bar.inc(1);
            *statuses[i].lock().expect("no panics") = Some(status);
        }
    }
}

/// A per-run status line: above the bar on a terminal, else plainly on stderr (the bar's log
/// lines are throttled and would drop it).
fn say(bar: &indicatif::ProgressBar, line: String) {
    match crate::progress::on_terminal() {
        false => eprintln!("{line}"),
        true => bar.println(line),
    }
}

pub fn run_dir(out: &Path, id: &str) -> PathBuf {
    out.join("runs").join(id)
}

/// `sweep.json` and every run's config. A sweep may grow (new grid points join the finished
/// ones), but a directory whose runs the grid drops or changes is refused.
fn write_plan(out: &Path, sweep: &Sweep) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let facts: Vec<&RunFacts> = sweep.runs.iter().map(|r| &r.facts).collect();
    let plan_path = out.join("sweep.json");
    let existing = match std::fs::read(&plan_path) {
        Ok(text) => Some(text),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(e).with_context(|| format!("reading {}", plan_path.display())),
    };
    if let Some(text) = &existing {
        // Compared as JSON, field by field, so facts that a newer idx records are not changes.
        let before: Vec<serde_json::Value> = serde_json::from_slice(text)
            .with_context(|| format!("{} is not a sweep plan", plan_path.display()))?;
        // Through the text, as the old plan was: an f32 lr read back from JSON is an f64.
        let now: Vec<serde_json::Value> = serde_json::from_slice(&serde_json::to_vec(&facts)?)?;
        let kept = |old: &serde_json::Value| {
            let Some(fields) = old.as_object() else {
                return false;
            };
            now.iter()
                .any(|new| fields.iter().all(|(k, v)| new.get(k) == Some(v)))
        };
        let lost = before.iter().find(|old| !kept(old));
        ensure!(
            lost.is_none(),
            "{} holds another sweep's grid ({}: this grid drops or changes its run {}); choose \
             another --out or delete it",
            out.display(),
            plan_path.display(),
            lost.and_then(|r| r["id"].as_str()).unwrap_or("?")
        );
    }
    // Every shard of a SLURM array writes the plan at once: each through its own temporary file,
    // and only when the plan changed.
    let plan = serde_json::to_vec_pretty(&facts)?;
    if existing.as_deref() != Some(&plan[..]) {
        crate::atomic_file::write_atomic_shared(&plan_path, &plan)?;
    }
    for run in &sweep.runs {
        let dir = run_dir(out, &run.facts.id);
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = dir.join("config.yaml");
        if !path.exists() {
            crate::atomic_file::write_atomic_shared(
                &path,
                serde_yaml::to_string(&run.config)?.as_bytes(),
            )?;
        }
    }
    Ok(())
}

/// Runs that may share a process: those whose configs differ only in their name, finetuning size,
/// finetuning seeds and context, when they batch heads (`finetune.head_batches`). `None`: a run
/// alone. (Contexts whose pretraining differs get different encoders, so their heads still train
/// apart, in the one process.)
fn group_key(config: &crate::config::Config) -> Result<Option<String>> {
    let Some(finetune) = &config.finetune else {
        return Ok(None);
    };
    let encoders = finetune
        .representations
        .iter()
        .all(|r| r.encoder().is_some());
    if finetune.head_batches.is_empty() || finetune.head_width == Some(1) || !encoders {
        return Ok(None);
    }
    let mut key = config.clone();
    key.name.clear();
    let finetune = key.finetune.as_mut().expect("checked above");
    finetune.episodes = 0;
    finetune.seeds = None;
    key.env.finetune_task = 0;
    Ok(Some(serde_yaml::to_string(&key)?))
}

/// A group of runs as one child process: `idx run` for one, `idx run-group` for several. The
/// output goes to the first run's `log.txt`; the others' logs say where it is. With `gpu`, the
/// process sees that GPU alone.
fn execute(out: &Path, ids: &[&str], options: &SweepOptions, gpu: Option<&str>) -> Result<()> {
    let dirs: Vec<PathBuf> = ids.iter().map(|id| run_dir(out, id)).collect();
    let log_path = dirs[0].join("log.txt");
    let open_log = |path: &Path| {
        std::fs::File::options()
            .create(true)
            .append(true)
            .open(path)
            .with_context(|| format!("opening {}", path.display()))
    };
    let log = open_log(&log_path)?;
    for dir in &dirs[1..] {
        use std::io::Write;
        writeln!(
            open_log(&dir.join("log.txt"))?,
            "finetuned in one process with {}; its output is in {}",
            ids.join(", "),
            log_path.display()
        )?;
    }
    let exe = std::env::current_exe().context("finding the idx binary")?;
    let mut command = Command::new(exe);
    command
        .arg("--artifacts")
        .arg(&options.artifacts_dir)
        .arg("--device")
        .arg(options.device.name());
    match dirs.as_slice() {
        [dir] => command
            .arg("run")
            .arg(dir.join("config.yaml"))
            .arg("--out")
            .arg(dir)
            .arg("--resume"),
        _ => command.arg("run-group").args(&dirs),
    };
    command
        .arg("--shared")
        .arg(out.join("shared"))
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log);
    if let Some(threads) = options.threads {
        command.arg("--threads").arg(threads.to_string());
    }
    if let Some(gpu) = gpu {
        command.env("CUDA_VISIBLE_DEVICES", gpu);
    }
    let mut child = command.spawn().context("starting idx run")?;
    for dir in &dirs {
        let pid = child.id().to_string();
        crate::atomic_file::write_atomic(&dir.join("worker.pid"), pid.as_bytes())?;
    }
    let status = child.wait().context("waiting for idx run")?;
    for dir in &dirs {
        let _ = std::fs::remove_file(dir.join("worker.pid"));
    }
    ensure!(
        status.success(),
        "idx run ended with {status}; see {}",
        log_path.display()
    );
    Ok(())
}

fn print_statuses(out: &Path, statuses: &[(String, RunStatus)]) {
    println!("{:<40} {:<9} success by representation", "run", "status");
    for (id, status) in statuses {
        let label = match status {
            RunStatus::Skipped => "skipped",
            RunStatus::Finished => "finished",
            RunStatus::Interrupted => "stopped",
            RunStatus::Failed(_) => "FAILED",
        };
        let summary = std::fs::read(run_dir(out, id).join("summary.json"))
            .ok()
            .and_then(|b| serde_json::from_slice::<Vec<crate::run::RepresentationSummary>>(&b).ok())
            .map(|rows| {
                rows.iter()
                    .map(|r| format!("{} {:.3}", r.representation, r.success_mean))
                    .collect::<Vec<_>>()
                    .join(", ")
            })
            .unwrap_or_default();
        println!("{id:<40} {label:<9} {summary}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sweep_directory_takes_more_runs_but_not_changed_ones() {
        let dir = tempfile::tempdir().unwrap();
        let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/smoke_sweep.yaml");
        let load = |grid: &str| {
            let path = dir.path().join("sweep.yaml");
            let text = format!("name: t\ngrids:\n  - base: [{}]\n{grid}", base.display());
            std::fs::write(&path, text).unwrap();
            Sweep::load(&path).unwrap()
        };
        let out = dir.path().join("out");
        write_plan(&out, &load("    seed: [0, 1]\n")).unwrap();
        write_plan(&out, &load("    seed: [0, 1, 2]\n")).unwrap();
        let facts: Vec<RunFacts> =
            serde_json::from_slice(&std::fs::read(out.join("sweep.json")).unwrap()).unwrap();
        assert_eq!(facts.len(), 3);
        let err = format!(
            "{:#}",
            write_plan(&out, &load("    seed: [0, 1]\n")).unwrap_err()
        );
        assert!(
            err.contains("drops or changes its run smoke_sweep-s2"),
            "{err}"
        );
    }

    #[test]
    fn runs_differing_in_size_seed_and_context_share_a_group() {
        let dir = tempfile::tempdir().unwrap();
        let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/smoke_sweep.yaml");
        let path = dir.path().join("sweep.yaml");
        let grid = "    representation: [id, pixels_aug]\n    finetune_episodes: [1, 2]\n    \
                    seed: [0, 1]\n";
        let text = format!("name: t\ngrids:\n  - base: [{}]\n{grid}", base.display());
        std::fs::write(&path, text).unwrap();
        let sweep = Sweep::load(&path).unwrap();
        let keys: Vec<Option<String>> = sweep
            .runs
            .iter()
            .map(|r| group_key(&r.config).unwrap())
            .collect();
        // The 4 ID runs form one group; each Pixels+Aug run (no encoder to share) is alone.
        let (id, pixels) = keys.split_at(4);
        assert!(id.iter().all(|k| k.is_some() && k == &id[0]), "{id:?}");
        assert!(pixels.iter().all(Option::is_none));
        // Another context joins the group (the point mass has one; the key ignores which).
        let mut other = sweep.runs[0].config.clone();
        other.env.finetune_task = 3;
        assert_eq!(group_key(&other).unwrap(), id[0]);
        // Another pretraining schedule, or a width of 1, does not.
        let mut other = sweep.runs[0].config.clone();
        other.pretrain.as_mut().unwrap().steps += 1;
        assert_ne!(group_key(&other).unwrap(), id[0]);
        let mut fixed = sweep.runs[0].config.clone();
        fixed.finetune.as_mut().unwrap().head_width = Some(1);
        assert_eq!(
            group_key(&fixed).unwrap(),
            None,
            "a width of 1 batches nothing"
        );
    }
}
