//! Frames of each environment drawn both ways idx can draw them (its default, MuJoCo's own
//! settings, and `render.fast`), with what each frame was drawn from, so that
//! tests/oracle/reference_frames.py can draw the same frames through the Python bindings'
//! `mujoco.Renderer` at MuJoCo's defaults (what dm_control, Meta-World and gymnasium-robotics
//! render with) and compare them. `make reference-frames` runs both (docs/deviations.md).
//!
//!     cargo run --release --example reference_frames [-- OUT_DIR]   (default: target/reference-frames)
//!
//! Per scene, OUT_DIR/<scene>/ holds `fast.npy` and `mujoco_defaults.npy` (N×H×W×3 uint8, top row
//! first; Meta-World's bottom row first, as the reference read mujoco-py's buffer), one
//! `episode-<seed>.mjb` per episode (the model as the default-rendering env set it up) and
//! `inputs.json` (each frame's qpos and mocap poses, and the view).

use anyhow::{bail, ensure, Context, Result};
use idx::envs::kitchen::{Kitchen, KitchenOptions};
use idx::envs::metaworld::{self, MetaWorld, Pixels, StateKeys};
use idx::envs::{Env, PointMass, RenderInputs, RenderSettings, View};
use idx::runtime::TensorSpec;
use idx::seeded::SplitMix64;
use std::path::{Path, PathBuf};

/// Seeded expert episodes per scene, and every how many steps a frame is kept.
const EPISODES: u64 = 3;
const EVERY: usize = 25;

/// The scenes compared: the paper's point mass at 84 px, pick-place (goal hidden, as its configs
/// do), one ML45 training task, and the kitchen.
const SCENES: [&str; 4] = ["point-mass", "pick-place", "drawer-open", "kitchen"];

/// One scene's env, with the inputs of its next frame.
enum SceneEnv {
    PointMass(PointMass),
    MetaWorld(MetaWorld),
    Kitchen(Kitchen),
}

impl SceneEnv {
    fn new(scene: &str, settings: RenderSettings) -> Result<SceneEnv> {
        Ok(match scene {
            "point-mass" => SceneEnv::PointMass(PointMass::new(settings)?),
            "kitchen" => SceneEnv::Kitchen(Kitchen::new(
                Some((settings, 120)),
                KitchenOptions::default(),
            )?),
            task => {
                let pixels = Pixels {
                    settings,
                    image_size: metaworld::IMAGE_SIZE,
                    hide_goal: task == "pick-place",
                };
                let env = MetaWorld::new(task, Some(pixels), StateKeys::PositionGoalObject)?;
                SceneEnv::MetaWorld(env)
            }
        })
    }

    fn env(&mut self) -> &mut dyn Env {
        match self {
            SceneEnv::PointMass(env) => env,
            SceneEnv::MetaWorld(env) => env,
            SceneEnv::Kitchen(env) => env,
        }
    }

    fn inputs(&self) -> Result<RenderInputs<'_>> {
        match self {
            SceneEnv::PointMass(env) => Ok(env.render_inputs()),
            SceneEnv::MetaWorld(env) => env.render_inputs().context("no pixels"),
            SceneEnv::Kitchen(env) => env.render_inputs().context("no pixels"),
        }
    }

    /// Episode `seed`'s context, drawn as the env's datasets draw one.
    fn context(&self, seed: u64) -> Vec<f64> {
        let mut rng = SplitMix64::new(seed);
        match self {
            SceneEnv::PointMass(_) => PointMass::sample_goal(&mut rng),
            SceneEnv::MetaWorld(env) => env.draw_layout(&mut rng),
            SceneEnv::Kitchen(_) => {
                let contexts = idx::envs::kitchen::subtasks::eval_contexts();
                contexts[seed as usize % contexts.len()].clone()
            }
        }
    }
}

#[derive(serde::Serialize)]
struct FrameInputs {
    mjb: String,
    qpos: Vec<f64>,
    mocap_pos: Vec<f64>,
    mocap_quat: Vec<f64>,
}

#[derive(serde::Serialize)]
struct SceneInputs {
    scene: String,
    view: View,
    /// Meta-World's frames are kept bottom row first.
    bottom_up: bool,
    frames: Vec<FrameInputs>,
}

/// Steps both envs through the same expert episodes and keeps every `EVERY`th frame of each.
fn draw(scene: &str, out: &Path) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut fast = SceneEnv::new(scene, RenderSettings::fast())?;
    let mut reference = SceneEnv::new(scene, RenderSettings::mujoco_defaults())?;
    let (mut fast_frames, mut reference_frames) = (Vec::new(), Vec::new());
    let mut frames = Vec::new();
    let mut view = None;
    for seed in 0..EPISODES {
        let context = fast.context(seed);
        fast.env().reset(seed, &context)?;
        reference.env().reset(seed, &context)?;
        for step in 0..fast.env().max_steps() {
            if step % EVERY == 0 {
                let inputs = reference.inputs()?;
                ensure!(
                    inputs.qpos == fast.inputs()?.qpos,
                    "{scene}: the two envs left the same episode"
                );
                // The model changes only at a reset (a layout, a goal).
                let mjb = format!("episode-{seed}.mjb");
                if step == 0 {
                    inputs
                        .model
                        .save_to_file(out.join(&mjb))
                        .map_err(|e| anyhow::anyhow!("saving {mjb}: {e:?}"))?;
                }
                view = Some(inputs.view);
                frames.push(FrameInputs {
                    mjb,
                    qpos: inputs.qpos,
                    mocap_pos: inputs.mocap_pos,
                    mocap_quat: inputs.mocap_quat,
                });
                fast_frames.extend(fast.env().observe()?.pixels);
                reference_frames.extend(reference.env().observe()?.pixels);
            }
            let action = fast.env().expert_action();
            fast.env().step(&action)?;
            reference.env().step(&action)?;
        }
    }
    let Some(view) = view else {
        bail!("{scene}: no frames");
    };
    let shape = vec![
        frames.len() as i64,
        view.window.height as i64,
        view.window.width as i64,
        3,
    ];
    for (name, bytes) in [
        ("fast", &fast_frames),
        ("mujoco_defaults", &reference_frames),
    ] {
        let spec = TensorSpec {
            name: name.into(),
            shape: shape.clone(),
            dtype: "uint8".into(),
        };
        idx::npy::write(&out.join(format!("{name}.npy")), &spec, bytes)?;
    }
    let inputs = SceneInputs {
        scene: scene.into(),
        view,
        bottom_up: matches!(fast, SceneEnv::MetaWorld(_)),
        frames,
    };
    std::fs::write(out.join("inputs.json"), serde_json::to_vec(&inputs)?)
        .with_context(|| format!("writing {}", out.display()))?;
    println!("{scene}: {} frames in {}", shape[0], out.display());
    Ok(())
}

fn main() -> Result<()> {
    let out = std::env::args().nth(1).map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("target/reference-frames"),
        PathBuf::from,
    );
    for scene in SCENES {
        draw(scene, &out.join(scene))?;
    }
    Ok(())
}
