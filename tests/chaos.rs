//! Random kills, compared bit for bit: `idx generate`, `idx run` and a 2-worker `idx sweep` are
//! killed with SIGKILL at seeded random moments, resumed after each kill, and their every file
//! then compared with an uninterrupted run's, byte for byte (tests/common/same_files.rs names
//! what is left out: timing fields, logs and measured head widths).
//!
//! `IDX_CHAOS_KILLS` (default 2 per command) and `IDX_CHAOS_SEED` choose the kills; `make chaos
//! KILLS=N` runs more.

use idx::seeded::SplitMix64;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::same_files::assert_same_files;
use common::{idx, succeeded};

fn kills() -> (u64, usize) {
    let seed = std::env::var("IDX_CHAOS_SEED").map_or(1, |s| s.parse().expect("IDX_CHAOS_SEED"));
    let count = std::env::var("IDX_CHAOS_KILLS").map_or(2, |s| s.parse().expect("IDX_CHAOS_KILLS"));
    (seed, count)
}

/// Runs `command` (made afresh for each start, `resume` after the first), killing its whole
/// process group with SIGKILL after each of `moments`, then lets it finish. Returns what each
/// kill met, or, where the first start finished before its kill, how long that start took.
fn run_with_kills(
    command: impl Fn(bool) -> Command,
    moments: &[Duration],
) -> Result<Vec<String>, Duration> {
    let mut report = Vec::new();
    for (i, &moment) in moments.iter().enumerate() {
        let mut child = command(i > 0)
            .process_group(0)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let start = Instant::now();
        let finished = loop {
            if let Some(status) = child.try_wait().unwrap() {
                break Some(status);
            }
            if start.elapsed() >= moment {
                break None;
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        match finished {
            Some(status) => {
                assert!(
                    status.success(),
                    "start {i} failed before its kill: {status}"
                );
                if i == 0 {
                    return Err(start.elapsed());
                }
                report.push(format!(
                    "kill {i} at {moment:.2?}: the command had finished"
                ));
            }
            None => {
                // SAFETY: kill(2) of the child's process group (it leads it: process_group(0)).
                assert_eq!(
                    unsafe { libc::kill(-(child.id() as i32), libc::SIGKILL) },
                    0
                );
                child.wait().unwrap();
                // As a requeued job starts after the old one is gone: every process of the
                // group has exited (a worker can take a moment, inside a sync, to die).
                let start = Instant::now();
                while live_members(child.id()) > 0 {
                    assert!(
                        start.elapsed() < Duration::from_secs(60),
                        "the group outlived SIGKILL"
                    );
                    std::thread::sleep(Duration::from_millis(10));
                }
                report.push(format!("kill {i} at {moment:.2?}"));
            }
        }
    }
    succeeded(&mut command(!moments.is_empty()));
    Ok(report)
}

/// Processes of process group `group` that have not exited (zombies, whose files are closed and
/// locks released, do not count: an init that does not reap would keep them).
fn live_members(group: u32) -> usize {
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return 0;
    };
    entries
        .flatten()
        .filter_map(|e| std::fs::read_to_string(e.path().join("stat")).ok())
        .filter(|stat| {
            // pid (comm) state ppid pgrp …: the fields after the command's closing parenthesis.
            let fields: Vec<&str> = stat
                .rsplit_once(')')
                .map_or("", |(_, rest)| rest)
                .split_whitespace()
                .collect();
            fields.len() > 2 && fields[0] != "Z" && fields[2] == group.to_string()
        })
        .count()
}

/// Seeded kill moments for a command whose uninterrupted run takes `span`: the k-th start (from
/// 0) is killed within the first 1/(k+1) of it, as each resumed start has less left to do.
fn moments(span: Duration, seed: u64, count: usize) -> Vec<Duration> {
    let mut rng = SplitMix64::new(seed);
    (0..count)
        .map(|k| span.mul_f64((0.05 + 0.9 * rng.uniform_f64()) / (k + 1) as f64))
        .collect()
}

/// The kill moments are fractions of an uninterrupted run's time: one test at a time, so that
/// the two agree.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Runs `args` whole (timed), then again with kills and resumes, and compares.
fn check(what: &str, args: &[&str], resume: &[&str], seed: u64) {
    let _alone = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (base_seed, count) = kills();
    let tmp = tempfile::tempdir().unwrap();
    let whole = tmp.path().join("whole");
    let killed = tmp.path().join("killed");
    let command = |out: &Path, resuming: bool| {
        let mut command = idx(args);
        command.arg("--out").arg(out);
        if resuming {
            command.args(resume);
        }
        command
    };
    let start = Instant::now();
    succeeded(&mut command(&whole, false));
    let mut span = start.elapsed();
    // The uninterrupted run fills the compile cache; a first start that finishes before its kill
    // ran warm, and its own time sets the moments of a second try.
    let report = loop {
        let moments = moments(span, base_seed ^ seed, count);
        eprintln!("{what}: IDX_CHAOS_SEED={base_seed}, kills at {moments:.2?}");
        match run_with_kills(|resuming| command(&killed, resuming), &moments) {
            Ok(report) => break report,
            Err(warm) => {
                assert!(warm < span, "{what}: a start outran its kill twice");
                eprintln!("{what}: the first start finished in {warm:.1?}; again with its time");
                std::fs::remove_dir_all(&killed).unwrap();
                span = warm;
            }
        }
    };
    assert!(
        report.iter().any(|r| !r.ends_with("had finished")),
        "{what}: no kill met a running command: {report:?}"
    );
    let compared = assert_same_files(&whole, &killed, what);
    eprintln!(
        "{what}: uninterrupted {span:.1?}; {}; {compared} files compared, 0 differ",
        report.join(", ")
    );
}

#[test]
fn killed_generation_resumes_to_the_same_datasets() {
    check("idx generate", &["generate", "configs/smoke.yaml"], &[], 11);
}

#[test]
fn killed_run_resumes_to_the_same_files() {
    let tmp = tempfile::tempdir().unwrap();
    let config = common::smoke_with_id_only(&tmp.path().join("chaos.yaml"), "[id, states]", &[]);
    check("idx run", &["run", &config], &["--resume"], 12);
}

#[test]
fn killed_sweep_resumes_to_the_same_files() {
    check("idx sweep --workers 2", &common::SMOKE_SWEEP, &[], 13);
}
