//! The user's headline command, `idx run configs/kitchen.yaml`, end to end at the paper's shapes
//! (120 px, batch 256, the 5.5 GB device-resident pretraining set, 25 environments), shortened
//! with `--set` to a few episodes of 8 steps and 2 training steps per stage: every objective's
//! pretraining, every representation's finetuning, evaluation and the summary.

use std::path::Path;
use std::process::Command;

mod common;

/// The shortening: counts only, so every exported shape stays the paper config's; and frames drawn
/// the fast way, which changes no shape (MuJoCo's defaults cost about 30 times the kitchen's render
/// time on llvmpipe, and the frames they draw are checked against `mujoco.Renderer` by `make
/// reference-frames`).
const SHORTENED: &[&str] = &[
    "render.fast=true",
    "env.episode_steps=8",
    "data.pretrain_episodes=21",
    "data.eval_contexts=2",
    "data.finetune_episodes=2",
    "data.finetune_seeds=1",
    "pretrain.steps=2",
    "finetune.steps=2",
    "finetune.episodes=2",
    "finetune.steps_overrides={pixels_aug: 2, states: 2}",
    "eval.episodes=1",
];

const OBJECTIVES: [&str; 5] = ["id", "bc", "fd_i", "fd_e", "cont"];
const REPRESENTATIONS: [&str; 7] = ["id", "bc", "fd_i", "fd_e", "cont", "pixels_aug", "states"];

/// The metric of each objective's action prediction (ID's a_t from (o, o'), BC's policy, and the
/// policy heads of FD-i, FD-e and Cont).
fn action_term(objective: &str) -> &'static str {
    match objective {
        "id" => "action_loss",
        "bc" => "actor_loss",
        _ => "policy_loss",
    }
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(
        &std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap()
}

#[test]
fn the_kitchen_config_runs_end_to_end_at_its_shapes() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("kitchen");
    let mut command = Command::new(env!("CARGO_BIN_EXE_idx"));
    command
        .current_dir(common::root())
        .args(["run", "configs/kitchen.yaml", "--out"])
        .arg(&out);
    for set in SHORTENED {
        command.args(["--set", set]);
    }
    let output = command.output().unwrap();
    let log = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{log}");
    assert!(
        log.contains("126450 rows allocated"),
        "not device-resident: {log}"
    );

    // The run directory records the overrides in its resolved config.
    let config = std::fs::read_to_string(out.join("config.yaml")).unwrap();
    assert!(
        config.contains("episode_steps: 8") && config.contains("image_size: 120"),
        "{config}"
    );

    for split in ["pretrain", "pretrain-eval", "finetune-0", "finetune-0-eval"] {
        let index = json(&out.join("data").join(split).join("index.json"));
        let episodes = index["episodes"].as_array().unwrap();
        assert!(!episodes.is_empty(), "{split}: no episodes");
        for episode in episodes {
            assert_eq!(episode["length"].as_u64(), Some(8), "{split}: {episode}");
        }
    }

    for objective in OBJECTIVES {
        let dir = std::fs::read_dir(out.join("pretrain"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| {
                p.is_dir() && p.file_name().unwrap().to_str().unwrap() == format!("{objective}-n1")
            })
            .unwrap_or_else(|| panic!("no pretraining stage for {objective}"));
        for file in [
            "done.json",
            "checkpoint.safetensors",
            "train.csv",
            "val.csv",
        ] {
            assert!(dir.join(file).exists(), "{}: no {file}", dir.display());
        }
        let losses = common::column(&dir.join("train.csv"), "loss");
        let steps: Vec<u64> = losses.iter().map(|r| r.0).collect();
        assert_eq!(steps, [1, 2], "{objective}");
        assert!(
            losses.iter().all(|(_, l)| l.is_finite()),
            "{objective}: {losses:?}"
        );
        // One step at batch 256 reliably lowers each objective's action-prediction term; the
        // InfoNCE and probe terms of two different batches need not move in order.
        let action = common::column(&dir.join("train.csv"), action_term(objective));
        assert!(
            action[1].1 < action[0].1,
            "{objective}: {} did not fall after one step: {action:?}",
            action_term(objective)
        );
    }

    let summary = common::summary_matching_evaluations(&out);
    let names: Vec<&str> = summary
        .iter()
        .map(|r| r["representation"].as_str().unwrap())
        .collect();
    assert_eq!(names, REPRESENTATIONS);
    for row in &summary {
        let name = row["representation"].as_str().unwrap();
        let seed = out.join("finetune").join(name).join("seed-0");
        let losses = common::column(&seed.join("train.csv"), "loss");
        assert!(
            losses.iter().all(|(_, l)| l.is_finite()),
            "{name}: {losses:?}"
        );
        assert_eq!(row["episodes"].as_u64(), Some(1), "{name}");
    }
}
