//! Helpers shared by the end-to-end tests.
#![allow(dead_code)]

use std::path::Path;

pub mod browser;
pub mod same_files;

/// The repository root: tests run the binary on the configs checked in there.
pub fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The `idx` binary, run from the repository root with `args`.
pub fn idx(args: &[&str]) -> std::process::Command {
    let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_idx"));
    command.current_dir(root()).args(args);
    command
}

/// Every file and directory under `dir`, at any depth.
pub fn paths_under(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut found = Vec::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(next) = pending.pop() {
        for entry in std::fs::read_dir(&next).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                pending.push(path.clone());
            }
            found.push(path);
        }
    }
    found
}

/// Runs `command` and returns its output; fails with its stderr unless it exited successfully.
pub fn succeeded(command: &mut std::process::Command) -> std::process::Output {
    let output = command
        .output()
        .unwrap_or_else(|e| panic!("{command:?}: {e}"));
    assert!(
        output.status.success(),
        "{command:?} failed:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

/// (step, value) rows of one column of a CSV log.
pub fn column(path: &Path, name: &str) -> Vec<(u64, f64)> {
    (read_csv_rows(path).iter())
        .map(|row| (row["step"].parse().unwrap(), row[name].parse().unwrap()))
        .collect()
}

/// A run directory's `summary.json`, checked against the evaluations it summarizes: for every
/// representation, each seed's count equals its `eval.csv` rows (the rollouts' success column),
/// and the mean is the mean of the seeds' rates. A summary written from anything but the
/// evaluations fails this. Returns the summary's rows.
pub fn summary_matching_evaluations(run_dir: &Path) -> Vec<serde_json::Value> {
    let path = run_dir.join("summary.json");
    let text = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let summary: serde_json::Value = serde_json::from_slice(&text).unwrap();
    let rows = summary.as_array().unwrap().clone();
    for row in &rows {
        let name = row["representation"].as_str().unwrap();
        let mut rates = Vec::new();
        for seed in row["seeds"].as_array().unwrap() {
            let index = seed["seed_index"].as_u64().unwrap();
            let csv = run_dir
                .join("finetune")
                .join(name)
                .join(format!("seed-{index}"))
                .join("eval.csv");
            let successes: Vec<u64> = column(&csv, "success")
                .iter()
                .map(|&(_, success)| success as u64)
                .collect();
            assert_eq!(
                seed["episodes"].as_u64(),
                Some(successes.len() as u64),
                "{name} seed {index}: episodes against {}",
                csv.display()
            );
            assert_eq!(
                seed["successes"].as_u64(),
                Some(successes.iter().sum()),
                "{name} seed {index}: successes against {}",
                csv.display()
            );
            rates.push(successes.iter().sum::<u64>() as f64 / successes.len() as f64);
        }
        let mean = rates.iter().sum::<f64>() / rates.len() as f64;
        let reported = row["success_mean"].as_f64().unwrap();
        assert!(
            (reported - mean).abs() < 1e-12,
            "{name}: summary says {reported}, its evaluations give {mean}"
        );
    }
    rows
}

/// configs/smoke.yaml pretraining ID alone and finetuning `representations` (e.g. `[id, states]`),
/// with `more` text replacements, written to `path`.
pub fn smoke_with_id_only(path: &Path, representations: &str, more: &[(&str, &str)]) -> String {
    let mut text = std::fs::read_to_string(root().join("configs/smoke.yaml"))
        .unwrap()
        .replace("objectives: [id, bc, fd_i, fd_e, cont]", "objectives: [id]")
        .replace(
            "representations: [id, bc, fd_i, fd_e, cont, pixels_aug, states]",
            &format!("representations: {representations}"),
        );
    for (from, to) in more {
        assert!(text.contains(from), "smoke.yaml has no {from:?}");
        text = text.replace(from, to);
    }
    std::fs::write(path, text).unwrap();
    path.to_str().unwrap().to_string()
}

/// `idx sweep` on the smoke sweep with 2 workers of 1 thread each (add `--out`), each head
/// finetuned alone: with the width measured, where heads are kept (a run's own checkpoint, or a
/// chunk shared with other runs' heads) depends on timings and on which runs a resumed sweep has
/// left, though every head's results are the same.
pub const SMOKE_SWEEP: [&str; 8] = [
    "sweep",
    "sweeps/smoke.yaml",
    "--workers",
    "2",
    "--threads",
    "1",
    "--set",
    "finetune.head_width=1",
];

/// Runs one test of tests/python/outputs_check.py on an output directory, which `variable`
/// (IDX_RUN_DIR or IDX_SWEEP_DIR) names; it must pass.
pub fn pytest_outputs(variable: &str, dir: &Path, test: &str) {
    let output = std::process::Command::new(root().join(".venv/bin/python"))
        .args([
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "-W",
            "ignore",
        ])
        .arg(format!("tests/python/outputs_check.py::{test}"))
        .env(variable, dir)
        .current_dir(root())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success() && text.contains("1 passed"),
        "{test}:\n{text}{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// Every rollout video of a run: it decodes (ffprobe), with the policy's frame size and the
/// frames its eval.csv row implies (to the first success, or every step), and the outcome in
/// its name is that row's. For a run that records every rollout (`eval.episodes` at most
/// `eval.num_envs` and 2 × `per_outcome`), each policy has exactly its first `per_outcome`
/// successes and failures. Returns how many videos were checked.
pub fn check_videos(run: &Path, frame_size: u32, max_steps: usize, per_outcome: usize) -> usize {
    let mut checked = 0;
    for eval in paths_under(run)
        .into_iter()
        .filter(|p| p.ends_with("eval.json"))
    {
        let dir = eval.parent().unwrap();
        let result: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&eval).unwrap()).unwrap();
        let rows = read_csv_rows(&dir.join("eval.csv"));
        let listed: Vec<&str> = (result["videos"].as_array().into_iter().flatten())
            .map(|v| v.as_str().unwrap())
            .collect();
        for outcome in ["1", "0"] {
            let of_outcome: Vec<usize> = (0..rows.len())
                .filter(|&e| rows[e]["success"] == outcome)
                .collect();
            let kind = if outcome == "1" { "success" } else { "failure" };
            let expected: Vec<String> = (of_outcome.iter().take(per_outcome))
                .map(|e| format!("-episode_{e}-{kind}.mp4"))
                .collect();
            let got: Vec<&str> = listed
                .iter()
                .copied()
                .filter(|n| n.ends_with(&format!("-{kind}.mp4")))
                .collect();
            assert_eq!(
                got.len(),
                expected.len(),
                "{}: {kind} videos {got:?}",
                dir.display()
            );
            for (name, end) in got.iter().zip(&expected) {
                assert!(
                    name.ends_with(end.as_str()),
                    "{}: {name} is not the first {kind}s",
                    dir.display()
                );
            }
        }
        let on_disk = std::fs::read_dir(dir.join("videos")).map_or(0, |d| d.count());
        assert_eq!(
            on_disk,
            listed.len(),
            "{}: videos/ against eval.json",
            dir.display()
        );
        for video in result["videos"].as_array().into_iter().flatten() {
            let name = video.as_str().unwrap();
            let episode: usize = name
                .split("-episode_")
                .nth(1)
                .and_then(|rest| rest.split('-').next())
                .and_then(|e| e.parse().ok())
                .unwrap_or_else(|| panic!("{name}: no episode"));
            let row = &rows[episode];
            let success = row["success"] == "1";
            assert_eq!(
                name.ends_with("-success.mp4"),
                success,
                "{name}: the outcome against eval.csv"
            );
            assert!(
                name.contains(&format!("-seed_{}-", row["seed"])),
                "{name}: seed"
            );
            let first: i64 = row["first_success_step"].parse().unwrap();
            let frames = if success {
                first as usize + 1
            } else {
                max_steps + 1
            };
            let even = (frame_size + frame_size % 2) as usize;
            assert_eq!(
                video_frames(&dir.join(name)),
                (even, even, frames),
                "{name}"
            );
            checked += 1;
        }
    }
    checked
}

/// A CSV file's rows as column → cell maps.
pub fn read_csv_rows(path: &Path) -> Vec<std::collections::BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|line| {
            (header.iter().zip(line.split(',')))
                .map(|(h, c)| (h.to_string(), c.to_string()))
                .collect()
        })
        .collect()
}

/// An H.264 video's (width, height, decoded frames), by ffprobe; fails for any other codec.
pub fn video_frames(path: &Path) -> (usize, usize, usize) {
    let probe = succeeded(
        std::process::Command::new("ffprobe")
            .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
            .args([
                "-show_entries",
                "stream=codec_name,width,height,nb_read_frames",
            ])
            .args(["-of", "csv=p=0"])
            .arg(path),
    );
    let text = String::from_utf8_lossy(&probe.stdout);
    let fields: Vec<&str> = text.trim().split(',').collect();
    assert_eq!(fields.first(), Some(&"h264"), "{}: {text}", path.display());
    let number = |i: usize| fields[i].parse::<usize>().unwrap();
    (number(1), number(2), number(3))
}
