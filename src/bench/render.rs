//! `idx bench render`: rendered env-steps per second of the point mass, a Meta-World task or the
//! kitchen, at MuJoCo's defaults (idx's default) and at `render.fast`, each against the same
//! scene and settings drawn through the Python bindings' `mujoco.Renderer`.

use super::median;
use crate::envs::kitchen::{self, Kitchen, KitchenOptions};
use crate::envs::metaworld::{self, MetaWorld, Pixels, StateKeys};
use crate::envs::{Env, EnvFactory, PointMass, RenderSettings, VecEnv};
use crate::project_files;
use crate::seeded::SplitMix64;
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

const PYTHON: &str = ".deps/oracle-venv-mujoco317/bin/python";
const SCRIPT: &str = "tests/oracle/render_bench.py";

/// What `idx bench render` draws.
#[derive(Clone, Copy)]
enum Scene {
    /// The paper's 84 px point mass.
    PointMass,
    MetaWorld(&'static str),
    Kitchen,
}

impl Scene {
    fn parse(name: &str) -> Result<Scene> {
        Ok(match name {
            "point-mass" => Scene::PointMass,
            "kitchen" => Scene::Kitchen,
            task => Scene::MetaWorld(metaworld::spec(task)?.name),
        })
    }

    fn describe(self) -> String {
        match self {
            Scene::PointMass => {
                "point mass, camera `fixed` at 84x84, 1 physics step per env-step".into()
            }
            Scene::MetaWorld(task) => format!("{task}, corner2 320x240 cropped to 120x120"),
            Scene::Kitchen => "kitchen, the reference's free camera at 120x120 rendered from the \
                               noisy observed state, 40 physics steps per env-step"
                .into(),
        }
    }

    /// The scene's env factory, its action width and `envs` episode starts.
    fn envs(
        self,
        envs: usize,
        settings: RenderSettings,
        rng: &mut SplitMix64,
    ) -> Result<(EnvFactory, usize, Starts)> {
        Ok(match self {
            Scene::PointMass => {
                let factory: EnvFactory =
                    Arc::new(move || Ok(Box::new(PointMass::new(settings)?) as Box<dyn Env>));
                let starts = (0..envs as u64)
                    .map(|i| (i, PointMass::sample_goal(rng)))
                    .collect();
                (factory, 2, starts)
            }
            Scene::Kitchen => {
                let factory: EnvFactory = Arc::new(move || {
                    let pixels = Some((settings, kitchen::IMAGE_SIZE));
                    Ok(Box::new(Kitchen::new(pixels, KitchenOptions::default())?) as Box<dyn Env>)
                });
                let context = kitchen::subtasks::eval_contexts().remove(0);
                let starts = (0..envs as u64).map(|i| (i, context.clone())).collect();
                (factory, kitchen::ROBOT_DOF, starts)
            }
            Scene::MetaWorld(task) => {
                let factory: EnvFactory = Arc::new(move || {
                    let pixels = Some(Pixels {
                        settings,
                        image_size: metaworld::IMAGE_SIZE,
                        hide_goal: task == "pick-place",
                    });
                    let env = MetaWorld::new(task, pixels, StateKeys::PositionGoalObject)?;
                    Ok(Box::new(env) as Box<dyn Env>)
                });
                let spec = metaworld::spec(task)?;
                let starts = (0..envs as u64)
                    .map(|i| (i, metaworld::draw_layout(spec, rng)))
                    .collect();
                (factory, 4, starts)
            }
        })
    }

    /// The Python side's scene, model file and flags.
    fn python_args(self) -> Result<(&'static str, PathBuf, Vec<&'static str>)> {
        Ok(match self {
            Scene::PointMass => {
                let model = crate::envs::POINT_MASS_MODEL;
                (
                    "point-mass",
                    crate::envs::asset_dir(model)?.join(model),
                    vec![],
                )
            }
            Scene::Kitchen => (
                "kitchen",
                crate::envs::asset_dir(kitchen::MODEL)?.join(kitchen::MODEL),
                vec![],
            ),
            Scene::MetaWorld(task) => {
                let model = metaworld::model_path(metaworld::spec(task)?)?;
                let hide = if task == "pick-place" {
                    vec!["--hide-goal"]
                } else {
                    vec![]
                };
                ("metaworld", model, hide)
            }
        })
    }
}

/// Episode starts: (seed, context) per environment.
type Starts = Vec<(u64, Vec<f64>)>;

/// Untimed steps before each timed pass: Mesa compiles shader variants on the first frames a
/// context draws (the Python side likewise drops its first pass).
const WARM_UP: usize = 5;

/// Rendered env-steps/s of `envs` lockstep environments, `steps` random-action steps each, timed
/// after `WARM_UP` steps and a reset to the same starts.
fn lockstep_fps(
    scene: Scene,
    envs: usize,
    threads: usize,
    steps: usize,
    settings: RenderSettings,
) -> Result<f64> {
    let mut rng = SplitMix64::new(0);
    let (factory, action_dim, starts) = scene.envs(envs, settings, &mut rng)?;
    let pool = VecEnv::new(factory, envs, threads)?;
    let mut step = || -> Result<()> {
        let actions: Vec<Vec<f32>> = (0..envs)
            .map(|_| (0..action_dim).map(|_| rng.range(-1.0, 1.0)).collect())
            .collect();
        pool.step(&actions)?;
        pool.observe()?;
        Ok(())
    };
    pool.reset(&starts)?;
    pool.observe()?;
    for _ in 0..WARM_UP {
        step()?;
    }
    pool.reset(&starts)?;
    pool.observe()?;
    let start = Instant::now();
    for _ in 0..steps {
        step()?;
    }
    Ok((envs * steps) as f64 / start.elapsed().as_secs_f64())
}

fn python_fps(scene: Scene, mujoco_defaults: bool, frames: usize) -> Result<(String, Vec<f64>)> {
    let python = project_files::candidates(PYTHON)
        .into_iter()
        .find(|p| p.exists())
        .with_context(|| format!("{PYTHON} is missing; `make oracle-venv` installs it"))?;
    let script = project_files::candidates(SCRIPT)
        .into_iter()
        .find(|p| p.exists())
        .with_context(|| format!("{SCRIPT} not found"))?;
    let (name, model, flags) = scene.python_args()?;
    let mut command = std::process::Command::new(python);
    // Headless, as idx renders: EGL (the bindings default to GLFW, which needs a display).
    command.env("MUJOCO_GL", "egl");
    command
        .arg(script)
        .args(["--scene", name, "--model"])
        .arg(model)
        .args(["--frames", &frames.to_string(), "--repeats", "1"])
        .args(flags);
    if mujoco_defaults {
        command.arg("--mujoco-defaults");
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

/// One setting's medians: idx on one thread, Python on one thread, and their per-repeat ratios.
#[derive(Default)]
struct Side {
    idx: Vec<f64>,
    python: Vec<f64>,
}

impl Side {
    fn measure(
        &mut self,
        scene: Scene,
        settings: RenderSettings,
        mujoco_defaults: bool,
        steps: usize,
    ) -> Result<String> {
        self.idx.push(lockstep_fps(scene, 1, 1, steps, settings)?);
        let (version, fps) = python_fps(scene, mujoco_defaults, steps)?;
        self.python.extend(fps);
        Ok(version)
    }

    fn ratio(&self) -> f64 {
        let ratios: Vec<f64> = self
            .idx
            .iter()
            .zip(&self.python)
            .map(|(a, b)| a / b)
            .collect();
        median(&ratios)
    }
}

pub fn render(env: &str, repeats: usize, steps: usize, threads: usize) -> Result<()> {
    let scene = Scene::parse(env)?;
    println!("bench render: {}", scene.describe());
    let (displays, renderer) = crate::envs::egl::display_count()?;
    println!(
        "EGL: {displays} display(s) with GL renderer {renderer}, taken by worker threads in turn"
    );
    let fast = RenderSettings::fast();
    let reference = RenderSettings::mujoco_defaults();
    let cropped = RenderSettings {
        crop_viewport: true,
        ..fast
    };
    let cropping = matches!(scene, Scene::MetaWorld(_));
    let (mut fast_side, mut reference_side) = (Side::default(), Side::default());
    let (mut all, mut crop) = (Vec::new(), Vec::new());
    let mut version = String::new();
    // Interleave the sides so that machine noise hits each.
    for _ in 0..repeats {
        version = fast_side.measure(scene, fast, false, steps)?;
        reference_side.measure(scene, reference, true, steps)?;
        all.push(lockstep_fps(scene, 2 * threads, threads, steps, fast)?);
        if cropping {
            crop.push(lockstep_fps(scene, 1, 1, steps, cropped)?);
        }
    }
    println!(
        "medians of {repeats} repeats, env-steps/s; Python is mujoco {version}'s mujoco.Renderer"
    );
    println!("| setting | idx, 1 thread | Python, 1 thread | ratio idx/Python |");
    println!("|---|---|---|---|");
    for (name, side) in [
        ("MuJoCo's defaults (idx's default)", &reference_side),
        ("render.fast", &fast_side),
    ] {
        println!(
            "| {name} | {:.1} | {:.1} | {:.2} |",
            median(&side.idx),
            median(&side.python),
            side.ratio()
        );
    }
    let (one, all) = (median(&fast_side.idx), median(&all));
    println!(
        "MuJoCo's defaults cost {:.1}x render.fast's time per env-step (idx, 1 thread)",
        one / median(&reference_side.idx)
    );
    println!(
        "idx, {threads} threads, fast: {all:.1} env-steps/s ({:.2}x one thread)",
        all / one
    );
    if cropping {
        let crop = median(&crop);
        println!(
            "idx, 1 thread, render.fast with render.crop_viewport: {crop:.1} env-steps/s ({:.2}x \
             render.fast alone; not pixel-identical)",
            crop / one
        );
    }
    println!("ratio {:.2}", reference_side.ratio());
    println!("ratio render.fast {:.2}", fast_side.ratio());
    Ok(())
}
