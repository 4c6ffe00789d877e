//! The planar point mass of docs/reference.md §1.1: dm_control's `point_mass.xml` with a 0.05 s
//! timestep, 100 control steps, an invisible goal as the context, and the PD expert.

use super::{asset_dir, Camera, Env, Observation, RenderInputs, RenderSettings};
use crate::seeded::SplitMix64;
use anyhow::{bail, Context, Result};
use mujoco_rs::prelude::*;
use std::sync::Arc;

/// The reference's image size; configs may render smaller images for CPU-scale runs.
pub const IMAGE_SIZE: usize = 84;
pub const TIMESTEP: f64 = 0.05;
pub const EPISODE_STEPS: usize = 100;
/// The slide joints' range; initial positions and goals are drawn uniformly inside it.
pub const LIMIT: f64 = 0.29;
/// `near_target > 0.99` of dm_control's tolerance, i.e. distance below 0.015991.
pub const SUCCESS_RADIUS: f64 = 0.015991;
pub const MODEL: &str = "dm_control/suite/point_mass.xml";

pub struct PointMass {
    data: MjData<Arc<MjModel>>,
    camera: Camera,
    goal: [f64; 2],
}

impl PointMass {
    pub fn new(settings: RenderSettings) -> Result<PointMass> {
        PointMass::with_image_size(settings, IMAGE_SIZE)
    }

    /// A point mass rendering `image_size`² frames from the same camera.
    pub fn with_image_size(settings: RenderSettings, image_size: usize) -> Result<PointMass> {
        let path = asset_dir(MODEL)?.join(MODEL);
        let mut model = MjModel::from_xml(&path)
            .map_err(|e| anyhow::anyhow!("loading {}: {e:?}", path.display()))?;
        settings.apply(&mut model, image_size, image_size);
        let target_geom = model
            .geom("target")
            .context("point_mass.xml has no `target` geom")?
            .id;
        // SAFETY: writes within the model's option struct and geom arrays.
        unsafe {
            let raw = model.ffi_mut();
            raw.opt.timestep = TIMESTEP;
            // vis_goal=False: the goal is the context and must not show in the pixels.
            *raw.geom_matid.add(target_geom) = -1;
            *raw.geom_rgba.add(4 * target_geom + 3) = 0.0;
        }
        let camera_id = model
            .camera("fixed")
            .context("point_mass.xml has no `fixed` camera")?
            .id;
        let camera = Camera::fixed(&model, camera_id, image_size, image_size)?;
        let data = MjData::new(Arc::new(model));
        Ok(PointMass {
            data,
            camera,
            goal: [0.0; 2],
        })
    }

    pub fn position(&self) -> [f64; 2] {
        let q = self.data.qpos();
        [q[0], q[1]]
    }

    pub fn velocity(&self) -> [f64; 2] {
        let v = self.data.qvel();
        [v[0], v[1]]
    }

    pub fn distance_to_goal(&self) -> f64 {
        let p = self.position();
        ((p[0] - self.goal[0]).powi(2) + (p[1] - self.goal[1]).powi(2)).sqrt()
    }

    /// What the next frame is drawn from.
    pub fn render_inputs(&self) -> RenderInputs<'_> {
        RenderInputs::of(self.data.model(), &self.data, &self.camera)
    }

    /// A goal drawn uniformly in the joint range, as the reference draws one per context.
    pub fn sample_goal(rng: &mut SplitMix64) -> Vec<f64> {
        (0..2)
            .map(|_| rng.range(-LIMIT as f32, LIMIT as f32) as f64)
            .collect()
    }
}

impl Env for PointMass {
    fn action_dim(&self) -> usize {
        2
    }

    fn max_steps(&self) -> usize {
        EPISODE_STEPS
    }

    fn reset(&mut self, seed: u64, context: &[f64]) -> Result<()> {
        if context.len() != 2 || context.iter().any(|g| !g.is_finite() || g.abs() > LIMIT) {
            bail!("a point-mass context is a goal (x, y) within ±{LIMIT}, got {context:?}");
        }
        self.goal = [context[0], context[1]];
        self.data.reset();
        let mut rng = SplitMix64::new(seed);
        for q in self.data.qpos_mut().iter_mut() {
            *q = rng.range(-LIMIT as f32, LIMIT as f32) as f64;
        }
        self.data.qvel_mut().fill(0.0);
        // The target geom stays where the XML put it: it is invisible, and success reads `goal`.
        self.data.forward();
        Ok(())
    }

    fn step(&mut self, action: &[f32]) -> Result<()> {
        if action.len() != 2 || action.iter().any(|a| !a.is_finite()) {
            bail!("a point-mass action is 2 finite numbers, got {action:?}");
        }
        for (ctrl, a) in self.data.ctrl_mut().iter_mut().zip(action) {
            *ctrl = a.clamp(-1.0, 1.0) as f64;
        }
        self.data.step();
        Ok(())
    }

    fn observe(&mut self) -> Result<Observation> {
        let pixels = self.camera.render(&mut self.data)?;
        let as_f32 = |v: [f64; 2]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        Ok(Observation {
            pixels,
            parts: vec![
                ("position", as_f32(self.position())),
                ("velocity", as_f32(self.velocity())),
                ("success", vec![self.success() as u8 as f32]),
                ("goal", as_f32(self.goal)),
            ],
            state: self.state(),
        })
    }

    fn success(&self) -> bool {
        self.distance_to_goal() < SUCCESS_RADIUS
    }

    /// The reference's PD expert: clip(10·(goal − position) − 1.0·velocity, −1, 1).
    fn expert_action(&self) -> Vec<f32> {
        let (p, v) = (self.position(), self.velocity());
        (0..2)
            .map(|i| (10.0 * (self.goal[i] - p[i]) - v[i]).clamp(-1.0, 1.0) as f32)
            .collect()
    }

    /// The reference's point-mass States input is `position` only (docs/reference.md §8.10).
    fn state(&self) -> Vec<f32> {
        self.position().iter().map(|&x| x as f32).collect()
    }
}
