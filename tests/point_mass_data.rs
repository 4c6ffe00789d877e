//! Real data through the real pipeline: point-mass expert episodes rendered in MuJoCo, sampled into
//! transitions, pretrain inverse dynamics through the exported graph, and its loss falls.

use idx::artifacts::Artifacts;
use idx::config::{Config, Objective};
use idx::data::{collect_expert, TransitionSampler};
use idx::envs::{Env, EnvFactory, PointMass, RenderSettings, VecEnv};
use idx::runtime::{Client, Device};
use idx::seeded::SplitMix64;
use idx::train::{Learner, Schedule};
use std::path::Path;
use std::sync::Arc;

#[test]
fn inverse_dynamics_learns_on_point_mass_expert_data() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = Config::load(&root.join("configs/smoke_point_mass.yaml")).unwrap();
    let artifacts = Artifacts::open(&root.join("artifacts")).unwrap();
    let set = artifacts
        .shape_set(&config.pretrain_key(Objective::Id).unwrap())
        .unwrap();

    let factory: EnvFactory =
        Arc::new(|| Ok(Box::new(PointMass::new(RenderSettings::default())?) as Box<dyn Env>));
    let envs = VecEnv::new(factory, 4, 2).unwrap();
    let mut rng = SplitMix64::new(config.seed);
    let plan: Vec<(u64, Vec<f64>)> = (0..8)
        .map(|i| (i, PointMass::sample_goal(&mut rng)))
        .collect();
    let episodes = collect_expert(&envs, &plan, 100, 84, "position").unwrap();
    assert_eq!(episodes.len(), 8);
    assert!(
        episodes.iter().all(|e| e.len() == 100 && e.succeeded()),
        "the expert should solve every episode"
    );

    let sampler = TransitionSampler::new(&episodes).unwrap();
    let pretrain = config.pretrain.as_ref().unwrap();
    let schedule = Schedule {
        lr: pretrain.lr,
        total_steps: pretrain.steps,
    };
    let client = Client::open(Device::Cpu).unwrap();
    let mut learner = Learner::new(&artifacts, &client, set, config.seed, schedule).unwrap();
    let mut metrics = Vec::new();
    for _ in 0..pretrain.steps {
        let batch = sampler
            .sample(&set.batch, &mut rng)
            .unwrap()
            .upload(&client)
            .unwrap();
        metrics.push(learner.step(&batch).unwrap());
    }
    let mean = |name: &str, range: std::ops::Range<usize>| {
        let n = range.len() as f32;
        metrics[range]
            .iter()
            .map(|m| m.get(name).unwrap())
            .sum::<f32>()
            / n
    };
    let last = metrics.len() - 20..metrics.len();
    for name in ["loss", "action_loss", "target_loss"] {
        eprintln!(
            "{name}: {:.4} (first 3 steps) -> {:.4} (last 20)",
            mean(name, 0..3),
            mean(name, last.clone())
        );
    }
    assert!(mean("loss", last.clone()) <= 0.5 * mean("loss", 0..3));
}
