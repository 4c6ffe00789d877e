//! The point mass behaves like the reference's: seeded resets inside the joint range, the PD expert
//! reaches any goal within the episode, the goal is invisible, and pixels show the mass.

use idx::envs::{Env, PointMass, RenderSettings};
use idx::seeded::SplitMix64;

fn env() -> PointMass {
    PointMass::new(RenderSettings::fast()).expect("MuJoCo and EGL set up by `make setup`")
}

#[test]
fn expert_reaches_every_goal() {
    let mut env = env();
    let mut rng = SplitMix64::new(11);
    let mut steps_to_success = Vec::new();
    for episode in 0..10 {
        let goal = PointMass::sample_goal(&mut rng);
        env.reset(episode, &goal).unwrap();
        let solved = (1..=env.max_steps()).find(|_| {
            let action = env.expert_action();
            env.step(&action).unwrap();
            env.success()
        });
        let steps = solved.unwrap_or_else(|| panic!("episode {episode}: expert missed {goal:?}"));
        steps_to_success.push(steps);
    }
    eprintln!("expert: 10/10 successes, steps to success {steps_to_success:?}");
}

#[test]
fn resets_are_seeded_and_inside_the_joint_range() {
    let mut env = env();
    let goal = [0.1, -0.2];
    env.reset(7, &goal).unwrap();
    let first = env.position();
    env.reset(7, &goal).unwrap();
    assert_eq!(env.position(), first);
    env.reset(8, &goal).unwrap();
    assert_ne!(env.position(), first);
    for seed in 0..50 {
        env.reset(seed, &goal).unwrap();
        assert!(env.position().iter().all(|p| p.abs() <= 0.29));
        assert_eq!(env.velocity(), [0.0, 0.0]);
    }
    assert!(
        env.reset(0, &[0.5, 0.0]).is_err(),
        "goals outside the arena are refused"
    );
}

#[test]
fn pixels_show_the_mass_but_not_the_goal() {
    let mut env = env();
    env.reset(3, &[0.2, 0.2]).unwrap();
    let a = env.observe().unwrap();
    assert_eq!(a.pixels.len(), 84 * 84 * 3);
    let names: Vec<&str> = a.parts.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, ["position", "velocity", "success", "goal"]);
    // Same state, another goal: the image must not change (the goal is the latent context).
    env.reset(3, &[-0.2, -0.1]).unwrap();
    assert_eq!(
        env.observe().unwrap().pixels,
        a.pixels,
        "the goal is visible"
    );
    // Moving the mass changes the image.
    for _ in 0..20 {
        let action = env.expert_action();
        env.step(&action).unwrap();
    }
    let moved = env.observe().unwrap().pixels;
    let changed = moved.iter().zip(&a.pixels).filter(|(x, y)| x != y).count();
    assert!(
        changed > 10,
        "only {changed} bytes changed after the mass moved"
    );
}

#[test]
fn the_fixed_camera_looks_straight_down_with_y_up() {
    let mut env = env();
    for seed in [1, 2, 3] {
        env.reset(seed, &[0.0, 0.0]).unwrap();
        let [x, y] = env.position();
        let pixels = env.observe().unwrap().pixels;
        // The mass is the only bright orange thing on the dark blue arena.
        let (mut rows, mut cols, mut n) = (0.0, 0.0, 0.0);
        for (i, rgb) in pixels.chunks(3).enumerate() {
            if rgb[0] > 120 && rgb[0] > rgb[2] + 40 {
                rows += (i / 84) as f64;
                cols += (i % 84) as f64;
                n += 1.0;
            }
        }
        assert!(n > 0.0, "seed {seed}: the mass is not in the image");
        // fovy 45° from 0.75 m: the image spans ±0.74·tan(22.5°) = ±0.307 m at the mass's height.
        let half_extent = 0.74 * (22.5f64).to_radians().tan();
        let expected = (41.5 - y / half_extent * 42.0, 41.5 + x / half_extent * 42.0);
        let found = (rows / n, cols / n);
        assert!(
            (found.0 - expected.0).abs() < 2.5 && (found.1 - expected.1).abs() < 2.5,
            "seed {seed}: mass at ({x:.3}, {y:.3}) drawn at {found:?}, expected {expected:?}"
        );
    }
}

/// Rolls out the expert in `count` point masses on `threads` workers; returns every step's pixels
/// and successes.
fn vec_rollout(count: usize, threads: usize, steps: usize) -> Vec<Vec<(Vec<u8>, bool)>> {
    use idx::envs::{EnvFactory, VecEnv};
    let factory: EnvFactory = std::sync::Arc::new(|| Ok(Box::new(env()) as Box<dyn Env>));
    let envs = VecEnv::new(factory, count, threads).unwrap();
    let mut rng = SplitMix64::new(5);
    let episodes: Vec<(u64, Vec<f64>)> = (0..count)
        .map(|i| (100 + i as u64, PointMass::sample_goal(&mut rng)))
        .collect();
    envs.reset(&episodes).unwrap();
    (0..steps)
        .map(|_| {
            let actions = envs.expert_actions().unwrap();
            envs.step(&actions).unwrap();
            envs.observe()
                .unwrap()
                .into_iter()
                .map(|(o, s)| (o.pixels, s))
                .collect()
        })
        .collect()
}

#[test]
fn vec_env_results_do_not_depend_on_the_thread_count() {
    let one = vec_rollout(5, 1, 30);
    let two = vec_rollout(5, 2, 30);
    assert_eq!(one.len(), 30);
    assert!(
        one == two,
        "1 and 2 worker threads gave different trajectories"
    );
    let distinct: std::collections::BTreeSet<_> = one[29].iter().map(|(p, _)| p.clone()).collect();
    assert_eq!(distinct.len(), 5, "the five environments should differ");
}

/// Environments made on one thread share its renderer (one EGL context, not one each), and every
/// frame they render interleaved equals the frame a lone environment renders.
#[test]
fn cameras_of_one_thread_share_a_renderer_and_render_what_lone_ones_do() {
    use idx::envs::thread_renderers;
    let episodes = [(1u64, [0.1, -0.2]), (2, [-0.15, 0.2]), (3, [0.2, 0.05])];
    let step = |env: &mut PointMass| {
        let action = env.expert_action();
        env.step(&action).unwrap();
        env.observe().unwrap().pixels
    };
    // Each made, rolled out and dropped in turn: a renderer of its own.
    let lone: Vec<Vec<Vec<u8>>> = episodes
        .iter()
        .map(|(seed, goal)| {
            let mut env = env();
            env.reset(*seed, goal).unwrap();
            (0..10).map(|_| step(&mut env)).collect()
        })
        .collect();
    assert_eq!(thread_renderers(), 0, "a dropped camera frees its renderer");
    let mut envs: Vec<PointMass> = episodes.iter().map(|_| env()).collect();
    assert_eq!(thread_renderers(), 1, "three point masses, one renderer");
    for (env, (seed, goal)) in envs.iter_mut().zip(&episodes) {
        env.reset(*seed, goal).unwrap();
    }
    // Step t of every environment before step t + 1 of any.
    let mut shared: Vec<Vec<Vec<u8>>> = vec![Vec::new(); envs.len()];
    for _ in 0..10 {
        for (frames, env) in shared.iter_mut().zip(envs.iter_mut()) {
            frames.push(step(env));
        }
    }
    for (e, (shared, lone)) in shared.iter().zip(&lone).enumerate() {
        for (t, (a, b)) in shared.iter().zip(lone).enumerate() {
            assert!(
                a == b,
                "env {e} step {t}: the shared renderer drew another frame"
            );
        }
    }
    let distinct: std::collections::BTreeSet<&Vec<u8>> = lone.iter().map(|f| &f[9]).collect();
    assert_eq!(distinct.len(), 3, "the three episodes look different");
}
