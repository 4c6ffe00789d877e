//! The kitchen env against D4RL's rules: velocity actions become position targets from the noisy
//! observation, the observation noise has franka_config.xml's amplitudes, renders show the
//! observed state and repeat, and bad input gets a clear error.

use idx::envs::kitchen::{self, Kitchen, KitchenOptions, INIT_QPOS, ROBOT_DOF, STATE_DIM};
use idx::envs::{asset_dir, Env, RenderSettings};

/// An ordering the relay data holds: microwave, kettle, light switch, slide cabinet.
const CONTEXT: [f64; 4] = [5.0, 6.0, 2.0, 3.0];
const CONFIG: &str =
    "gymnasium_robotics/envs/assets/kitchen_franka/franka_assets/franka_config.xml";

fn env(pixels: bool) -> Kitchen {
    let pixels = pixels.then_some((RenderSettings::fast(), 64));
    Kitchen::new(pixels, KitchenOptions::default()).unwrap()
}

/// `name='qpos{i}' ... {attribute}='a [b]'` of franka_config.xml, as D4RL's config reader takes it.
fn config_values(attribute: &str) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(asset_dir(CONFIG).unwrap().join(CONFIG)).unwrap();
    (0..STATE_DIM)
        .map(|i| {
            let line = text
                .lines()
                .find(|l| l.trim_start().starts_with(&format!("<qpos{i} ")))
                .unwrap_or_else(|| panic!("no qpos{i} in {CONFIG}"));
            let start = line.find(&format!("{attribute}='")).unwrap() + attribute.len() + 2;
            let value = &line[start..start + line[start..].find('\'').unwrap()];
            value
                .split_whitespace()
                .map(|v| v.parse().unwrap())
                .collect()
        })
        .collect()
}

/// The `ctrlrange` of each position actuator in actuator.xml, in order.
fn actuator_ctrlranges() -> Vec<[f64; 2]> {
    const ACTUATORS: &str =
        "gymnasium_robotics/envs/assets/kitchen_franka/franka_assets/actuator.xml";
    let text = std::fs::read_to_string(asset_dir(ACTUATORS).unwrap().join(ACTUATORS)).unwrap();
    text.lines()
        .filter(|l| l.trim_start().starts_with("<position "))
        .map(|l| {
            let start = l.find("ctrlrange=\"").unwrap() + 11;
            let range: Vec<f64> = l[start..start + l[start..].find('"').unwrap()]
                .split_whitespace()
                .map(|v| v.parse().unwrap())
                .collect();
            [range[0], range[1]]
        })
        .collect()
}

/// D4RL's rule, written out: target = clip(observed + clip(a, ±1)·2·0.08, pos_bound), and MuJoCo
/// clamps it to the ctrlrange (actuator.xml).
#[test]
fn actions_are_velocities_from_the_observed_state() {
    let bounds = config_values("pos_bound");
    let ctrlrange = actuator_ctrlranges();
    assert_eq!(ctrlrange.len(), ROBOT_DOF);
    let mut env = env(false);
    env.reset(3, &CONTEXT).unwrap();
    let mut moved = 0.0_f64;
    for t in 0..30 {
        let action: Vec<f32> = (0..ROBOT_DOF)
            .map(|j| 1.5 * ((t as f32) * 0.3 + j as f32).sin())
            .collect();
        let observed = *env.observed_state();
        let before = env.true_state();
        env.step(&action).unwrap();
        let targets = env.servo_targets();
        for j in 0..ROBOT_DOF {
            let velocity = (action[j] as f64).clamp(-1.0, 1.0) * 2.0;
            let want = (observed[j] + velocity * 0.08)
                .clamp(bounds[j][0], bounds[j][1])
                .clamp(ctrlrange[j][0], ctrlrange[j][1]);
            assert!((targets[j] - want).abs() < 1e-12, "step {t} joint {j}");
        }
        let after = env.true_state();
        moved = moved.max((after[0] - before[0]).abs());
    }
    assert!(moved > 0.05, "the arm barely moves: {moved}");
}

#[test]
fn observation_noise_has_d4rls_amplitudes() {
    let amplitude: Vec<f64> = config_values("pos_noise_amp")
        .iter()
        .map(|v| v[0])
        .collect();
    let mut env = env(false);
    let mut largest = [0.0_f64; STATE_DIM];
    for seed in 0..20 {
        env.reset(seed, &CONTEXT).unwrap();
        assert!(env.true_state().iter().zip(INIT_QPOS).all(|(a, b)| a == &b));
        for _ in 0..3 {
            let noise: Vec<f64> = env
                .observed_state()
                .iter()
                .zip(env.true_state())
                .map(|(o, t)| o - t)
                .collect();
            for i in 0..STATE_DIM {
                assert!(
                    noise[i].abs() <= 0.1 * amplitude[i] + 1e-12,
                    "dim {i}: {}",
                    noise[i]
                );
                largest[i] = largest[i].max(noise[i].abs());
            }
            env.step(&[0.0; ROBOT_DOF]).unwrap();
        }
    }
    for i in 0..STATE_DIM {
        assert!(
            largest[i] > 0.08 * amplitude[i],
            "dim {i} is barely noisy: {}",
            largest[i]
        );
    }
    let mut again = self::env(false);
    again.reset(19, &CONTEXT).unwrap();
    env.reset(19, &CONTEXT).unwrap();
    assert_eq!(
        again.observed_state(),
        env.observed_state(),
        "noise is seeded"
    );
}

#[test]
fn renders_show_the_observed_state_and_repeat() {
    let mut env = env(true);
    env.reset(5, &CONTEXT).unwrap();
    env.step(&[0.3; ROBOT_DOF]).unwrap();
    let observation = env.observe().unwrap();
    assert_eq!(observation.pixels.len(), 64 * 64 * 3);
    let observed: Vec<f64> = env.observed_state().to_vec();
    assert_eq!(env.render_state(&observed).unwrap(), observation.pixels);
    let true_pixels = env.render_state(&env.true_state()).unwrap();
    assert_ne!(
        true_pixels, observation.pixels,
        "images are rendered from the noisy state"
    );
    // Rendering another state leaves the simulation where it was.
    assert_eq!(env.observe().unwrap().pixels, observation.pixels);

    let mut other = self::env(true);
    other.reset(5, &CONTEXT).unwrap();
    other.step(&[0.3; ROBOT_DOF]).unwrap();
    assert_eq!(other.observe().unwrap().pixels, observation.pixels);

    // The kettle lifted by 20 cm shows.
    let mut lifted = observed.clone();
    lifted[25] += 0.2;
    let changed = env
        .render_state(&lifted)
        .unwrap()
        .iter()
        .zip(&observation.pixels)
        .filter(|(a, b)| a != b)
        .count();
    assert!(changed > 100, "{changed} pixels changed");

    let parts = &observation.parts;
    let goal = observation.part("goal").unwrap();
    assert_eq!(goal.iter().sum::<f32>(), 4.0);
    assert_eq!(goal[5] + goal[7 + 6] + goal[14 + 2] + goal[21 + 3], 4.0);
    assert_eq!(observation.part("position_object").unwrap().len(), 30);
    assert_eq!(observation.state.len(), 30);
    assert!(parts.iter().any(|(n, _)| *n == "object"));
}

#[test]
fn bad_input_is_a_clear_error() {
    let mut env = env(false);
    let err = env.reset(0, &[5.0, 6.0, 2.0]).unwrap_err().to_string();
    assert!(err.contains("4 distinct subtask indices"), "{err}");
    let err = env.reset(0, &[5.0, 5.0, 2.0, 3.0]).unwrap_err().to_string();
    assert!(err.contains("distinct"), "{err}");
    env.reset(0, &CONTEXT).unwrap();
    let err = env.step(&[0.0; 4]).unwrap_err().to_string();
    assert!(err.contains("9 finite numbers"), "{err}");
    let mut nan = [0.0; ROBOT_DOF];
    nan[3] = f32::NAN;
    assert!(env.step(&nan).is_err());
    assert_eq!(
        kitchen::parse_ordering("m-k-x-sl").unwrap_err().to_string(),
        "\"m-k-x-sl\": unknown kitchen subtask \"x\""
    );
}

/// Episodes of the scripted demonstrator on one context.
#[derive(Default)]
struct Demos {
    /// Episodes that completed all four subtasks.
    solved: usize,
    /// Subtasks completed, over all episodes.
    subtasks: usize,
    /// Per subtask the demonstrator worked on: (subtask, completed, control steps it took, or
    /// that were left when the episode ended on it).
    spans: Vec<(usize, bool, usize)>,
}

fn demonstrate(context: [usize; 4], seeds: std::ops::Range<u64>) -> Demos {
    let mut env = env(false);
    let vector = kitchen::subtasks::as_context(&context);
    let mut demos = Demos::default();
    for seed in seeds {
        env.reset(seed, &vector).unwrap();
        let (mut current, mut started) = (0, 0);
        for step in 0..=env.max_steps() {
            while current < 4 && env.progress().is_done(context[current]) {
                demos.spans.push((context[current], true, step - started));
                (current, started) = (current + 1, step);
            }
            if env.success() || step == env.max_steps() {
                break;
            }
            let action = env.expert_action();
            env.step(&action).unwrap();
        }
        if current < 4 {
            let left = env.max_steps() - started;
            demos.spans.push((context[current], false, left));
        }
        demos.solved += env.success() as usize;
        demos.subtasks += (0..7).filter(|&t| env.progress().is_done(t)).count();
    }
    demos
}

/// The demonstrator on every one of the 24 contexts of configs/kitchen.yaml, `seeds` per context,
/// on two threads: per context, what [`demonstrate`] counts.
fn demonstrator_results(seeds: std::ops::Range<u64>) -> Vec<Demos> {
    let contexts = kitchen::subtasks::scripted_contexts();
    let halves: Vec<Vec<Demos>> = std::thread::scope(|scope| {
        let workers: Vec<_> = contexts
            .chunks(12)
            .map(|chunk| {
                let seeds = seeds.clone();
                scope.spawn(move || {
                    chunk
                        .iter()
                        .map(|c| demonstrate(*c, seeds.clone()))
                        .collect()
                })
            })
            .collect();
        workers.into_iter().map(|w| w.join().unwrap()).collect()
    });
    halves.into_iter().flatten().collect()
}

/// The table sampled: one seeded episode on each of the 24 contexts (the first seed of the full
/// table's), every one completing all four subtasks with the noise on.
#[test]
fn the_demonstrator_completes_every_context() {
    let contexts = kitchen::subtasks::scripted_contexts();
    let results = demonstrator_results(0..1);
    let failed: Vec<String> = contexts
        .iter()
        .zip(&results)
        .filter(|(_, demos)| demos.solved != 1)
        .map(|(context, demos)| {
            let names: Vec<&str> = context
                .iter()
                .map(|&t| kitchen::SUBTASKS[t].short)
                .collect();
            format!("{} ({} subtasks done)", names.join("-"), demos.subtasks)
        })
        .collect();
    assert!(
        failed.is_empty(),
        "the demonstrator left contexts unfinished at seed 0: {failed:?}"
    );
}

/// The demonstrator's table over the 24 contexts of configs/kitchen.yaml (IDX_KITCHEN_EPISODES
/// seeded episodes each, 20 by default), then per subtask how often it was completed once begun
/// and how many steps it took (counting the move there). `make demonstrator-table` runs it; it
/// fails below 470 of 480 episodes with all four subtasks done (`IDX_KITCHEN_MIN_SOLVED` sets
/// another floor, e.g. for another episode count).
#[test]
#[ignore]
fn demonstrator_table() {
    let episodes: u64 = std::env::var("IDX_KITCHEN_EPISODES").map_or(20, |v| v.parse().unwrap());
    let contexts = kitchen::subtasks::scripted_contexts();
    let results = demonstrator_results(0..episodes);
    let (mut solved, mut subtasks) = (0, 0);
    for (context, demos) in contexts.iter().zip(&results) {
        let names: Vec<&str> = context
            .iter()
            .map(|&t| kitchen::SUBTASKS[t].short)
            .collect();
        println!(
            "| {:<9} | {:>3}/{episodes} | {:.2} |",
            names.join("-"),
            demos.solved,
            demos.subtasks as f64 / episodes as f64
        );
        solved += demos.solved;
        subtasks += demos.subtasks;
    }
    println!(
        "all four done: {solved}/{}; subtasks done per episode {:.2}",
        24 * episodes,
        subtasks as f64 / (24 * episodes) as f64
    );
    let floor: usize = std::env::var("IDX_KITCHEN_MIN_SOLVED").map_or(470, |v| v.parse().unwrap());
    let spans: Vec<&(usize, bool, usize)> = results.iter().flat_map(|d| &d.spans).collect();
    for (task, subtask) in kitchen::SUBTASKS.iter().enumerate() {
        let begun: Vec<_> = spans.iter().filter(|s| s.0 == task).collect();
        let done: Vec<usize> = begun.iter().filter(|s| s.1).map(|s| s.2).collect();
        let mean = done.iter().sum::<usize>() as f64 / done.len().max(1) as f64;
        println!(
            "{:<3} completed {:>3} of {:>3} begun, in {mean:.0} steps on average",
            subtask.short,
            done.len(),
            begun.len()
        );
    }
    assert!(
        solved >= floor,
        "the demonstrator completed {solved} of {} episodes, below {floor}",
        24 * episodes
    );
}

/// `env.action_noise` perturbs the demonstrator's actions, within [−1, 1], repeatably per seed.
#[test]
fn action_noise_is_seeded_and_bounded() {
    let actions = |noise: f64, seed: u64| -> Vec<Vec<f32>> {
        let options = KitchenOptions {
            action_noise: noise,
            ..KitchenOptions::default()
        };
        let mut env = Kitchen::new(None, options).unwrap();
        env.reset(seed, &CONTEXT).unwrap();
        (0..5)
            .map(|_| {
                let action = env.expert_action();
                env.step(&action).unwrap();
                action
            })
            .collect()
    };
    let clean = actions(0.0, 1);
    let noisy = actions(0.2, 1);
    assert_ne!(clean, noisy);
    assert_eq!(noisy, actions(0.2, 1));
    assert!(noisy.iter().flatten().all(|a| (-1.0..=1.0).contains(a)));
}
