//! Tests that fail when learning breaks, not only when a stage crashes: `idx run
//! configs/smoke_policy.yaml` (real point-mass demonstrations, Pixels+Aug and States finetuned and
//! rolled out in MuJoCo) must reach success rates calibrated over many run seeds
//! (docs/tests.md, "Thresholds that catch a broken learner") and beat a policy that never acts;
//! every stored demonstration must replay to its own frames, with each action the expert's at the
//! frame beside it, so that a frame and its action cannot drift apart unnoticed.

use idx::config::{Config, Representation};
use idx::data::Store;
use idx::envs::{Env, RenderSettings};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

mod common;
use common::{column, root, succeeded, summary_matching_evaluations};

const CONFIG: &str = "configs/smoke_policy.yaml";

/// The lowest mean success each representation may reach. Calibrated over run seeds 0–15
/// (docs/tests.md, "Thresholds that catch a broken learner"): Pixels+Aug reached 0.673 ± 0.063
/// (mean ± standard deviation, lowest 0.583) and States 0.932 ± 0.043 (lowest 0.833), so these
/// floors lie 3.5 and 4.2 standard deviations below the means: a working learner falls under one
/// less than once in 1,000 runs.
const FLOORS: [(Representation, f64); 2] = [
    (Representation::States, 0.75),
    (Representation::PixelsAug, 0.45),
];

/// How far above a policy that never acts each trained policy must be.
const MARGIN_OVER_STILL: f64 = 0.3;

/// The run, made once and shared by the tests of this file.
fn run_dir() -> &'static Path {
    static RUN: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let (_, dir) = RUN.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("run");
        let output = succeeded(
            Command::new(env!("CARGO_BIN_EXE_idx"))
                .current_dir(root())
                .args(["run", CONFIG, "--out"])
                .arg(&dir),
        );
        eprintln!("{}", String::from_utf8_lossy(&output.stdout));
        (tmp, dir)
    });
    dir
}

fn config() -> Config {
    Config::load(&root().join(CONFIG)).unwrap()
}

/// A fresh env of the config's, drawing what its datasets and evaluations drew.
fn env(config: &Config) -> Box<dyn Env> {
    let setup = idx::envs::setup(&config.env, RenderSettings::from(&config.render)).unwrap();
    (setup.factory)().unwrap()
}

/// Success of the policy that never acts, from the same (seed, goal) starts as `eval.csv`'s rollouts:
/// what the env grants for nothing.
fn still_success(config: &Config, eval_csv: &Path, goal: &[f64]) -> f64 {
    let mut env = env(config);
    let seeds = column(eval_csv, "seed");
    let mut solved = 0;
    for &(_, seed) in &seeds {
        env.reset(seed as u64, goal).unwrap();
        let mut success = env.success();
        for _ in 0..env.max_steps() {
            env.step(&[0.0, 0.0]).unwrap();
            success |= env.success();
        }
        solved += success as usize;
    }
    solved as f64 / seeds.len() as f64
}

/// The goal of a finetuning dataset (one context on the point mass).
fn finetune_goal(run: &Path, seed_index: usize) -> Vec<f64> {
    let (_, index) = Store::open(&run.join(format!("data/finetune-{seed_index}"))).unwrap();
    index.episodes[0].context.clone()
}

#[test]
fn trained_policies_clear_their_floors_and_beat_a_still_policy() {
    let run = run_dir();
    let config = config();
    let rows = summary_matching_evaluations(run);
    for (representation, floor) in FLOORS {
        let name = representation.name();
        let row = rows
            .iter()
            .find(|r| r["representation"] == name)
            .unwrap_or_else(|| panic!("summary.json has no {name}"));
        let mean = row["success_mean"].as_f64().unwrap();
        let mut still = Vec::new();
        for seed in row["seeds"].as_array().unwrap() {
            let index = seed["seed_index"].as_u64().unwrap() as usize;
            let eval_csv = run.join(format!("finetune/{name}/seed-{index}/eval.csv"));
            still.push(still_success(
                &config,
                &eval_csv,
                &finetune_goal(run, index),
            ));
        }
        let still = still.iter().sum::<f64>() / still.len() as f64;
        eprintln!("{name}: success {mean:.3} (floor {floor}); never acting: {still:.3}");
        assert!(
            mean >= floor,
            "{name} succeeded in {mean:.3} of its rollouts, below its floor {floor}: \
             the learner, its data or its evaluation is broken"
        );
        assert!(
            mean >= still + MARGIN_OVER_STILL,
            "{name} ({mean:.3}) is not {MARGIN_OVER_STILL} above a policy that never acts ({still:.3})"
        );
    }
}

/// Every demonstration the policies trained on, replayed in a fresh env from its seed and goal:
/// each stored frame is the frame drawn there, and each stored action is the expert's action at
/// that frame's state. An action stored one step early or late, or frames out of order, fail.
#[test]
fn stored_frames_and_actions_line_up() {
    let run = run_dir();
    let config = config();
    let data = config.data.as_ref().unwrap();
    let mut env = env(&config);
    for seed_index in 0..data.finetune_seeds {
        let dir = run.join(format!("data/finetune-{seed_index}"));
        let (store, index) = Store::open(&dir).unwrap();
        for (e, entry) in index.episodes.iter().enumerate() {
            let episode = store.load(entry).unwrap();
            env.reset(entry.seed, &entry.context).unwrap();
            for t in 0..=episode.len() {
                let drawn = env.observe().unwrap();
                assert!(
                    drawn.pixels == episode.frame(t),
                    "{} episode {e}: frame {t} is not the frame drawn at step {t}",
                    dir.display()
                );
                assert_eq!(drawn.state, episode.state(t), "episode {e}: state {t}");
                if t == episode.len() {
                    break;
                }
                assert_eq!(
                    episode.action(t),
                    env.expert_action().as_slice(),
                    "{} episode {e}: action {t} is not the expert's action at frame {t}",
                    dir.display()
                );
                env.step(episode.action(t)).unwrap();
            }
        }
    }
}
