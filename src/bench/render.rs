//! `idx bench render`: rendered env-steps per second of a Meta-World task or the kitchen, on one
//! thread and on every core, against the same scene and settings through the Python bindings'
//! `mujoco.Renderer`.

use super::median;
use crate::envs::kitchen::{self, Kitchen, KitchenOptions};
use crate::envs::metaworld::{self, MetaWorld, Pixels, StateKeys};
use crate::envs::{Env, EnvFactory, RenderSettings, VecEnv};
use crate::project_files;
use crate::seeded::SplitMix64;
use anyhow::{bail, Context, Result};
use std::sync::Arc;
use std::time::Instant;

const PYTHON: &str = ".deps/oracle-venv-mujoco317/bin/python";
const SCRIPT: &str = "tests/oracle/render_bench.py";
const KITCHEN_SCRIPT: &str = "tests/oracle/kitchen_render_bench.py";
const KITCHEN: &str = "kitchen";

/// `crop_viewport`: draw only the kept window (`render.crop_viewport`, not pixel-identical).
fn pixels(task: &str, crop_viewport: bool) -> Pixels {
    Pixels {
        settings: RenderSettings {
            crop_viewport,
            ..RenderSettings::default()
        },
        image_size: metaworld::IMAGE_SIZE,
        hide_goal: task == "pick-place",
    }
}

/// Episode starts: (seed, context) per environment.
type Starts = Vec<(u64, Vec<f64>)>;

/// The scene's env factory, its action width and `envs` episode starts.
fn scene(
    task: &str,
    envs: usize,
    crop_viewport: bool,
    rng: &mut SplitMix64,
) -> Result<(EnvFactory, usize, Starts)> {
    if task == KITCHEN {
        let factory: EnvFactory = Arc::new(|| {
            let pixels = Some((RenderSettings::default(), kitchen::IMAGE_SIZE));
            Ok(Box::new(Kitchen::new(pixels, KitchenOptions::default())?) as Box<dyn Env>)
        });
        let context = kitchen::subtasks::eval_contexts().remove(0);
        let starts = (0..envs as u64).map(|i| (i, context.clone())).collect();
        return Ok((factory, kitchen::ROBOT_DOF, starts));
    }
    let name = task.to_string();
    let factory: EnvFactory = Arc::new(move || {
        let pixels = Some(pixels(&name, crop_viewport));
        let env = MetaWorld::new(&name, pixels, StateKeys::PositionGoalObject)?;
        Ok(Box::new(env) as Box<dyn Env>)
    });
    let spec = metaworld::spec(task)?;
    let starts = (0..envs as u64)
        .map(|i| (i, metaworld::draw_layout(spec, rng)))
        .collect();
    Ok((factory, 4, starts))
}

/// Rendered env-steps/s of `envs` lockstep environments, `steps` random-action steps each.
fn lockstep_fps(
    task: &str,
    envs: usize,
    threads: usize,
    steps: usize,
    crop_viewport: bool,
) -> Result<f64> {
    let mut rng = SplitMix64::new(0);
    let (factory, action_dim, starts) = scene(task, envs, crop_viewport, &mut rng)?;
    let pool = VecEnv::new(factory, envs, threads)?;
    pool.reset(&starts)?;
    pool.observe()?;
    let start = Instant::now();
    for _ in 0..steps {
        let actions: Vec<Vec<f32>> = (0..envs)
            .map(|_| (0..action_dim).map(|_| rng.range(-1.0, 1.0)).collect())
            .collect();
        pool.step(&actions)?;
        pool.observe()?;
    }
    Ok((envs * steps) as f64 / start.elapsed().as_secs_f64())
}

fn python_fps(task: &str, frames: usize, repeats: usize) -> Result<(String, Vec<f64>)> {
    let python = project_files::candidates(PYTHON)
        .into_iter()
        .find(|p| p.exists())
        .with_context(|| format!("{PYTHON} is missing; `make oracle-venv` installs it"))?;
    let relative = if task == KITCHEN {
        KITCHEN_SCRIPT
    } else {
        SCRIPT
    };
    let script = project_files::candidates(relative)
        .into_iter()
        .find(|p| p.exists())
        .with_context(|| format!("{relative} not found"))?;
    let model = if task == KITCHEN {
        crate::envs::asset_dir(kitchen::MODEL)?.join(kitchen::MODEL)
    } else {
        metaworld::model_path(metaworld::spec(task)?)?
    };
    let mut command = std::process::Command::new(python);
    // Headless, as idx renders: EGL (the bindings default to GLFW, which needs a display).
    command.env("MUJOCO_GL", "egl");
    command.arg(script).arg("--model").arg(model).args([
        "--frames",
        &frames.to_string(),
        "--repeats",
        &repeats.to_string(),
    ]);
    if task != KITCHEN && pixels(task, false).hide_goal {
        command.arg("--hide-goal");
    }
    let output = command.output().context("running the Python renderer")?;
    if !output.status.success() {
        bail!(
            "the Python renderer failed: {}",
            String::from_utf8_lossy(&output.stderr)
        );
    }
    #[derive(serde::Deserialize)]
    struct Reply {
        mujoco: String,
        fps: Vec<f64>,
    }
    let reply: Reply = serde_json::from_slice(&output.stdout)?;
    Ok((reply.mujoco, reply.fps))
}

pub fn render(task: &str, repeats: usize, steps: usize, threads: usize) -> Result<()> {
    if task == KITCHEN {
        println!(
            "bench render: kitchen, the reference's free camera at 120x120 rendered from the \
             noisy observed state, 40 physics steps per env-step, shadows/reflections/MSAA off"
        );
    } else {
        metaworld::spec(task)?;
        println!(
            "bench render: {task}, corner2 320x240 cropped to 120x120, shadows/reflections/MSAA off"
        );
    }
    let (displays, renderer) = crate::envs::egl::display_count()?;
    println!(
        "EGL: {displays} display(s) with GL renderer {renderer}, taken by worker threads in turn"
    );
    // Interleave the sides so that machine noise hits each.
    let cropping = task != KITCHEN;
    let (mut one, mut cropped, mut all, mut python) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut version = String::new();
    for _ in 0..repeats {
        one.push(lockstep_fps(task, 1, 1, steps, false)?);
        if cropping {
            cropped.push(lockstep_fps(task, 1, 1, steps, true)?);
        }
        all.push(lockstep_fps(task, 2 * threads, threads, steps, false)?);
        let (v, fps) = python_fps(task, steps, 1)?;
        version = v;
        python.extend(fps);
    }
    let (one, all, python) = (median(&one), median(&all), median(&python));
    println!("idx, 1 thread:        {one:8.1} env-steps/s (median of {repeats})");
    println!(
        "idx, {threads} threads:       {all:8.1} env-steps/s ({:.2}x one thread)",
        all / one
    );
    println!("python mujoco {version}: {python:8.1} env-steps/s (mujoco.Renderer, 1 thread)");
    println!("ratio {:.2}", one / python);
    if cropping {
        let cropped = median(&cropped);
        println!(
            "idx, 1 thread, render.crop_viewport: {cropped:8.1} env-steps/s ({:.2}x the \
             default; not pixel-identical)",
            cropped / one
        );
        println!("ratio with render.crop_viewport {:.2}", cropped / python);
    }
    Ok(())
}
