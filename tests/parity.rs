//! Rust and JAX agree: 20 training steps of every objective, executed from Rust through PJRT, give
//! the same per-step metrics as jax executing the same exported function on identical inputs and rng.

use idx::artifacts::Artifacts;
use idx::config::Config;
use idx::jax_reference;
use idx::runtime::{Client, Device};
use idx::train::{synthetic_batch, Learner, Schedule};

mod common;
use common::root;

const STEPS: usize = 20;
/// Every loss must agree to 1e-5 relative. Diagnostics (grad_norm, a sum of ~40 per-tensor norms
/// through the projectors' normalization, accuracy, embedding norms) get 1e-4.
const LOSS_RELATIVE: f32 = 1e-5;
const DIAGNOSTIC_RELATIVE: f32 = 1e-4;

fn check_objective(objective: &str, nstep: u32) {
    // smoke.yaml holds the 1-step shapes, smoke_nstep.yaml the n-step ones.
    let file = if nstep == 1 { "smoke" } else { "smoke_nstep" };
    let config = Config::load(&root().join(format!("configs/{file}.yaml"))).unwrap();
    let artifacts = Artifacts::open(&root().join("artifacts")).unwrap();
    let key = config
        .shape_keys()
        .into_iter()
        .find(|k| k.objective == objective && k.nstep == nstep)
        .unwrap_or_else(|| panic!("{file}.yaml exports no {objective} n={nstep}"));
    let set = artifacts.shape_set(&key).unwrap();
    let batches: Vec<_> = (0..STEPS as u64)
        .map(|k| synthetic_batch(&set.batch, 100 + k).unwrap())
        .collect();
    let schedule = Schedule {
        lr: 1e-2,
        total_steps: 50,
    };
    let seed = 17;

    let client = Client::open(Device::Cpu).unwrap();
    let mut learner = Learner::new(&artifacts, &client, set, seed, schedule).unwrap();
    let rust: Vec<Vec<f32>> = batches
        .iter()
        .map(|b| learner.step(&b.upload(&client).unwrap()).unwrap().values)
        .collect();

    let dir = tempfile::tempdir().unwrap();
    jax_reference::write_batches(dir.path(), &batches).unwrap();
    let (names, jax) = jax_reference::train(
        &root().join("artifacts"),
        &key.key(),
        dir.path(),
        STEPS,
        seed,
        schedule,
    )
    .unwrap();
    assert_eq!(names, set.graph("train_step").unwrap().metrics);
    assert_eq!(jax.len(), STEPS);

    let loss = names.iter().position(|n| n == "loss").unwrap();
    let mut worst = 0f32;
    for (step, (r, j)) in rust.iter().zip(&jax).enumerate() {
        for (i, name) in names.iter().enumerate() {
            let scale = r[i].abs().max(j[i].abs());
            let error = (r[i] - j[i]).abs();
            // Metrics near zero (early target losses) get an absolute floor; `loss` gets none.
            let floor = if i == loss { 0.0 } else { 1e-6 };
            let relative = if name.ends_with("loss") {
                LOSS_RELATIVE
            } else {
                DIAGNOSTIC_RELATIVE
            };
            assert!(
                error <= relative * scale + floor,
                "{objective} step {}: {name} rust {} vs jax {} (relative error {:.2e})",
                step + 1,
                r[i],
                j[i],
                error / scale
            );
        }
        worst = worst.max((r[loss] - j[loss]).abs() / r[loss].abs());
    }
    // The losses must move, or agreement would prove nothing.
    assert_ne!(
        rust[0][loss],
        rust[STEPS - 1][loss],
        "{objective}: the loss never changed"
    );
    eprintln!("{objective} n={nstep}: {STEPS} steps agree, worst relative loss error {worst:.2e}");
}

#[test]
fn inverse_dynamics() {
    check_objective("id", 1);
}

#[test]
fn inverse_dynamics_two_step() {
    check_objective("id", 2);
}

#[test]
fn behavior_cloning() {
    check_objective("bc", 1);
}

#[test]
fn forward_implicit() {
    check_objective("fd_i", 1);
}

#[test]
fn forward_implicit_two_step() {
    check_objective("fd_i", 2);
}

#[test]
fn forward_explicit() {
    check_objective("fd_e", 1);
}

#[test]
fn contrastive() {
    check_objective("cont", 1);
}

#[test]
fn finetune_bc() {
    check_objective("finetune_bc", 1);
}

#[test]
fn pixels_aug() {
    check_objective("pixels_aug", 1);
}

#[test]
fn states() {
    check_objective("states", 1);
}
