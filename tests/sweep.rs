//! `idx sweep` and `idx report` through the real binary: the smoke sweep (2 representations × 2
//! finetuning sizes × 2 seeds on the real point mass) with one worker killed part-way, the rerun
//! that completes it without repeating a finished run, deduplication (one pretraining), and every
//! figure and table of the report. `make sweep-report` writes the same report into docs/sweep_report.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant, SystemTime};

mod common;
use common::{browser, idx, paths_under, root};

/// The modification time and bytes of every finished run's summary.
fn finished(out: &Path) -> BTreeMap<String, (SystemTime, Vec<u8>)> {
    let mut done = BTreeMap::new();
    let Ok(entries) = std::fs::read_dir(out.join("runs")) else {
        return done;
    };
    for entry in entries {
        let dir = entry.unwrap().path();
        let summary = dir.join("summary.json");
        if let Ok(meta) = std::fs::metadata(&summary) {
            let name = dir.file_name().unwrap().to_string_lossy().into_owned();
            done.insert(
                name,
                (meta.modified().unwrap(), std::fs::read(&summary).unwrap()),
            );
        }
    }
    done
}

/// The pid of a run in progress, once at least one other run has finished.
fn running_worker(out: &Path) -> Option<(String, i32)> {
    if finished(out).is_empty() {
        return None;
    }
    for entry in std::fs::read_dir(out.join("runs")).ok()? {
        let dir = entry.ok()?.path();
        // A run still under way: its process exists and has not written its summary.
        if dir.join("summary.json").exists() {
            continue;
        }
        if let Ok(pid) = std::fs::read_to_string(dir.join("worker.pid")) {
            let name = dir.file_name()?.to_string_lossy().into_owned();
            return Some((name, pid.trim().parse().ok()?));
        }
    }
    None
}

fn steps(csv: &Path) -> Vec<u64> {
    let text = std::fs::read_to_string(csv).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect()
}

#[test]
fn smoke_sweep_survives_a_killed_worker_shares_its_stages_and_reports() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("sweep");
    let out_arg = out.to_str().unwrap();
    let args = [
        "sweep",
        "sweeps/smoke.yaml",
        "--out",
        out_arg,
        "--workers",
        "2",
        "--threads",
        "1",
    ];

    // First attempt: kill one worker (an `idx run` process) while it runs.
    let mut sweep = idx(&args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let (victim, pid) = loop {
        if let Some(found) = running_worker(&out) {
            break found;
        }
        assert!(sweep.try_wait().unwrap().is_none(), "the sweep ended early");
        assert!(
            started.elapsed() < Duration::from_secs(600),
            "no run finished"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    // SAFETY: a plain kill(2) of the worker's pid.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0);
    let first = sweep.wait_with_output().unwrap();
    assert!(!first.status.success(), "a killed run must fail the sweep");
    let before = finished(&out);
    // (The victim may have written its summary in the instant before the kill; then it counts as
    // finished and the rerun keeps it.)
    assert!(
        String::from_utf8_lossy(&first.stderr).contains(&format!("FAILED {victim}")),
        "the killed run is reported"
    );
    let killed_log = std::fs::read_to_string(out.join("runs").join(&victim).join("log.txt"));
    assert!(killed_log.is_ok(), "the killed run keeps its log");

    // The rerun completes the grid and repeats no finished run.
    let second = idx(&args).output().unwrap();
    let stdout = String::from_utf8_lossy(&second.stdout);
    assert!(
        second.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&second.stderr)
    );
    let after = finished(&out);
    assert_eq!(after.len(), 8, "{stdout}");
    for (run, summary) in &before {
        assert_eq!(&after[run], summary, "{run} ran again");
        assert!(
            stdout
                .lines()
                .any(|l| l.starts_with(run.as_str()) && l.contains("skipped")),
            "{stdout}"
        );
    }
    for run in after.keys() {
        common::summary_matching_evaluations(&out.join("runs").join(run));
        // The killed run resumed its stage: no training step logged twice or skipped.
        for csv in glob_csvs(&out.join("runs").join(run)) {
            let logged = steps(&csv);
            let mut unique = logged.clone();
            unique.dedup();
            assert_eq!(logged, unique, "{}", csv.display());
        }
    }

    // Deduplication: one pretraining for the one pretrained representation, one copy of each
    // dataset (two finetuning seeds, each with its validation split, and the pretraining pair).
    let pretrained: Vec<PathBuf> = dirs(&out.join("shared/pretrain"));
    assert_eq!(pretrained.len(), 1, "{pretrained:?}");
    assert!(pretrained[0].join("done.json").exists());
    assert_eq!(
        steps(&pretrained[0].join("train.csv")),
        std::iter::once(1)
            .chain((1..=6).map(|i| i * 10))
            .collect::<Vec<_>>()
    );
    assert_eq!(dirs(&out.join("shared/data")).len(), 6);

    // Batched heads: the four ID runs (2 sizes x 2 seeds) share a process, which measured the
    // head widths 1 and 4 once; each ID head trained alone or as one of a chunk of 4.
    let widths: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("shared/head_widths.json")).unwrap())
            .unwrap();
    let (shape, times) = widths.as_object().unwrap().iter().next().unwrap();
    assert!(shape.contains("finetune_bc"), "{widths}");
    let measured: Vec<&String> = times["seconds_per_head_step"]
        .as_object()
        .unwrap()
        .keys()
        .collect();
    assert_eq!(measured, ["1", "4"], "{widths}");
    let chunks = match out.join("shared/finetune").exists() {
        true => dirs(&out.join("shared/finetune")),
        false => Vec::new(),
    };
    for run in after.keys().filter(|run| run.contains("-id-")) {
        let seed = run.chars().last().unwrap();
        let head = out
            .join("runs")
            .join(run)
            .join(format!("finetune/id/seed-{seed}"));
        let in_chunk = head.join("head.json").exists();
        assert_eq!(in_chunk, !chunks.is_empty(), "{run}");
        assert_eq!(!in_chunk, head.join("done.json").exists(), "{run}");
    }
    assert!(chunks.len() <= 1, "{chunks:?}");

    // The probes: state and ID regressed each way, trained once, read by every ID run.
    assert_eq!(dirs(&out.join("shared/probe")).len(), 4);
    for run in after.keys().filter(|run| run.contains("-id-")) {
        let path = out.join("runs").join(run).join("probes.json");
        let probes: serde_json::Value =
            serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
        let probes = probes.as_array().unwrap();
        let pairs: Vec<String> = probes
            .iter()
            .map(|p| {
                format!(
                    "{}>{}",
                    p["source"].as_str().unwrap(),
                    p["target"].as_str().unwrap()
                )
            })
            .collect();
        assert_eq!(
            pairs,
            ["state>state", "state>id", "id>state", "id>id"],
            "{run}"
        );
        for p in probes {
            assert!(p["val_loss"].as_f64().unwrap().is_finite(), "{run}: {p}");
        }
    }

    // The report: every figure as PNG and SVG, and the tables.
    let report = out.join("report");
    common::succeeded(&mut idx(&[
        "report",
        out_arg,
        "--out",
        report.to_str().unwrap(),
    ]));
    for stem in idx::report::FIGURES {
        for ext in ["png", "svg"] {
            let path = report.join(format!("{stem}.{ext}"));
            let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
            assert!(size > 1000, "{} is missing or empty", path.display());
        }
    }
    let markdown = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(markdown.contains("| | 1 | 2 |"), "{markdown}");
    assert!(
        markdown.contains("| id |") && markdown.contains("| pixels_aug |"),
        "{markdown}"
    );
    assert!(
        markdown.contains("| | state | id |"),
        "the cross-representation table: {markdown}"
    );
    // The ID encoder's validation loss curve, read through the runs' pretrain_stages.json.
    assert!(
        markdown.contains("| id 60 steps, lr "),
        "the pretraining-loss table: {markdown}"
    );

    // results.csv: pandas reads it, a row per policy, each matching its run's summary.json.
    common::pytest_outputs(
        "IDX_SWEEP_DIR",
        &out,
        "test_results_csv_matches_every_runs_summary",
    );
    // index.html in a real browser: every figure and video loads, and the page shows them.
    let videos = paths_under(&out.join("runs"))
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "mp4"))
        .count();
    browser::check_page(&out, idx::report::FIGURES.len(), videos);
}

fn dirs(path: &Path) -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(path)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    dirs.sort();
    dirs
}

fn glob_csvs(run: &Path) -> Vec<PathBuf> {
    (common::paths_under(run).into_iter())
        .filter(|p| {
            p.is_file()
                && p.file_name()
                    .is_some_and(|n| n == "train.csv" || n == "val.csv")
        })
        .collect()
}

#[test]
fn a_malformed_grid_is_refused_before_anything_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let sweep = tmp.path().join("bad.yaml");
    let base = root().join("configs/smoke_sweep.yaml");
    let out = tmp.path().join("out");
    for (grid, expected) in [
        (
            "    representation: [id]\n    learning_rate: [1]\n",
            "unknown field `learning_rate`",
        ),
        (
            "    finetune_episodes: []\n",
            "`grids[0].finetune_episodes` is an empty list",
        ),
    ] {
        let text = format!("name: bad\ngrids:\n  - base: [{}]\n{grid}", base.display());
        std::fs::write(&sweep, text).unwrap();
        let output = idx(&[
            "sweep",
            sweep.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success());
        assert!(
            stderr.contains("bad.yaml:") && stderr.contains(expected),
            "{stderr}"
        );
        assert!(!out.exists(), "a refused sweep created {}", out.display());
    }
}
