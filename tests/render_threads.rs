//! More environment threads than EGL displays: threads share each display, make their renderers
//! while others draw, and the frames are still those one thread draws, with no rasterizer threads
//! (idx's setting) and with one per display. llvmpipe crashed on this (inside `mjr_render`) until
//! a display's draws were made one at a time (`envs::egl`): in 2 of 4 runs of this check, which
//! runs in a child process set up as it needs from its start.

use idx::envs::kitchen::{Kitchen, KitchenOptions};
use idx::envs::{Env, EnvFactory, RenderSettings, VecEnv};
use std::hash::{Hash, Hasher};
use std::process::Command;

/// Set in the child process that draws.
const CHILD: &str = "IDX_RENDER_THREADS_CHILD";

/// An ordering the relay data holds: microwave, kettle, light switch, slide cabinet.
const CONTEXT: [f64; 4] = [5.0, 6.0, 2.0, 3.0];

/// Every environment's frames over a few expert steps, from `count` kitchens on `threads` workers.
fn pool_frames(count: usize, threads: usize) -> Vec<Vec<u8>> {
    let factory: EnvFactory = std::sync::Arc::new(|| {
        let kitchen = Kitchen::new(
            Some((RenderSettings::fast(), 120)),
            KitchenOptions::default(),
        )?;
        Ok(Box::new(kitchen) as Box<dyn Env>)
    });
    let envs = VecEnv::new(factory, count, threads).unwrap();
    let episodes: Vec<(u64, Vec<f64>)> = (0..count).map(|i| (i as u64, CONTEXT.to_vec())).collect();
    envs.reset(&episodes).unwrap();
    let mut frames = Vec::new();
    for _ in 0..3 {
        envs.step(&envs.expert_actions().unwrap()).unwrap();
        frames.extend(envs.observe().unwrap().into_iter().map(|(o, _)| o.pixels));
    }
    frames
}

#[test]
fn many_threads_draw_the_frames_one_thread_draws() {
    if std::env::var_os(CHILD).is_some() {
        let one = pool_frames(24, 1);
        assert!(
            pool_frames(24, 8) == one,
            "8 threads drew other frames than 1"
        );
        assert_ne!(one[0], one[1], "seeded episodes differ");
        let mut hasher = std::collections::hash_map::DefaultHasher::new();
        one.hash(&mut hasher);
        println!("frames {:016x}", hasher.finish());
        return;
    }
    // idx's setting (src/main.rs: llvmpipe rasterizes on the drawing thread), and one rasterizer
    // thread per display, which the crash needed; both draw the same frames.
    let mut hashes = Vec::new();
    for rasterizer_threads in ["0", "1"] {
        let child = Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "many_threads_draw_the_frames_one_thread_draws",
                "--nocapture",
            ])
            .env(CHILD, "1")
            .env("LP_NUM_THREADS", rasterizer_threads)
            // glibc fills fresh and freed heap blocks with a pattern, so that a draw reading
            // memory another thread freed crashes rather than reads stale data.
            .env("MALLOC_PERTURB_", "165")
            .output()
            .unwrap();
        assert!(
            child.status.success(),
            "LP_NUM_THREADS={rasterizer_threads}: {}\n{}",
            child.status,
            String::from_utf8_lossy(&child.stdout)
        );
        let stdout = String::from_utf8_lossy(&child.stdout).into_owned();
        let hash = stdout
            .lines()
            .find_map(|l| l.strip_prefix("frames ").map(str::to_owned));
        hashes.push(hash.expect("the child printed its frames' hash"));
    }
    assert_eq!(
        hashes[0], hashes[1],
        "llvmpipe drew other frames with LP_NUM_THREADS=0 than with 1"
    );
}
