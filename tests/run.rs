//! `idx run` end to end through the real binary: every stage and representation on the smoke config
//! (real point-mass data), then exact resume after SIGINT and after SIGKILL.

use idx::artifacts::Artifacts;
use idx::config::{Config, Objective};
use idx::runtime::{Client, Device};
use idx::train::{load_params, Inference};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::{column, root, succeeded};

fn idx_run(config: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_idx"));
    command
        .current_dir(root())
        .arg("run")
        .arg(config)
        .arg("--out")
        .arg(out)
        .args(extra);
    command
}

/// (step, loss) of every row of a train.csv.
fn losses(path: &Path) -> Vec<(u64, f64)> {
    column(path, "loss")
}

fn mean(values: &[(u64, f64)]) -> f64 {
    values.iter().map(|(_, v)| v).sum::<f64>() / values.len() as f64
}

#[test]
fn smoke_config_runs_every_stage_and_representation() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let config_path = root().join("configs/smoke.yaml");
    let output = succeeded(&mut idx_run(&config_path, &out, &[]));
    let table = String::from_utf8_lossy(&output.stdout);
    eprintln!("{table}");
    let config = Config::load(&config_path).unwrap();
    assert!(out.join("config.yaml").exists());

    // Pretraining: finite, falling losses; the checkpoint reloads to the same encodings.
    let artifacts = Artifacts::open(&root().join("artifacts")).unwrap();
    let client = Client::open(Device::Cpu).unwrap();
    // The loss each objective trains its encoder with. FD-e's total is dominated by its stop-gradient
    // debug policy head, so its reconstruction term is checked; Cont's InfoNCE stays at ln 16 on 8
    // near-identical point-mass episodes in 150 steps (the encoder must tell frames apart by a
    // 1-pixel mass), so its stop-gradient target probe is checked instead.
    for (objective, metric) in [
        (Objective::Id, "loss"),
        (Objective::Bc, "loss"),
        (Objective::FdI, "loss"),
        (Objective::FdE, "rec_loss"),
        (Objective::Cont, "target_loss"),
    ] {
        let key = config.pretrain_key(objective).unwrap();
        let dir = idx::run::pretrain_dir(&out, &key);
        for file in ["train.csv", "val.csv", "done.json", "checkpoint.json"] {
            assert!(dir.join(file).exists(), "{}: no {file}", dir.display());
        }
        assert!(losses(&dir.join("train.csv"))
            .iter()
            .all(|(_, l)| l.is_finite()));
        let rows = column(&dir.join("train.csv"), metric);
        assert_eq!(rows.last().unwrap().0, 150);
        let (first, last) = (mean(&rows[..3]), mean(&rows[rows.len() - 3..]));
        eprintln!(
            "pretrain {}: {metric} {first:.4} -> {last:.4}",
            key.objective
        );
        assert!(last < first, "{}: {metric} did not fall", key.objective);

        let set = artifacts.shape_set(&key).unwrap();
        let params = load_params(&client, set, &dir).unwrap();
        let encode = Inference::new(&artifacts, &client, set, "encode").unwrap();
        let read =
            |file: &str| idx::npy::decode(&std::fs::read(dir.join(file)).unwrap(), file).unwrap();
        let pixels = read("probe_pixels.npy");
        let saved = read("probe_encodings.npy");
        let again = encode.run(&params, &pixels.data).unwrap();
        assert_eq!(
            idx::runtime::bytes_of(&again),
            saved.data.as_slice(),
            "{}: the reloaded checkpoint encodes differently",
            key.objective
        );
    }

    // Checkpoints read from Python as docs/runs.md says: safetensors plus the layout sidecar.
    let stage = idx::run::pretrain_dir(&out, &config.pretrain_key(Objective::Id).unwrap());
    let script = "import json, sys\n\
        from safetensors.numpy import load_file\n\
        arrays = load_file(sys.argv[1] + '/checkpoint.safetensors')\n\
        layout = json.load(open(sys.argv[1] + '/checkpoint.json'))\n\
        assert sorted(arrays) == sorted(layout['order']), 'names'\n\
        assert int(arrays['step']) == layout['step'] == 150, arrays['step']\n\
        params = layout['order'][:layout['num_params']]\n\
        assert all(n.startswith('params/') for n in params), params[:3]\n\
        print('ok', len(params))\n";
    let python = Command::new(root().join(".venv/bin/python"))
        .arg("-c")
        .arg(script)
        .arg(&stage)
        .output()
        .unwrap();
    assert!(
        python.status.success(),
        "{}",
        String::from_utf8_lossy(&python.stderr)
    );

    // Finetuning and evaluation: every representation and seed.
    let rows = common::summary_matching_evaluations(&out);
    assert_eq!(rows.len(), 7);
    for row in &rows {
        let name = row["representation"].as_str().unwrap();
        assert_eq!(row["episodes"].as_u64(), Some(8), "{name}");
        for seed in 0..2 {
            let dir = out.join("finetune").join(name).join(format!("seed-{seed}"));
            let rows = losses(&dir.join("train.csv"));
            let (first, last) = (mean(&rows[..3]), mean(&rows[rows.len() - 3..]));
            assert!(
                rows.iter().all(|(_, l)| l.is_finite()) && last < first,
                "finetune {name} seed {seed}: loss {first} -> {last}"
            );
            let eval = std::fs::read_to_string(dir.join("eval.csv")).unwrap();
            assert_eq!(eval.lines().count(), 1 + 4, "{name}: 4 evaluation episodes");
        }
    }
    assert!(table.contains("pixels_aug") && table.contains("states"));
    plan_counts_what_the_run_did(&config, &out);

    // What a researcher looks at: rollout videos (each policy's first 2 successes and first 2
    // failures of its 4 rollouts), and TensorBoard's reader recovers every logged scalar.
    let videos = common::check_videos(&out, config.env.image_size, 100, 2);
    eprintln!("{videos} rollout videos checked");
    assert!(
        videos >= 28,
        "{videos} videos: at least 2 for each of 14 policies"
    );
    common::pytest_outputs(
        "IDX_RUN_DIR",
        &out,
        "test_tensorboard_reads_back_every_scalar_of_the_csv_logs",
    );
    // `idx video`: two stored episodes, each with its every frame, named by its entry.
    let store = out.join("data/pretrain");
    let videos = tmp.path().join("videos");
    succeeded(&mut common::idx(&[
        "video",
        store.to_str().unwrap(),
        "--episodes",
        "0,3",
        "--out",
        videos.to_str().unwrap(),
    ]));
    let (_, index) = idx::data::Store::open(&store).unwrap();
    let mut expected = Vec::new();
    for id in [0, 3] {
        let entry = &index.episodes[id];
        let (context, seed) = (&entry.context, entry.seed);
        let name = idx::video::video_name("point_mass", context, seed, id, entry.success);
        let frames = common::video_frames(&videos.join(&name));
        assert_eq!(frames, (48, 48, entry.length + 1), "{name}");
        expected.push(name);
    }
    let mut written: Vec<String> = (std::fs::read_dir(&videos).unwrap())
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    written.sort();
    expected.sort();
    assert_eq!(written, expected);

    // A rerun finds every stage done and changes nothing.
    let before = std::fs::read(out.join("summary.json")).unwrap();
    let output = succeeded(&mut idx_run(&config_path, &out, &[]));
    assert!(String::from_utf8_lossy(&output.stderr).contains("done, skipped"));
    assert_eq!(std::fs::read(out.join("summary.json")).unwrap(), before);
}

/// `idx plan`'s work for the config is what the run wrote: each dataset's env-steps, each
/// stage's train steps and each representation's rollouts.
fn plan_counts_what_the_run_did(config: &Config, out: &Path) {
    use idx::plan::Work;
    let last_step = |csv: &Path| column(csv, "loss").last().map_or(0, |(step, _)| *step);
    let parts = idx::plan::parts_of(config).unwrap();
    let mut stages = std::collections::BTreeSet::new();
    for part in &parts {
        let name = part.name.as_str();
        stages.insert(part.stage);
        match (&part.work, part.stage) {
            (Work::Generate { env_steps, .. }, _) => {
                let index = std::fs::read(out.join("data").join(name).join("index.json")).unwrap();
                let index: serde_json::Value = serde_json::from_slice(&index).unwrap();
                let lengths: u64 = index["episodes"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|e| e["length"].as_u64().unwrap())
                    .sum();
                assert_eq!(*env_steps, lengths, "{name}: env-steps generated");
            }
            (Work::Train { steps, .. }, "pretrain") => {
                let csv = out.join("pretrain").join(name).join("train.csv");
                assert_eq!(*steps, last_step(&csv), "{name}: pretraining steps");
            }
            (Work::Train { steps, .. }, "finetune") => {
                let done: u64 = (0..2)
                    .map(|seed| {
                        let dir = out.join("finetune").join(name).join(format!("seed-{seed}"));
                        last_step(&dir.join("train.csv"))
                    })
                    .sum();
                assert_eq!(*steps, done, "{name}: finetuning steps over both heads");
            }
            (Work::Rollout { episodes, .. }, _) => {
                let rows: u64 = (0..2)
                    .map(|seed| {
                        let dir = out.join("finetune").join(name).join(format!("seed-{seed}"));
                        let eval = std::fs::read_to_string(dir.join("eval.csv")).unwrap();
                        eval.lines().count() as u64 - 1
                    })
                    .sum();
                assert_eq!(*episodes, rows, "{name}: evaluation rollouts");
            }
            _ => {}
        }
    }
    let expected = ["generate", "pretrain", "finetune", "evaluate"];
    assert!(expected.iter().all(|s| stages.contains(s)), "{stages:?}");
}

/// Pretraining ID alone, 120 steps with a checkpoint every 50, streaming its data from disk
/// (`in_memory_gb: 0`; the smoke run above samples from memory), on 6 of its 8 episodes
/// (`max_episodes`), sampled on the device as
/// smoke.yaml's `device_frames` asks, or on the host without it.
fn resume_config(dir: &Path, device: bool) -> PathBuf {
    let text = std::fs::read_to_string(root().join("configs/smoke.yaml")).unwrap();
    let device_line = "  device_frames: 808\n";
    assert!(text.contains(device_line));
    let text = if device {
        text
    } else {
        text.replace(device_line, "")
    };
    let text = text
        .replace(
            "  eval_contexts: 4\n",
            "  eval_contexts: 4\n  in_memory_gb: 0\n  max_episodes: 6\n",
        )
        .replace("objectives: [id, bc, fd_i, fd_e, cont]", "objectives: [id]")
        .replace(
            "  steps: 150\n  batch_size: 16\n  # The",
            "  steps: 120\n  batch_size: 16\n  # The",
        )
        .replace(
            "representations: [id, bc, fd_i, fd_e, cont, pixels_aug, states]",
            "representations: [id]",
        );
    let path = dir.join(if device { "resume.yaml" } else { "host.yaml" });
    std::fs::write(&path, text).unwrap();
    path
}

/// Starts a pretraining run and stops it with `signal` once its log passes step 50.
fn interrupt(config: &Path, out: &Path, signal: &str) -> Output {
    let child = idx_run(config, out, &["--pretrain-only"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let log = out.join("pretrain").join("id-n1").join("train.csv");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(300);
    loop {
        let last_step = std::fs::read_to_string(&log).ok().and_then(|t| {
            let last = t.lines().skip(1).last()?.split(',').next()?.to_string();
            last.parse::<u64>().ok()
        });
        // Past step 50, so that the checkpoint of step 50 is on disk.
        if last_step.is_some_and(|step| step > 50) {
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "pretraining made no progress"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let status = Command::new("kill")
        .arg(format!("-{signal}"))
        .arg(child.id().to_string())
        .status()
        .unwrap();
    assert!(status.success());
    let output = child.wait_with_output().unwrap();
    assert!(!output.status.success(), "the run should stop early");
    output
}

/// The interrupted runs sample on the device and the uninterrupted reference on the host, so this
/// also shows that device-resident sampling trains exactly as host sampling does.
#[test]
fn interrupted_pretraining_resumes_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let config = resume_config(tmp.path(), true);
    let stage = |out: &Path| out.join("pretrain").join("id-n1");
    let whole = tmp.path().join("whole");
    succeeded(&mut idx_run(
        &resume_config(tmp.path(), false),
        &whole,
        &["--pretrain-only"],
    ));
    let reference = std::fs::read(stage(&whole).join("checkpoint.safetensors")).unwrap();
    let reference_steps: Vec<u64> = losses(&stage(&whole).join("train.csv"))
        .iter()
        .map(|r| r.0)
        .collect();
    let expected: Vec<u64> = std::iter::once(1).chain((1..=12).map(|i| 10 * i)).collect();
    assert_eq!(reference_steps, expected);

    for signal in ["INT", "KILL"] {
        let out = tmp.path().join(signal);
        let stopped = interrupt(&config, &out, signal);
        if signal == "INT" {
            let message = String::from_utf8_lossy(&stopped.stderr);
            assert!(message.contains("--resume"), "{message}");
        }
        assert!(!stage(&out).join("done.json").exists());
        // Without --resume the stage refuses to start over silently.
        let refused = idx_run(&config, &out, &["--pretrain-only"])
            .output()
            .unwrap();
        assert!(!refused.status.success());
        assert!(String::from_utf8_lossy(&refused.stderr).contains("--resume"));
        let resumed = succeeded(&mut idx_run(
            &config,
            &out,
            &["--pretrain-only", "--resume"],
        ));
        let log = String::from_utf8_lossy(&resumed.stderr);
        assert!(
            log.contains("subset of 6 episodes") && log.contains("observations on the device"),
            "{log}"
        );
        let resumed = std::fs::read(stage(&out).join("checkpoint.safetensors")).unwrap();
        assert!(
            resumed == reference,
            "after SIG{signal}, the resumed parameters differ from an uninterrupted run"
        );
        let steps: Vec<u64> = losses(&stage(&out).join("train.csv"))
            .iter()
            .map(|r| r.0)
            .collect();
        assert_eq!(
            steps, reference_steps,
            "after SIG{signal}: log rows lost or duplicated"
        );
    }
}

/// Replaces every pretraining action with NaN, keeping the checksums valid (so only the loss can
/// notice).
fn poison_actions(out: &Path) {
    let dataset = out.join("data").join("pretrain");
    let index_path = dataset.join("index.json");
    let mut index: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&index_path).unwrap()).unwrap();
    for entry in index["episodes"].as_array_mut().unwrap() {
        let dir = dataset.join(entry["dir"].as_str().unwrap());
        let path = dir.join("actions.npy");
        let array = idx::npy::decode(&std::fs::read(&path).unwrap(), "actions").unwrap();
        let spec = idx::artifacts::TensorSpec {
            name: "actions".into(),
            shape: array.shape.iter().map(|&d| d as i64).collect(),
            dtype: "float32".into(),
        };
        let nans = vec![f32::NAN; array.data.len() / 4];
        let bytes = idx::npy::encode(&spec, idx::runtime::bytes_of(&nans)).unwrap();
        std::fs::write(&path, &bytes).unwrap();
        entry["sha256"]["actions.npy"] = idx::atomic_file::sha256_hex(&bytes).into();
        std::fs::write(dir.join("meta.json"), entry.to_string()).unwrap();
    }
    std::fs::write(&index_path, index.to_string()).unwrap();
}

#[test]
fn a_nan_loss_stops_the_stage_and_keeps_the_last_good_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let config = resume_config(tmp.path(), true);
    let out = tmp.path().join("run");
    interrupt(&config, &out, "INT");
    let stage = out.join("pretrain").join("id-n1");
    let good: serde_json::Value =
        serde_json::from_slice(&std::fs::read(stage.join("checkpoint.json")).unwrap()).unwrap();
    let good_step = good["step"].as_u64().unwrap();
    let good_bytes = std::fs::read(stage.join("checkpoint.safetensors")).unwrap();
    poison_actions(&out);

    let output = idx_run(&config, &out, &["--pretrain-only", "--resume"])
        .output()
        .unwrap();
    assert!(!output.status.success());
    let message = String::from_utf8_lossy(&output.stderr);
    let expected = format!("stopped at step {}", good_step + 1);
    assert!(message.contains(&expected), "{message}");
    assert!(message.contains("non-finite"), "{message}");
    assert!(
        message.contains(&format!("last good checkpoint (step {good_step}) is kept")),
        "{message}"
    );
    assert_eq!(
        std::fs::read(stage.join("checkpoint.safetensors")).unwrap(),
        good_bytes,
        "the good checkpoint must survive the NaN"
    );
    assert!(!stage.join("done.json").exists());
}

/// A full disk at checkpoint time (the temporary file is a link to /dev/full, which answers every
/// write with ENOSPC): the stage fails with a message naming the file, and the previous checkpoint
/// is untouched.
#[test]
fn a_full_disk_fails_cleanly_and_keeps_the_previous_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let config = resume_config(tmp.path(), true);
    let out = tmp.path().join("run");
    interrupt(&config, &out, "INT");
    let stage = out.join("pretrain").join("id-n1");
    let before = std::fs::read(stage.join("checkpoint.safetensors")).unwrap();
    let sidecar = std::fs::read(stage.join("checkpoint.json")).unwrap();
    std::os::unix::fs::symlink("/dev/full", stage.join(".checkpoint.safetensors.tmp")).unwrap();

    let output = idx_run(&config, &out, &["--pretrain-only", "--resume"])
        .output()
        .unwrap();
    assert!(!output.status.success());
    let message = String::from_utf8_lossy(&output.stderr);
    assert!(message.contains("checkpoint.safetensors.tmp"), "{message}");
    assert!(
        message.to_lowercase().contains("no space left"),
        "{message}"
    );
    assert_eq!(
        std::fs::read(stage.join("checkpoint.safetensors")).unwrap(),
        before
    );
    assert_eq!(
        std::fs::read(stage.join("checkpoint.json")).unwrap(),
        sidecar
    );
    assert!(!stage.join("done.json").exists());
}

/// `scripts/gpu-paper-cell --device cpu` (`make gpu-paper-cell`'s script), shortened: the step
/// count comes from the plan's rate measured here and the time budget, ID pretrains exactly that
/// many steps, and the table puts ID, Pixels+Aug and States beside the paper's numbers.
#[test]
fn the_paper_cell_runs_shortened_on_the_cpu() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("cell");
    let mut script = Command::new(root().join("scripts/gpu-paper-cell"));
    script
        .env("IDX", env!("CARGO_BIN_EXE_idx"))
        .args(["--device", "cpu", "--minutes", "0.05", "--out"])
        .arg(&out);
    for set in [
        "render.fast=true",
        "env.episode_steps=20",
        "data.pretrain_episodes=10",
        "data.finetune_episodes=2",
        "data.finetune_seeds=1",
        "finetune.steps=20",
        "finetune.steps_overrides={pixels_aug: 3}",
        "eval.episodes=20",
    ] {
        script.args(["--set", set]);
    }
    let output = succeeded(&mut script);
    let text = String::from_utf8_lossy(&output.stderr).into_owned()
        + &String::from_utf8_lossy(&output.stdout);
    eprintln!("{text}");
    // "ID pretraining: X ms per step ... N of the paper's 100,000 steps fit 0.05 minutes"
    let steps: u64 = text
        .split(" of the paper's 100,000 steps fit 0.05 minutes")
        .next()
        .and_then(|head| head.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no step count printed:\n{text}"));
    let per_step_ms: f64 = text
        .split(" ms per step at batch 256")
        .next()
        .and_then(|head| head.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap();
    assert_eq!(steps, ((3.0e3 / per_step_ms) as u64).max(1), "{text}");
    // The plan it read holds the memory figures too: pretraining's graphs on the device.
    let plan: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("plan.json")).unwrap()).unwrap();
    let pretrain = plan["memory"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["stage"] == "pretrain")
        .unwrap();
    assert!(pretrain["device_bytes"].as_f64().unwrap() > 1e6, "{plan}");
    assert!(plan["peak_host_bytes"].as_f64().unwrap() > 1e8, "{plan}");

    let config = Config::load(&root().join("configs/point_mass.yaml")).unwrap();
    let key = config.pretrain_key(Objective::Id).unwrap();
    let pretrained = idx::run::pretrain_dir(&out.join("run"), &key).join("checkpoint.json");
    let checkpoint: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&pretrained).unwrap()).unwrap();
    assert_eq!(checkpoint["step"], steps, "{}", pretrained.display());
    let rows = common::summary_matching_evaluations(&out.join("run"));
    let names: Vec<&str> = rows
        .iter()
        .map(|r| r["representation"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["id", "pixels_aug", "states"]);
    let table = std::fs::read_to_string(out.join("table.md")).unwrap();
    for row in ["| id | ", "| pixels_aug | ", "| states | "] {
        assert!(table.contains(row), "{table}");
    }
    assert!(
        table.contains("| 0.72 |") && table.contains("| 0.24 |"),
        "{table}"
    );
    assert!(
        table.contains(&format!("ID pretrained {steps} steps")),
        "{table}"
    );
}
