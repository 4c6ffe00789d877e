//! Simulated environments, all behind one [`Env`] trait.

mod assets;
mod camera;
pub mod egl;
pub mod kitchen;
pub mod metaworld;
mod point_mass;
mod registry;
mod vec_env;

pub use assets::{asset_dir, find_assets};
pub use camera::{thread_renderers, Camera, RenderInputs, RenderSettings, View, Window};
pub use point_mass::{PointMass, MODEL as POINT_MASS_MODEL};
pub use registry::{setup, single_task, ContextOf, EnvSetup};
pub use vec_env::{default_threads, Advance, EnvFactory, VecEnv};

use anyhow::Result;

/// One observation: pixels as uint8 HWC plus the named low-dimensional parts, in the reference's
/// key order (docs/reference.md §1).
#[derive(Clone, Debug)]
pub struct Observation {
    pub pixels: Vec<u8>,
    pub parts: Vec<(&'static str, Vec<f32>)>,
    /// [`Env::state`] at this step: the States baseline's input.
    pub state: Vec<f32>,
}

impl Observation {
    pub fn part(&self, name: &str) -> Option<&[f32]> {
        self.parts
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| v.as_slice())
    }
}

pub trait Env {
    /// The action width; actions lie in [-1, 1].
    fn action_dim(&self) -> usize;
    /// Control steps after which an episode ends.
    fn max_steps(&self) -> usize;
    /// Starts an episode: `seed` draws the initial state, `context` is the task (e.g. a goal).
    fn reset(&mut self, seed: u64, context: &[f64]) -> Result<()>;
    /// Applies one control step; actions are clipped to [-1, 1].
    fn step(&mut self, action: &[f32]) -> Result<()>;
    /// The current observation, rendered.
    fn observe(&mut self) -> Result<Observation>;
    /// Whether the task is solved in the current state.
    fn success(&self) -> bool;
    /// The scripted expert's action in the current state.
    fn expert_action(&self) -> Vec<f32>;
    /// The low-dimensional state of the States baseline and the probes.
    fn state(&self) -> Vec<f32>;
}
