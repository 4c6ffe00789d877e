//! Real data through the real pipeline, the paper's protocol at tiny scale: point-mass expert
//! episodes rendered in MuJoCo pretrain inverse dynamics through the exported graph; the frozen
//! encoder's features then train a BC head (its loss must fall), which is evaluated by rolling out
//! 4 environments in lockstep with one batched encode and act call per step.

use idx::artifacts::Artifacts;
use idx::config::{Config, Objective};
use idx::data::{collect_expert, Recording, TransitionSampler};
use idx::data::{HostArray, HostBatch};
use idx::envs::{Env, EnvFactory, PointMass, RenderSettings, VecEnv};
use idx::runtime::{Client, Device};
use idx::seeded::SplitMix64;
use idx::train::{Inference, Learner, Schedule};
use std::path::Path;
use std::sync::Arc;

const RECORDING: Recording = Recording {
    steps: 100,
    image_size: 84,
    action_dim: 2,
    target_key: "position",
    stop_on_success: false,
};

#[test]
fn inverse_dynamics_learns_on_point_mass_expert_data() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = Config::load(&root.join("configs/smoke_point_mass.yaml")).unwrap();
    let artifacts = Artifacts::open(&root.join("artifacts")).unwrap();
    let set = artifacts
        .shape_set(&config.pretrain_key(Objective::Id).unwrap())
        .unwrap();

    let factory: EnvFactory =
        Arc::new(|| Ok(Box::new(PointMass::new(RenderSettings::fast())?) as Box<dyn Env>));
    let envs = VecEnv::new(factory, 4, 2).unwrap();
    let mut rng = SplitMix64::new(config.seed);
    let plan: Vec<(u64, Vec<f64>)> = (0..8)
        .map(|i| (i, PointMass::sample_goal(&mut rng)))
        .collect();
    let episodes = collect_expert(&envs, &plan, RECORDING).unwrap();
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

    // Finetuning, as the paper: demos of one context (the latent goal), encoded once by the frozen
    // encoder (no crops), then BC on the features.
    let goal = plan[0].1.clone();
    let demo_plan: Vec<(u64, Vec<f64>)> = (0..8).map(|i| (500 + i, goal.clone())).collect();
    let demos = collect_expert(&envs, &demo_plan, RECORDING).unwrap();
    let encode = Inference::new(&artifacts, &client, set, "encode").unwrap();
    let mut features = Vec::new(); // per episode, (T + 1) x 64
    for episode in &demos {
        let rows = idx::run::encode_frames(&encode, learner.params(), &episode.frames).unwrap();
        assert_eq!(rows.len(), (episode.len() + 1) * 64);
        assert!(
            rows.iter().all(|x| x.is_finite() && x.abs() < 1.0),
            "phi lies in (-1, 1)"
        );
        features.push(rows);
    }
    let finetune = config.finetune.as_ref().unwrap();
    let head_key = config
        .shape_keys()
        .into_iter()
        .find(|k| k.objective == "finetune_bc")
        .unwrap();
    let head_set = artifacts.shape_set(&head_key).unwrap();
    let schedule = Schedule {
        lr: finetune.lr,
        total_steps: finetune.steps,
    };
    let mut head = Learner::new(&artifacts, &client, head_set, config.seed, schedule).unwrap();
    let (obs_spec, action_spec) = (&head_set.batch[0], &head_set.batch[1]);
    let batch = obs_spec.shape[0] as usize;
    let mut head_losses = Vec::new();
    for _ in 0..finetune.steps {
        let (mut obs, mut actions) = (Vec::new(), Vec::new());
        for _ in 0..batch {
            let e = rng.below(demos.len() as u64) as usize;
            let t = rng.below(demos[e].len() as u64) as usize;
            obs.extend_from_slice(&features[e][t * 64..(t + 1) * 64]);
            actions.extend_from_slice(demos[e].action(t));
        }
        let host = HostBatch(vec![
            HostArray::from_f32(obs_spec, &obs).unwrap(),
            HostArray::from_f32(action_spec, &actions).unwrap(),
        ]);
        head_losses.push(head.step(&host.upload(&client).unwrap()).unwrap().loss());
    }
    let (first, last) = (
        head_losses[..3].iter().sum::<f32>() / 3.0,
        head_losses[head_losses.len() - 20..].iter().sum::<f32>() / 20.0,
    );
    eprintln!("finetune BC on frozen ID features: loss {first:.4} -> {last:.4}");
    assert!(last < first, "the BC head did not learn");

    // Evaluation: 4 fresh initial states on the demos' goal, one batched encode + act per step.
    let act = Inference::new(&artifacts, &client, head_set, "act").unwrap();
    assert_eq!(act.batch(), envs.len);
    let evaluation: Vec<(u64, Vec<f64>)> = plan[..4]
        .iter()
        .map(|(seed, goal)| (1000 + seed, goal.clone()))
        .collect();
    envs.reset(&evaluation).unwrap();
    let mut solved = [false; 4];
    // How close each episode gets to the (invisible) goal, against where it started.
    let distance = |o: &idx::envs::Observation| {
        let (p, g) = (o.part("position").unwrap(), o.part("goal").unwrap());
        ((p[0] - g[0]).powi(2) + (p[1] - g[1]).powi(2)).sqrt()
    };
    let mut start = Vec::new();
    let mut closest = [f32::INFINITY; 4];
    for step in 0..100 {
        let observed = envs.observe().unwrap();
        for (i, (observation, success)) in observed.iter().enumerate() {
            solved[i] |= success;
            closest[i] = closest[i].min(distance(observation));
            if step == 0 {
                start.push(distance(observation));
            }
        }
        let pixels: Vec<u8> = observed
            .iter()
            .flat_map(|(o, _)| o.pixels.clone())
            .collect();
        let phi = encode.run(learner.params(), &pixels).unwrap();
        let actions = act
            .run(head.params(), idx::runtime::bytes_of(&phi))
            .unwrap();
        // Four environments in different states: one action for all would mean the frozen
        // features or the head ignore the pixels.
        assert!(
            actions.iter().all(|a| a.is_finite()) && actions[..2] != actions[2..4],
            "the policy acts alike in different states: {actions:?}"
        );
        let actions: Vec<Vec<f32>> = actions.chunks(2).map(|a| a.to_vec()).collect();
        envs.step(&actions).unwrap();
    }
    let success_rate = solved.iter().filter(|&&s| s).count() as f64 / 4.0;
    let (start, closest) = (
        start.iter().sum::<f32>() / 4.0,
        closest.iter().sum::<f32>() / 4.0,
    );
    eprintln!(
        "evaluation: success rate {success_rate} over 4 episodes; mean distance to the goal \
         {start:.3} at the start, {closest:.3} at the closest"
    );
    // Not asserted: at this scale (8 pretraining episodes, 200 ID steps) the policy solves about 1 of
    // 4 episodes; success rates are the job of real runs, not of a CI test.
}
