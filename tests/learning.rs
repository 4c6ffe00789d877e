//! Every objective learns: on the synthetic dataset (actions are a function of (o, o')), each
//! objective's training loss falls by at least half within a few hundred steps at tiny shapes.
//!
//! For the regression objectives "half" is measured against zero. InfoNCE with tau = 1 on unit
//! vectors cannot go below -1 + ln(e + (B-1)·e^(-1/(B-1))) (1.82 at B = 16, against ln 16 = 2.77 at
//! collapse), so for FD-i and Cont the InfoNCE term's excess over that floor must halve from its
//! value at collapse, and the total loss must fall too.

use idx::artifacts::Artifacts;
use idx::config::Config;
use idx::runtime::{Client, Device};
use idx::train::{synthetic_batch, Learner, Schedule};
use std::path::Path;

/// Distinct batches in the tiny dataset, cycled.
const DATASET_BATCHES: u64 = 32;
/// Training steps per objective.
const STEPS: u64 = 300;

fn mean(xs: &[f32]) -> f32 {
    xs.iter().sum::<f32>() / xs.len() as f32
}

/// Trains the smoke config's shape set of `objective` and returns each step's `metric`.
fn train(objective: &str, metric: &str) -> (Vec<f32>, Vec<f32>, u32) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = Config::load(&root.join("configs/smoke.yaml")).unwrap();
    let artifacts = Artifacts::open(&root.join("artifacts")).unwrap();
    let key = config
        .shape_keys()
        .into_iter()
        .find(|k| k.objective == objective && k.nstep == 1)
        .unwrap();
    let set = artifacts.shape_set(&key).unwrap();
    let pretrain = config.pretrain.as_ref().unwrap();
    let schedule = Schedule {
        lr: pretrain.lr,
        total_steps: STEPS,
    };
    let client = Client::open(Device::Cpu).unwrap();
    let dataset: Vec<_> = (0..DATASET_BATCHES)
        .map(|k| {
            synthetic_batch(&set.batch, 1000 + k)
                .unwrap()
                .upload(&client)
                .unwrap()
        })
        .collect();
    let mut learner = Learner::new(&artifacts, &client, set, config.seed, schedule).unwrap();
    let (mut losses, mut metrics) = (Vec::new(), Vec::new());
    for step in 0..STEPS {
        let m = learner
            .step(&dataset[(step % DATASET_BATCHES) as usize])
            .unwrap();
        losses.push(m.loss());
        metrics.push(m.get(metric).unwrap());
    }
    (losses, metrics, key.batch)
}

fn check_regression_learns(objective: &str) {
    let (losses, _, _) = train(objective, "loss");
    let (first, last) = (mean(&losses[..3]), mean(&losses[losses.len() - 20..]));
    eprintln!(
        "{objective}: loss {first:.4} (first 3 steps) -> {last:.4} (last 20 of {})",
        losses.len()
    );
    assert!(
        last <= 0.5 * first,
        "{objective}: loss fell from {first} to {last}, less than half"
    );
}

fn check_info_nce_learns(objective: &str) {
    let (losses, info_nce, batch) = train(objective, "rep_loss");
    let collapse = (batch as f32).ln();
    let floor = -1.0
        + (std::f32::consts::E + (batch as f32 - 1.0) * (-1.0 / (batch as f32 - 1.0)).exp()).ln();
    let last = mean(&info_nce[info_nce.len() - 20..]);
    let (first_loss, last_loss) = (mean(&losses[..3]), mean(&losses[losses.len() - 20..]));
    eprintln!(
        "{objective}: InfoNCE {collapse:.4} (collapse) -> {last:.4} (last 20), floor {floor:.4}; \
         loss {first_loss:.4} -> {last_loss:.4}"
    );
    assert!(
        last - floor <= 0.5 * (collapse - floor),
        "{objective}: InfoNCE only fell to {last} (collapse {collapse}, floor {floor})"
    );
    assert!(last_loss < first_loss, "{objective}: the total loss rose");
}

#[test]
fn inverse_dynamics_learns() {
    check_regression_learns("id");
}

#[test]
fn behavior_cloning_learns() {
    check_regression_learns("bc");
}

#[test]
fn forward_implicit_learns() {
    check_info_nce_learns("fd_i");
}

#[test]
fn forward_explicit_learns() {
    check_regression_learns("fd_e");
}

#[test]
fn contrastive_learns() {
    check_info_nce_learns("cont");
}

#[test]
fn finetune_bc_learns() {
    check_regression_learns("finetune_bc");
}

#[test]
fn pixels_aug_learns() {
    check_regression_learns("pixels_aug");
}

#[test]
fn states_learns() {
    check_regression_learns("states");
}
