//! A batched head is an independent head: the finetuning head vmapped over 4 heads
//! (`finetune.head_batches` in configs/smoke.yaml) gives each head the losses and parameters that
//! 4 separate runs with the same seeds and batches give, within 1e-5.

use idx::artifacts::Artifacts;
use idx::config::Config;
use idx::data::HostBatch;
use idx::run::Rows;
use idx::runtime::{Client, Device};
use idx::seeded::SplitMix64;
use idx::train::{Learner, Schedule};
use std::path::Path;

const HEADS: usize = 4;
const STEPS: u64 = 30;

/// A head's finetuning rows: features in (−1, 1) as a frozen encoder gives them, and actions
/// that depend on them, different per head.
fn rows(head: usize, count: usize) -> Rows {
    let mut rng = SplitMix64::new(100 + head as u64);
    let mut features = Vec::new();
    let mut actions = Vec::new();
    for _ in 0..count {
        let row: Vec<f32> = (0..64).map(|_| rng.uniform() * 2.0 - 1.0).collect();
        actions.push((row[0] * 0.8 + row[head + 1] * 0.2).tanh());
        actions.push((row[2] - row[3]).tanh() * 0.5);
        features.extend(row);
    }
    Rows {
        obs: idx::runtime::bytes_of(&features).to_vec(),
        row_bytes: 64 * 4,
        actions,
        action_dim: 2,
    }
}

#[test]
fn a_vmapped_head_trains_as_separate_heads_do() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = Config::load(&root.join("configs/smoke.yaml")).unwrap();
    let artifacts = Artifacts::open(&root.join("artifacts")).unwrap();
    let client = Client::open(Device::Cpu).unwrap();
    let single_key = config
        .shape_keys()
        .into_iter()
        .find(|k| k.objective == "finetune_bc" && k.heads == 1)
        .unwrap();
    let batched_key = idx::artifacts::ShapeKey {
        heads: HEADS as u32,
        ..single_key.clone()
    };
    let single = artifacts.shape_set(&single_key).unwrap();
    let batched = artifacts.shape_set(&batched_key).unwrap();
    let schedule = Schedule {
        lr: 3e-2,
        total_steps: STEPS,
    };
    let data: Vec<Rows> = (0..HEADS).map(|h| rows(h, 200)).collect();
    let seeds: Vec<u64> = (0..HEADS as u64).map(|h| 7_000 + h).collect();
    let batch_of = |head: usize, step: u64, specs: &[idx::artifacts::TensorSpec]| {
        let mut rng = SplitMix64::new(idx::run::step_seed(seeds[head], 0, step));
        data[head].sample(specs, &mut rng).unwrap()
    };

    // Separate runs.
    let mut separate = vec![Vec::new(); HEADS];
    let mut separate_params = Vec::new();
    for head in 0..HEADS {
        let mut learner = Learner::new(&artifacts, &client, single, seeds[head], schedule).unwrap();
        for step in 1..=STEPS {
            let batch = batch_of(head, step, &single.batch).upload(&client).unwrap();
            separate[head].push(learner.step(&batch).unwrap().loss());
        }
        let params: Vec<Vec<f32>> = learner
            .params()
            .iter()
            .map(|b| b.to_f32().unwrap())
            .collect();
        separate_params.push(params);
    }

    // One vmapped learner, each head fed the batches its separate run saw.
    let mut learner = Learner::with_seeds(&artifacts, &client, batched, &seeds, schedule).unwrap();
    let stacked = batched.stacked_batch().unwrap();
    let mut together = vec![Vec::new(); HEADS];
    for step in 1..=STEPS {
        let parts: Vec<HostBatch> = (0..HEADS)
            .map(|h| batch_of(h, step, &batched.batch))
            .collect();
        let batch = HostBatch::stack(&parts, &stacked).unwrap();
        let metrics = learner.step(&batch.upload(&client).unwrap()).unwrap();
        for (head, m) in metrics.per_head().iter().enumerate() {
            together[head].push(m.loss());
        }
    }

    let worst_loss = (0..HEADS)
        .flat_map(|h| {
            separate[h]
                .iter()
                .zip(&together[h])
                .map(|(a, b)| (a - b).abs())
        })
        .fold(0.0f32, f32::max);
    eprintln!("max |loss difference| over {HEADS} heads x {STEPS} steps: {worst_loss:e}");
    for head in 0..HEADS {
        for (step, (a, b)) in separate[head].iter().zip(&together[head]).enumerate() {
            assert!(
                (a - b).abs() <= 1e-5,
                "head {head} step {}: {a} vs {b}",
                step + 1
            );
        }
        // The heads learn: the loss falls, and differently per head (different data and seeds).
        assert!(
            together[head][STEPS as usize - 1] < together[head][0],
            "{:?}",
            together[head]
        );
        for (i, buffer) in learner.params().iter().enumerate() {
            let all = buffer.to_f32().unwrap();
            let size = all.len() / HEADS;
            let mine = &all[head * size..(head + 1) * size];
            let worst = mine
                .iter()
                .zip(&separate_params[head][i])
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(worst <= 1e-5, "head {head} param {i}: max |diff| {worst}");
        }
    }
    assert_ne!(separate[0], separate[1]);
}

/// The smoke sweep's base config, finetuning ID only on `seeds` datasets with a fixed head width.
fn run_config(dir: &Path, width: u32, seeds: usize) -> std::path::PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("configs/smoke_sweep.yaml")).unwrap();
    let text = text
        .replace("finetune_seeds: 2", &format!("finetune_seeds: {seeds}"))
        .replace("representations: [id, pixels_aug]", "representations: [id]")
        .replace(
            "head_batches: [4]",
            &format!("head_batches: [4]\n  head_width: {width}"),
        );
    assert!(
        text.contains("head_width"),
        "smoke_sweep.yaml changed shape"
    );
    let path = dir.join(format!("width-{width}.yaml"));
    std::fs::write(&path, text).unwrap();
    path
}

fn csv_column(path: &Path, column: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at = header.iter().position(|h| *h == column).unwrap();
    lines
        .map(|l| l.split(',').nth(at).unwrap().parse().unwrap())
        .collect()
}

/// `idx run` on 4 finetuning seeds: one vmapped learner of 4 heads and one rollout loop over
/// 4 × 4 environments gives every head the training losses and the evaluation that 4 heads
/// trained and evaluated one after another give (on the same datasets and encoder).
#[test]
fn a_run_batching_its_heads_equals_one_that_does_not() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp = tempfile::tempdir().unwrap();
    let mut outs = Vec::new();
    for width in [4, 1] {
        let out = tmp.path().join(format!("run-{width}"));
        let status = std::process::Command::new(env!("CARGO_BIN_EXE_idx"))
            .current_dir(root)
            .arg("run")
            .arg(run_config(tmp.path(), width, 4))
            .arg("--out")
            .arg(&out)
            .args(["--threads", "2"])
            // The second run reuses the first's datasets and encoder.
            .arg("--shared")
            .arg(tmp.path().join("shared"))
            .status()
            .unwrap();
        assert!(status.success());
        outs.push(out);
    }
    let seed_dir = |out: &Path, seed: usize| out.join(format!("finetune/id/seed-{seed}"));
    for seed in 0..4 {
        // The batched heads' weights live in one chunk; each head points at its place in it.
        let pointer: serde_json::Value = serde_json::from_slice(
            &std::fs::read(seed_dir(&outs[0], seed).join("head.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(pointer["index"], seed, "{pointer}");
        assert!(!seed_dir(&outs[1], seed).join("head.json").exists());
        for (file, column) in [("train.csv", "loss"), ("val.csv", "loss")] {
            let batched = csv_column(&seed_dir(&outs[0], seed).join(file), column);
            let alone = csv_column(&seed_dir(&outs[1], seed).join(file), column);
            assert_eq!(batched.len(), alone.len());
            for (a, b) in batched.iter().zip(&alone) {
                assert!((a - b).abs() <= 1e-5, "seed {seed} {file}: {a} vs {b}");
            }
        }
        let eval =
            |out: &Path| std::fs::read_to_string(seed_dir(out, seed).join("eval.csv")).unwrap();
        assert_eq!(
            eval(&outs[0]),
            eval(&outs[1]),
            "seed {seed}: the rollouts differ"
        );
    }
    let losses = csv_column(&seed_dir(&outs[0], 0).join("train.csv"), "loss");
    assert!(losses.last() < losses.first(), "{losses:?}");
}
