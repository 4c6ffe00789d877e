//! The Franka kitchen of D4RL (docs/reference.md §1.3) on gymnasium-robotics 1.4.2's model: joint
//! velocity actions integrated from the noisy observation into position servos, D4RL's
//! observation noise, seven subtasks, and images from the reference's free camera rendered at the
//! observed (noisy) state.

mod demonstrator;
pub mod subtasks;

pub use demonstrator::Demonstrator;
pub use subtasks::{context_order, goal_one_hot, parse_ordering, Progress, SUBTASKS};

use super::camera::FreeView;
use super::{asset_dir, Camera, Env, Observation, RenderInputs, RenderSettings};
use crate::seeded::SplitMix64;
use anyhow::{anyhow, bail, Context, Result};
use mujoco_rs::mujoco_c::{mj_camlight, mj_comPos, mj_kinematics};
use mujoco_rs::prelude::*;

pub const MODEL: &str =
    "gymnasium_robotics/envs/assets/kitchen_franka/kitchen_assets/kitchen_env_model.xml";
pub const IMAGE_SIZE: usize = 120;
/// D4RL's episode limit.
pub const EPISODE_STEPS: usize = 280;
/// 9 robot joints (7 arm, 2 fingers), then 21 object joints.
pub const ROBOT_DOF: usize = 9;
pub const STATE_DIM: usize = 30;
/// Physics steps of 0.002 s per control step (D4RL's `frame_skip`).
const FRAME_SKIP: usize = 40;
/// A control step's duration, which turns a velocity action into a position target.
pub const CONTROL_DT: f64 = 0.08;
/// D4RL's `act_amp`: an action of 1 is 2 rad/s (or m/s for the fingers).
pub const ACTION_SCALE: f64 = 2.0;
/// D4RL's `robot_noise_ratio`, applied to the per-joint amplitudes below.
const NOISE_RATIO: f64 = 0.1;
/// `pos_noise_amp` of franka_config.xml for qpos0..qpos29: D4RL reads one entry per state
/// dimension, so object i takes entry 9 + i.
const NOISE_AMPLITUDE: [f64; STATE_DIM] = [
    0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, // robot
    0.005, 0.005, // desk slides
    0.0005, 0.0005, 0.0005, 0.0005, 0.0005, 0.0005, // buttons and lights
    0.005, 0.005, 0.005, 0.1, 0.1, 0.1, 0.005, 0.005, 0.005, 0.1, 0.1, 0.1, 0.005,
];
/// `pos_bound` of franka_config.xml for the robot joints: D4RL clips position targets to it.
const ROBOT_POSITION_BOUND: [[f64; 2]; ROBOT_DOF] = [
    [-2.9, 2.9],
    [-1.8, 1.8],
    [-2.9, 2.9],
    [-3.1, 0.0],
    [-2.9, 2.9],
    [0.0, 3.8],
    [-2.9, 2.9],
    [0.0, 0.04],
    [0.0, 0.04],
];
/// D4RL's `init_qpos` (KitchenV0), which gymnasium-robotics copies.
pub const INIT_QPOS: [f64; STATE_DIM] = [
    1.48388023e-01,
    -1.76848573e00,
    1.84390296e00,
    -2.47685760e00,
    2.60252026e-01,
    7.12533105e-01,
    1.59515394e00,
    4.79267505e-02,
    3.71350919e-02,
    -2.66279850e-04,
    -5.18043486e-05,
    3.12877220e-05,
    -4.51199853e-05,
    -3.90842156e-06,
    -4.22629655e-05,
    6.28065475e-05,
    4.04984708e-05,
    4.62730939e-04,
    -2.26906415e-04,
    -4.65501369e-04,
    -6.44129196e-03,
    -1.77048263e-03,
    1.08009684e-03,
    -2.69397440e-01,
    3.50383255e-01,
    1.61944683e00,
    1.00618764e00,
    4.06395120e-03,
    -6.62095997e-03,
    -2.68278933e-04,
];
/// The reference's dm_control `MovableCamera`.
const VIEW: FreeView = FreeView {
    lookat: [-0.2, 0.5, 2.0],
    distance: 2.2,
    azimuth: 70.0,
    elevation: -35.0,
};
const FOVY: f64 = 45.0;

/// The kitchen's switches beyond D4RL's behaviour.
#[derive(Clone, Copy, Debug, Default)]
pub struct KitchenOptions {
    /// Subtasks count only in the context's order (D4RL and the reference accept any order).
    pub ordered_success: bool,
    /// Success reads the true state rather than the noisy observation (D4RL reads the latter).
    pub noise_free_success: bool,
    /// Standard deviation of Gaussian noise the demonstrator adds to its actions.
    pub action_noise: f64,
    /// Steps, observes and renders without planning the demonstrator's action (the expert action
    /// is then zeros), and poses only what the camera needs: `idx bench render`, whose Python loop
    /// plans nothing, compares the same work this way.
    pub without_demonstrator: bool,
}

pub struct Kitchen {
    data: MjData<Box<MjModel>>,
    camera: Option<Camera>,
    options: KitchenOptions,
    rng: SplitMix64,
    /// The noisy observed state: the policy's input and the velocity actions' origin.
    observed: [f64; STATE_DIM],
    progress: Progress,
    demonstrator: Demonstrator,
    expert: Vec<f32>,
}

impl Kitchen {
    /// `pixels`: the render settings and image size, or none for a state-only env.
    pub fn new(
        pixels: Option<(RenderSettings, usize)>,
        options: KitchenOptions,
    ) -> Result<Kitchen> {
        let path = asset_dir(MODEL)?.join(MODEL);
        let mut model =
            MjModel::from_xml(&path).map_err(|e| anyhow!("loading {}: {e:?}", path.display()))?;
        ensure_d4rl_shape(&model)?;
        let pedestal = pedestal_geom(&model)?;
        // SAFETY: writes within the model's geom arrays and visual struct.
        unsafe {
            let raw = model.ffi_mut();
            // D4RL's model does not collide with the robot's pedestal.
            *raw.geom_contype.add(pedestal) = 0;
            *raw.geom_conaffinity.add(pedestal) = 0;
            raw.vis.global.fovy = FOVY as f32;
        }
        let camera = match pixels {
            Some((settings, size)) => {
                settings.apply(&mut model, size, size);
                Some(Camera::free(&model, VIEW, size, size)?)
            }
            None => None,
        };
        let demonstrator = Demonstrator::new(&model)?;
        let order = subtasks::parse_ordering(subtasks::EVAL_ORDERINGS[0])?;
        Ok(Kitchen {
            data: MjData::new(Box::new(model)),
            camera,
            options,
            rng: SplitMix64::new(0),
            observed: INIT_QPOS,
            progress: Progress::new(order, options.ordered_success),
            demonstrator,
            expert: vec![0.0; ROBOT_DOF],
        })
    }

    /// The true 30-d state (qpos).
    pub fn true_state(&self) -> [f64; STATE_DIM] {
        let mut state = [0.0; STATE_DIM];
        state.copy_from_slice(&self.data.qpos()[..STATE_DIM]);
        state
    }

    pub fn observed_state(&self) -> &[f64; STATE_DIM] {
        &self.observed
    }

    /// The position targets the last step sent to the servos (the robot's ctrl).
    pub fn servo_targets(&self) -> [f64; ROBOT_DOF] {
        let mut ctrl = [0.0; ROBOT_DOF];
        ctrl.copy_from_slice(&self.data.ctrl()[..ROBOT_DOF]);
        ctrl
    }

    pub fn progress(&self) -> &Progress {
        &self.progress
    }

    /// What the next frame is drawn from: the noisy observed state, as `observe` draws it; `None`
    /// without pixels.
    pub fn render_inputs(&self) -> Option<RenderInputs<'_>> {
        let camera = self.camera.as_ref()?;
        let mut inputs = RenderInputs::of(self.data.model(), &self.data, camera);
        inputs.qpos[..STATE_DIM].copy_from_slice(&self.observed);
        Some(inputs)
    }

    /// Renders `state` (30-d, as stored in a dataset) without changing the simulation: the import
    /// re-renders relay episodes with it.
    pub fn render_state(&mut self, state: &[f64]) -> Result<Vec<u8>> {
        let true_state = self.true_state();
        self.show(state);
        let pixels = self.render();
        let observed = self.observed;
        self.show(&observed);
        self.data.qpos_mut()[..STATE_DIM].copy_from_slice(&true_state);
        pixels
    }

    fn render(&mut self) -> Result<Vec<u8>> {
        match &mut self.camera {
            Some(camera) => camera.render(&mut self.data),
            None => Ok(Vec::new()),
        }
    }

    /// Writes `state` into qpos and computes the kinematics, the camera and the Jacobians' frames
    /// there; qpos is left as `state`.
    fn show(&mut self, state: &[f64]) {
        self.data.qpos_mut()[..STATE_DIM].copy_from_slice(&state[..STATE_DIM]);
        forward_kinematics(&mut self.data);
    }

    /// Draws the noisy observation, scores the subtasks and plans the demonstrator's action.
    /// The kinematics are left at the observed state (qpos stays true: the next `mj_step`
    /// recomputes everything from it), so renders and the demonstrator see what the observation
    /// says, as in the reference.
    fn observe_state(&mut self) {
        let true_state = self.true_state();
        for (i, obs) in self.observed.iter_mut().enumerate() {
            let u = 2.0 * self.rng.uniform_f64() - 1.0;
            *obs = true_state[i] + NOISE_RATIO * NOISE_AMPLITUDE[i] * u;
        }
        let scored = if self.options.noise_free_success {
            true_state
        } else {
            self.observed
        };
        self.progress.update(&scored);
        let observed = self.observed;
        if self.options.without_demonstrator {
            self.data.qpos_mut()[..STATE_DIM].copy_from_slice(&observed);
            camera_kinematics(&mut self.data);
            self.data.qpos_mut()[..STATE_DIM].copy_from_slice(&true_state);
            return;
        }
        self.show(&observed);
        self.expert = self.demonstrator.action(
            &mut self.data,
            &observed,
            &self.progress,
            self.options.action_noise,
            &mut self.rng,
        );
        self.data.qpos_mut()[..STATE_DIM].copy_from_slice(&true_state);
    }
}

/// The kinematics, the Jacobians' frames and the camera at the data's qpos.
fn forward_kinematics(data: &mut MjData<Box<MjModel>>) {
    let m = data.model().ffi() as *const _;
    // SAFETY: model and data belong together.
    unsafe {
        let d = data.ffi_mut();
        mj_kinematics(m, d);
        mj_comPos(m, d);
        mj_camlight(m, d);
    }
}

/// The kinematics and the camera at the data's qpos: what a render needs, no Jacobians' frames.
fn camera_kinematics(data: &mut MjData<Box<MjModel>>) {
    let m = data.model().ffi() as *const _;
    // SAFETY: model and data belong together.
    unsafe {
        let d = data.ffi_mut();
        mj_kinematics(m, d);
        mj_camlight(m, d);
    }
}

/// D4RL's layout: nq 30, nv 29, nu 9.
fn ensure_d4rl_shape(model: &MjModel) -> Result<()> {
    let raw = model.ffi();
    if (raw.nq, raw.nv, raw.nu) != (30, 29, 9) {
        bail!(
            "{MODEL}: nq {}, nv {}, nu {}, but the kitchen needs D4RL's 30, 29, 9",
            raw.nq,
            raw.nv,
            raw.nu
        );
    }
    Ok(())
}

/// The unnamed cylinder under the arm's base link.
fn pedestal_geom(model: &MjModel) -> Result<usize> {
    let link0 = model
        .name_to_id(MjtObjBase::mjOBJ_BODY, "panda0_link0")
        .context("the kitchen model has no body panda0_link0")?;
    let raw = model.ffi();
    // SAFETY: indices within nbody and ngeom.
    unsafe {
        let base = *raw.body_parentid.add(link0);
        (0..raw.ngeom as usize)
            .find(|&g| {
                *raw.geom_bodyid.add(g) == base
                    && *raw.geom_type.add(g) == MjtGeom::mjGEOM_CYLINDER as i32
            })
            .context("the kitchen model's robot base has no pedestal cylinder")
    }
}

impl Env for Kitchen {
    fn action_dim(&self) -> usize {
        ROBOT_DOF
    }

    fn max_steps(&self) -> usize {
        EPISODE_STEPS
    }

    /// D4RL's fixed initial state with zero velocity; `seed` draws the observation noise.
    fn reset(&mut self, seed: u64, context: &[f64]) -> Result<()> {
        let order = context_order(context)?;
        self.data.reset();
        self.data.qpos_mut()[..STATE_DIM].copy_from_slice(&INIT_QPOS);
        self.data.qvel_mut().fill(0.0);
        self.data.forward();
        self.rng = SplitMix64::new(seed);
        self.progress = Progress::new(order, self.options.ordered_success);
        self.demonstrator.reset();
        self.observe_state();
        Ok(())
    }

    /// D4RL's `ctrl_velocity_limits` then `ctrl_position_limits`: the servo target is the
    /// observed robot qpos plus velocity × 0.08 s, within the position bounds and ctrlrange.
    fn step(&mut self, action: &[f32]) -> Result<()> {
        if action.len() != ROBOT_DOF || action.iter().any(|a| !a.is_finite()) {
            bail!("a kitchen action is {ROBOT_DOF} finite numbers, got {action:?}");
        }
        let ctrlrange = self.data.model().ffi().actuator_ctrlrange;
        for (i, &a) in action.iter().enumerate() {
            let velocity = (a as f64).clamp(-1.0, 1.0) * ACTION_SCALE;
            let [low, high] = ROBOT_POSITION_BOUND[i];
            // SAFETY: actuator i < nu = 9 (checked at load); ctrlrange has 2 entries each.
            let (c_low, c_high) = unsafe { (*ctrlrange.add(2 * i), *ctrlrange.add(2 * i + 1)) };
            let target = (self.observed[i] + velocity * CONTROL_DT).clamp(low, high);
            self.data.ctrl_mut()[i] = target.clamp(c_low, c_high);
        }
        for _ in 0..FRAME_SKIP {
            self.data.step();
        }
        self.observe_state();
        Ok(())
    }

    fn observe(&mut self) -> Result<Observation> {
        let pixels = self.render()?;
        let as_f32 = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        Ok(Observation {
            pixels,
            parts: vec![
                ("position", as_f32(&self.observed[..ROBOT_DOF])),
                ("object", as_f32(&self.observed[ROBOT_DOF..])),
                ("goal", goal_one_hot(self.progress.order())),
                ("success", vec![self.success() as u8 as f32]),
                ("position_object", as_f32(&self.observed)),
            ],
            state: self.state(),
        })
    }

    fn success(&self) -> bool {
        self.progress.all_done()
    }

    /// The scripted demonstrator's action (planned when the observation was drawn).
    fn expert_action(&self) -> Vec<f32> {
        self.expert.clone()
    }

    /// The reference's kitchen States input: `position_object`, the observed 30-d state.
    fn state(&self) -> Vec<f32> {
        self.observed.iter().map(|&x| x as f32).collect()
    }
}
