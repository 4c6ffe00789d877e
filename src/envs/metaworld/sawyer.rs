//! The Sawyer arm every Meta-World task shares: metaworld 3.1.1's `SawyerXYZEnv` mechanics
//! (mocap hand control, gripper actuators, frame skip, the hand reset) over one MuJoCo model.

use anyhow::{anyhow, Context, Result};
use mujoco_rs::mujoco_c::{
    mjModel, mjNEQDATA, mj_forward, mj_resetData, mj_rnePostConstraint, mj_step, mjtEq,
};
use mujoco_rs::prelude::*;
use std::path::Path;

/// Physics steps per control step (`frame_skip`).
pub const FRAME_SKIP: usize = 5;
/// Control steps the hand reset holds the mocap at the initial position (`_reset_hand`).
const HAND_RESET_STEPS: usize = 50;
/// The mocap quaternion Meta-World pins the hand to.
const HAND_QUAT: [f64; 4] = [1.0, 0.0, 1.0, 0.0];
/// `reset_mocap_welds`: every weld's eq_data (metaworld's 11 values; MuJoCo 3.17 appends a 12th,
/// left at its default).
const WELD_DATA: [f64; 11] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 5.0];

pub type Data = MjData<Box<MjModel>>;

pub struct Sawyer {
    pub data: Data,
    hand: usize,
    right_claw: usize,
    left_claw: usize,
    mocap: usize,
    fingers: [usize; 2],
    /// The left and right finger pads' geoms.
    pads: [usize; 2],
}

impl Sawyer {
    /// Loads `path`, which `model_path` has found (it names `make setup` when the file is missing).
    pub fn load(path: &Path) -> Result<Sawyer> {
        let model =
            MjModel::from_xml(path).map_err(|e| anyhow!("loading {}: {e:?}", path.display()))?;
        let mut data = MjData::new(Box::new(model));
        // SAFETY: writes within the model's equality arrays.
        unsafe {
            let raw = data.model_mut().ffi_mut();
            for i in 0..raw.neq as usize {
                if *raw.eq_type.add(i) == mjtEq::mjEQ_WELD as i32 {
                    for (k, v) in WELD_DATA.iter().enumerate() {
                        *raw.eq_data.add(i * mjNEQDATA as usize + k) = *v;
                    }
                }
            }
        }
        let mut sawyer = Sawyer {
            hand: 0,
            right_claw: 0,
            left_claw: 0,
            mocap: 0,
            fingers: [0, 0],
            pads: [0, 0],
            data,
        };
        sawyer.hand = sawyer.body("hand")?;
        sawyer.right_claw = sawyer.body("rightclaw")?;
        sawyer.left_claw = sawyer.body("leftclaw")?;
        sawyer.fingers = [
            sawyer.site("rightEndEffector")?,
            sawyer.site("leftEndEffector")?,
        ];
        sawyer.pads = [sawyer.geom("leftpad_geom")?, sawyer.geom("rightpad_geom")?];
        let mocap_body = sawyer.body("mocap")?;
        let mocap = sawyer.model().ffi().body_mocapid;
        // SAFETY: body_mocapid has nbody entries and mocap_body is a valid body id.
        sawyer.mocap = usize::try_from(unsafe { *mocap.add(mocap_body) })
            .context("the `mocap` body is not a mocap body")?;
        Ok(sawyer)
    }

    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// The model, for the per-reset edits tasks make (object and goal positions).
    pub fn model_raw(&mut self) -> &mut mjModel {
        // SAFETY: tasks only rewrite positions and colours, never sizes or addresses.
        unsafe { self.data.model_mut().ffi_mut() }
    }

    /// Moves body `id` in the model (metaworld's `model.body(name).pos = ...`).
    pub fn set_body_pos(&mut self, id: usize, pos: &[f64]) {
        let raw = self.model_raw();
        // SAFETY: id is a valid body id; body_pos has 3 entries per body.
        unsafe { std::ptr::copy_nonoverlapping(pos.as_ptr(), raw.body_pos.add(3 * id), 3) };
    }

    /// Moves site `id` in the model (metaworld's `model.site(name).pos = ...`).
    pub fn set_site_pos(&mut self, id: usize, pos: &[f64; 3]) {
        let raw = self.model_raw();
        // SAFETY: id is a valid site id; site_pos has 3 entries per site.
        unsafe { std::ptr::copy_nonoverlapping(pos.as_ptr(), raw.site_pos.add(3 * id), 3) };
    }

    /// Site `id`'s position in the model, relative to its body.
    pub fn model_site_pos(&self, id: usize) -> [f64; 3] {
        let raw = self.model().ffi();
        // SAFETY: id is a valid site id; site_pos has 3 entries per site.
        unsafe { [0, 1, 2].map(|k| *raw.site_pos.add(3 * id + k)) }
    }

    fn id(&self, kind: MjtObjBase, what: &str, name: &str) -> Result<usize> {
        self.model()
            .name_to_id(kind, name)
            .with_context(|| format!("the Meta-World model has no {what} {name:?}"))
    }

    pub fn body(&self, name: &str) -> Result<usize> {
        self.id(MjtObjBase::mjOBJ_BODY, "body", name)
    }

    pub fn site(&self, name: &str) -> Result<usize> {
        self.id(MjtObjBase::mjOBJ_SITE, "site", name)
    }

    pub fn geom(&self, name: &str) -> Result<usize> {
        self.id(MjtObjBase::mjOBJ_GEOM, "geom", name)
    }

    /// The (qpos, qvel) addresses of joint `name`.
    pub fn joint(&self, name: &str) -> Result<(usize, usize)> {
        let id = self.id(MjtObjBase::mjOBJ_JOINT, "joint", name)?;
        let raw = self.model().ffi();
        // SAFETY: id is a valid joint id.
        unsafe {
            Ok((
                *raw.jnt_qposadr.add(id) as usize,
                *raw.jnt_dofadr.add(id) as usize,
            ))
        }
    }

    pub fn body_pos(&self, id: usize) -> [f64; 3] {
        self.data.xpos()[id]
    }

    pub fn body_quat(&self, id: usize) -> [f64; 4] {
        self.data.xquat()[id]
    }

    pub fn site_pos(&self, id: usize) -> [f64; 3] {
        self.data.site_xpos()[id]
    }

    pub fn geom_pos(&self, id: usize) -> [f64; 3] {
        self.data.geom_xpos()[id]
    }

    pub fn geom_mat(&self, id: usize) -> [f64; 9] {
        self.data.geom_xmat()[id]
    }

    pub fn body_mat(&self, id: usize) -> [f64; 9] {
        self.data.xmat()[id]
    }

    pub fn site_mat(&self, id: usize) -> [f64; 9] {
        self.data.site_xmat()[id]
    }

    pub fn hand_pos(&self) -> [f64; 3] {
        self.body_pos(self.hand)
    }

    /// `tcp_center`: midway between the two fingertips.
    pub fn tcp_center(&self) -> [f64; 3] {
        let (r, l) = (
            self.site_pos(self.fingers[0]),
            self.site_pos(self.fingers[1]),
        );
        [0, 1, 2].map(|i| (r[i] + l[i]) / 2.0)
    }

    /// `touching_object`: whether both finger pads push on geom `object` (a positive summed
    /// constraint force over each pad's contacts with it).
    pub fn touching(&self, object: usize) -> bool {
        let data = self.data.ffi();
        let (left, right) = (self.pads[0] as i32, self.pads[1] as i32);
        let object = object as i32;
        let mut force = [0.0, 0.0];
        for i in 0..data.ncon as usize {
            // SAFETY: i < ncon, the number of active contacts in `contact`.
            let contact = unsafe { &*data.contact.add(i) };
            let touches = |g: i32| contact.geom1 == g || contact.geom2 == g;
            if !touches(object) {
                continue;
            }
            // metaworld indexes efc_force with the contact's efc_address as NumPy does, so -1
            // (an excluded contact) reads the last entry.
            let at = if contact.efc_address < 0 {
                data.nefc + contact.efc_address
            } else {
                contact.efc_address
            };
            // SAFETY: 0 <= at < nefc whenever the contact has constraint rows, which is when
            // it can read any (nefc is 0 otherwise, and then `at` is negative).
            let f = if at >= 0 && at < data.nefc {
                unsafe { *data.efc_force.add(at as usize) }
            } else {
                0.0
            };
            if touches(left) {
                force[0] += f;
            }
            if touches(right) {
                force[1] += f;
            }
        }
        force[0] > 0.0 && force[1] > 0.0
    }

    /// The claws' distance over 0.1, clipped to [0, 1]: the observation's gripper opening.
    pub fn gripper_opening(&self) -> f64 {
        let (r, l) = (
            self.body_pos(self.right_claw),
            self.body_pos(self.left_claw),
        );
        (distance(&r, &l) / 0.1).clamp(0.0, 1.0)
    }

    /// `mj_resetData`: the model's initial state.
    pub fn reset_data(&mut self) {
        // SAFETY: model and data belong together.
        unsafe { mj_resetData(self.model().ffi(), self.data.ffi_mut()) }
    }

    pub fn forward(&mut self) {
        // SAFETY: as above.
        unsafe { mj_forward(self.model().ffi(), self.data.ffi_mut()) }
    }

    /// `do_simulation`: the gripper controls held for `frames` physics steps.
    pub fn simulate(&mut self, gripper: [f64; 2], frames: usize) {
        self.data.ctrl_mut()[..2].copy_from_slice(&gripper);
        self.step_physics(frames);
        // SAFETY: as above. gymnasium calls it after every simulation; kept for parity.
        unsafe { mj_rnePostConstraint(self.model().ffi(), self.data.ffi_mut()) }
    }

    /// `frames` bare `mj_step` calls with the controls as they are.
    pub fn step_physics(&mut self, frames: usize) {
        for _ in 0..frames {
            // SAFETY: as above.
            unsafe { mj_step(self.model().ffi(), self.data.ffi_mut()) }
        }
    }

    pub fn mocap_pos(&self) -> [f64; 3] {
        self.data.mocap_pos()[self.mocap]
    }

    pub fn set_mocap(&mut self, pos: [f64; 3]) {
        self.data.mocap_pos_mut()[self.mocap] = pos;
        self.data.mocap_quat_mut()[self.mocap] = HAND_QUAT;
    }

    /// `_reset_hand`: hold the mocap at `init` with the gripper open for 50 control steps.
    pub fn reset_hand(&mut self, init: [f64; 3]) {
        for _ in 0..HAND_RESET_STEPS {
            self.set_mocap(init);
            self.simulate([-1.0, 1.0], FRAME_SKIP);
        }
    }

    pub fn qpos(&self, at: usize) -> f64 {
        self.data.qpos()[at]
    }

    /// `data.qpos[at] = value` with no forward pass: positions are read stale until the next step.
    pub fn write_qpos(&mut self, at: usize, value: f64) {
        self.data.qpos_mut()[at] = value;
    }

    /// metaworld's default `_set_obj_xyz`: the main object's free joint at qpos[9..12], its six
    /// velocities zeroed, then a forward pass.
    pub fn set_object_xyz(&mut self, pos: &[f64]) {
        self.set_joint(9, &pos[..3], 9, 6);
    }

    /// `set_state` for a slice of qpos and qvel: write them, zero nothing else, and run forward.
    /// The qvel slice is cut at the end as NumPy cuts it (stick-pull zeroes `qvel[16:18]` of 17).
    pub fn set_joint(&mut self, qpos_at: usize, qpos: &[f64], qvel_at: usize, qvel_len: usize) {
        self.data.qpos_mut()[qpos_at..qpos_at + qpos.len()].copy_from_slice(qpos);
        let qvel = self.data.qvel_mut();
        let end = (qvel_at + qvel_len).min(qvel.len());
        qvel[qvel_at.min(end)..end].fill(0.0);
        self.forward();
    }
}

pub fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}
