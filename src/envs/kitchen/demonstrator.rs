//! A scripted kitchen demonstrator: waypoint plans per subtask, turned into D4RL's velocity
//! action `clip((q_des − q_obs) / 0.08 / 2, −1, 1)`, as the relay data's actions were derived.
//!
//! Free-space moves and the last stretch onto a handle are joint-space reaches to postures that
//! damped-least-squares IK finds when the plan is made (every joint arriving together at the
//! servos' top speed); contact phases (turning a knob, pushing, swinging a door, carrying the
//! kettle) are damped-least-squares Jacobian steps on the fingertip point. It sees only the
//! observation: the kinematics it reads are at the observed (noisy) state. The servos sag under
//! gravity by τ_g / kp, so both add that offset; joints at their limits drop out of the
//! Jacobian, and a null-space term pulls the arm toward a preferred posture.

use super::subtasks::Progress;
use super::{forward_kinematics, ACTION_SCALE, CONTROL_DT, INIT_QPOS, ROBOT_DOF, STATE_DIM};
use crate::seeded::SplitMix64;
use anyhow::{Context, Result};
use mujoco_rs::mujoco_c::{mjData, mjModel, mj_comVel, mj_jac, mj_rne};
use mujoco_rs::prelude::*;

const ARM: usize = 7;
type Vec3 = [f64; 3];
/// A rotation matrix, row-major as MuJoCo stores it.
type Mat3 = [f64; 9];

/// The point between the finger pads: this far along the gripper axis from the `end_effector`
/// site. (Reaching door handles to 1.2 cm before closing did not help the table.)
const TIP: f64 = 0.025;
/// For the hinge cabinet's handle only, the aimed point moves this far up (along the gripper's
/// own x axis in the plans' orientations), which seats the handle between the pads. Shifting it
/// for every subtask helped the hinge but hurt the rest.
const HINGE_TIP_SHIFT: Vec3 = [0.0, 0.0, 0.018];
/// The fraction of the hinge door's angle the gripper turns with it (see `Step::Arc`): turning
/// fully drove joint 1 through 3.5 rad into joint 5's limit.
const HINGE_TURN: f64 = 0.5;
/// How high the kettle is carried.
const KETTLE_LIFT: Vec3 = [0.0, 0.0, 0.06];
/// How far the kettle grasp points the gripper below level (radians; 20 degrees).
const KETTLE_TILT: f64 = 0.35;
/// The kettle's height in the state (its free joint's z).
const KETTLE_Z: usize = 25;
/// How far the hand rises after letting the kettle go, before a subtask on the panel above.
const KETTLE_CLEAR: Vec3 = [0.0, 0.0, 0.15];
/// The largest fingertip move one IK step asks for: in free space, and near contact.
const FAST: f64 = 0.15;
const SLOW: f64 = 0.06;
const POSITION_GAIN: f64 = 2.0;
const ROTATION_GAIN: f64 = 1.0;
const DAMPING: f64 = 0.03;
/// Joints this close to a limit stop moving further into it.
const LIMIT_MARGIN: f64 = 0.03;
const POSTURE_GAIN: f64 = 0.1;
/// How far inside its limits the preferred posture keeps each joint.
const POSTURE_MARGIN: f64 = 0.3;
/// Control steps a waypoint may take before the plan moves on anyway.
const TIMEOUT: usize = 25;
const ARC_TIMEOUT: usize = 80;
/// A joint-space reach ends within this (rad) of its posture on every arm joint.
const REACH_TOLERANCE: f64 = 0.06;
/// And a reach onto a handle, within this.
const FINE_TOLERANCE: f64 = 0.03;
const FINE_POINTS: usize = 3;
/// The largest position-target lead a velocity action can give: 1 × 2 rad/s × 0.08 s.
const FULL_LEAD: f64 = ACTION_SCALE * CONTROL_DT;
/// How far the fingertip backs off along the gripper's axis after a subtask.
const RETREAT: f64 = 0.1;
const IK_ITERATIONS: usize = 100;
/// The largest joint change one IK iteration makes.
const IK_STEP: f64 = 0.2;
/// An IK solution further than this (m plus rad) from its pose is not used.
const IK_RESIDUAL: f64 = 0.01;
/// How far a knob's turn moves the last joint.
const KNOB_TURN: f64 = 1.1;
const OPEN: f64 = 0.04;
/// Steps the fingers close on a knob or a door handle before it is turned: 4 hold as well as 8
/// and leave the m-k-…-h contexts the time they need.
const GRIP_STEPS: usize = 4;
const CLOSED: f64 = 0.0;
/// The gripper pointing forward (+y) with the fingers closing along x (the initial pose).
const FORWARD: Mat3 = [0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0];
/// Pointing forward with the fingers closing vertically (for the kettle's horizontal handle).
const FORWARD_VERTICAL: Mat3 = [-1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0];

#[derive(Clone, Debug)]
struct Waypoint {
    pos: Vec3,
    rot: Mat3,
    grip: f64,
    tolerance: f64,
    rotation_tolerance: f64,
    /// Steps to stay once reached (or, when `counted`, steps in all: the gripper closing).
    hold: usize,
    counted: bool,
    max_step: f64,
}

impl Waypoint {
    fn new(pos: Vec3, rot: Mat3, grip: f64) -> Waypoint {
        Waypoint {
            pos,
            rot,
            grip,
            tolerance: 0.025,
            rotation_tolerance: 0.1,
            hold: 1,
            counted: false,
            max_step: SLOW,
        }
    }

    /// A free-space waypoint passed on the way.
    fn via(pos: Vec3, rot: Mat3, grip: f64, rotation_tolerance: f64) -> Waypoint {
        Waypoint {
            tolerance: 0.04,
            rotation_tolerance,
            max_step: FAST,
            ..Waypoint::new(pos, rot, grip)
        }
    }

    fn tolerance(self, tolerance: f64) -> Waypoint {
        Waypoint { tolerance, ..self }
    }

    /// Closing (or opening) the gripper in place for `steps` steps.
    fn grip_for(self, steps: usize) -> Waypoint {
        Waypoint {
            hold: steps,
            counted: true,
            ..self
        }
    }
}

#[derive(Clone, Debug)]
enum Step {
    To(Waypoint),
    /// Pull a grasped handle around a vertical hinge, leading the observed door angle.
    Arc {
        center: Vec3,
        grasp: Vec3,
        rot: Mat3,
        joint: usize,
        sign: f64,
        lead: f64,
        stop: f64,
        /// The gripper turns by this fraction of the door's angle (the handle is a round bar,
        /// which can turn between the fingers).
        turn: f64,
    },
    /// Turn a grasped knob with the last wrist joint until its angle passes `stop`.
    Twist {
        pos: Vec3,
        joint: usize,
        stop: f64,
    },
    /// A joint-space move to `q` (an IK solution found when planning), every joint arriving
    /// together at the servos' top speed: the fast way through free space.
    Reach {
        q: [f64; ARM],
        grip: f64,
        tolerance: f64,
    },
}

pub struct Demonstrator {
    ee_site: usize,
    ee_body: usize,
    /// Per subtask (`SUBTASKS` order), the site its plan aims at.
    sites: [usize; 7],
    joint_range: [[f64; 2]; ARM],
    /// The posture the null space pulls toward: the initial one, kept off the joint limits.
    posture: [f64; ARM],
    kp: [f64; ARM],
    task: Option<usize>,
    plan: Vec<Step>,
    index: usize,
    held: usize,
    age: usize,
}

impl Demonstrator {
    pub fn new(model: &MjModel) -> Result<Demonstrator> {
        let site = |name: &str| {
            model
                .name_to_id(MjtObjBase::mjOBJ_SITE, name)
                .with_context(|| format!("the kitchen model has no site {name:?}"))
        };
        let ee_site = site("end_effector")?;
        let sites = [
            site("knob2_site")?,
            site("knob4_site")?,
            site("light_site")?,
            site("slide_site")?,
            site("hinge_site2")?,
            site("microhandle_site")?,
            site("kettle_site")?,
        ];
        let raw = model.ffi();
        let mut joint_range = [[0.0; 2]; ARM];
        let mut kp = [0.0; ARM];
        // SAFETY: the arm's first 7 joints and actuators exist (nq/nu checked at load).
        let ee_body = unsafe {
            for j in 0..ARM {
                joint_range[j] = [*raw.jnt_range.add(2 * j), *raw.jnt_range.add(2 * j + 1)];
                kp[j] = *raw.actuator_gainprm.add(10 * j);
            }
            *raw.site_bodyid.add(ee_site) as usize
        };
        // The initial posture has the shoulder (joint 2) at its limit, where the arm cannot lift.
        let posture = std::array::from_fn(|j| {
            let [low, high] = joint_range[j];
            INIT_QPOS[j].clamp(low + POSTURE_MARGIN, high - POSTURE_MARGIN)
        });
        Ok(Demonstrator {
            ee_site,
            ee_body,
            sites,
            joint_range,
            posture,
            kp,
            task: None,
            plan: Vec::new(),
            index: 0,
            held: 0,
            age: 0,
        })
    }

    pub fn reset(&mut self) {
        self.task = None;
        self.plan.clear();
        self.index = 0;
    }

    /// The action for the observed state, whose kinematics `data` holds. It works through the
    /// context's first subtask not yet done, switching as soon as that one is.
    pub fn action(
        &mut self,
        data: &mut MjData<Box<MjModel>>,
        observed: &[f64; STATE_DIM],
        progress: &Progress,
        action_noise: f64,
        rng: &mut SplitMix64,
    ) -> Vec<f32> {
        let Some(next) = progress.next() else {
            return vec![0.0; ROBOT_DOF];
        };
        let finished = self.task.is_some() && self.index >= self.plan.len();
        let done_early = self.task.is_some_and(|t| progress.is_done(t));
        if self.task.is_none() || finished || done_early {
            let mut plan = match self.task {
                Some(task) => self.retreat(task, next, data, observed),
                None => vec![],
            };
            self.task = Some(next);
            plan.extend(self.plan_for(next, data, observed));
            self.plan = plan;
            self.index = 0;
            self.held = 0;
            self.age = 0;
        }
        let mut action = self.follow(data, observed);
        if action_noise > 0.0 {
            for a in &mut action {
                *a += action_noise * gaussian(rng);
            }
        }
        action.iter().map(|&a| a.clamp(-1.0, 1.0) as f32).collect()
    }

    fn advance(&mut self) {
        self.index += 1;
        self.held = 0;
        self.age = 0;
    }

    fn follow(
        &mut self,
        data: &mut MjData<Box<MjModel>>,
        observed: &[f64; STATE_DIM],
    ) -> [f64; ROBOT_DOF] {
        self.age += 1;
        let step = self.plan[self.index.min(self.plan.len() - 1)].clone();
        match step {
            Step::Reach { q, grip, tolerance } => {
                let delta: [f64; ARM] = std::array::from_fn(|j| q[j] - observed[j]);
                let far = delta.iter().fold(0.0f64, |m, d| m.max(d.abs()));
                if far < tolerance || self.age > TIMEOUT {
                    self.advance();
                }
                // The servos close about half of a target's lead per step, so the target leads
                // by twice the distance left, scaled down as a whole to keep every joint within
                // full speed (so the fingertip keeps to the planned direction).
                let lead = 2.0f64.min(FULL_LEAD / far.max(1e-9));
                let gravity = gravity_torques(data);
                let mut action = [0.0; ROBOT_DOF];
                for j in 0..ARM {
                    action[j] = joint_velocity(lead * delta[j] + gravity[j] / self.kp[j]);
                }
                self.grip(&mut action, observed, grip);
                action
            }
            Step::Arc {
                center,
                grasp,
                rot,
                joint,
                sign,
                lead,
                stop,
                turn,
            } => {
                let angle = observed[joint];
                if sign * (angle - stop) >= 0.0 || self.age > ARC_TIMEOUT {
                    self.advance();
                }
                let ahead = angle + sign * lead;
                let radius = sub(grasp, center);
                let pos = add(center, mat_vec(&rotation_z(ahead), radius));
                self.control(
                    data,
                    observed,
                    pos,
                    Some(mat_mul(&rotation_z(turn * ahead), &rot)),
                    CLOSED,
                    SLOW,
                )
            }
            Step::Twist { pos, joint, stop } => {
                if observed[joint] <= stop || self.age > TIMEOUT {
                    self.advance();
                }
                let mut action = self.control(data, observed, pos, None, CLOSED, SLOW);
                // The last joint turns the gripper about its own axis, which the knob shares.
                action[ARM - 1] = 1.0;
                action
            }
            Step::To(w) => {
                let (tip, rot) = self.tip(data);
                let near = norm(sub(w.pos, tip)) < w.tolerance
                    && norm(rotation_error(&rot, &w.rot)) < w.rotation_tolerance;
                if near || w.counted || self.age > TIMEOUT {
                    self.held += 1;
                    if self.held >= w.hold {
                        self.advance();
                    }
                }
                self.control(data, observed, w.pos, Some(w.rot), w.grip, w.max_step)
            }
        }
    }

    /// The fingertip point and the gripper's orientation, at the observed state.
    fn tip(&self, data: &MjData<Box<MjModel>>) -> (Vec3, Mat3) {
        let rot = data.site_xmat()[self.ee_site];
        let mut tip = add(
            data.site_xpos()[self.ee_site],
            mat_vec(&rot, [0.0, 0.0, TIP]),
        );
        if self.task == Some(HINGE_CABINET) {
            tip = add(tip, HINGE_TIP_SHIFT);
        }
        (tip, rot)
    }

    fn site(&self, data: &MjData<Box<MjModel>>, task: usize) -> Vec3 {
        data.site_xpos()[self.sites[task]]
    }

    /// One DLS step toward `pos` (and `rot`, unless free), with gravity compensation.
    fn control(
        &self,
        data: &mut MjData<Box<MjModel>>,
        observed: &[f64; STATE_DIM],
        pos: Vec3,
        rot: Option<Mat3>,
        grip: f64,
        max_step: f64,
    ) -> [f64; ROBOT_DOF] {
        let (tip, current) = self.tip(data);
        let mut e = scale(sub(pos, tip), POSITION_GAIN);
        let n = norm(e);
        if n > max_step {
            e = scale(e, max_step / n);
        }
        let mut jac = self.jacobian(data, tip);
        let mut error = [0.0; 6];
        error[..3].copy_from_slice(&e);
        if let Some(rot) = rot {
            let re = rotation_error(&current, &rot);
            for r in 0..3 {
                error[3 + r] = ROTATION_GAIN * re[r];
            }
        } else {
            // Position only; the last joint is the caller's.
            for row in &mut jac[3..] {
                *row = [0.0; ARM];
            }
            for row in &mut jac[..3] {
                row[ARM - 1] = 0.0;
            }
        }
        let q: Vec<f64> = observed[..ARM].to_vec();
        let mut free = [true; ARM];
        let mut dq = [0.0; ARM];
        for _ in 0..3 {
            let masked = mask(&jac, &free);
            dq = damped_solve(&masked, &error);
            let mut blocked = false;
            for j in 0..ARM {
                let [low, high] = self.joint_range[j];
                let stuck = (q[j] <= low + LIMIT_MARGIN && dq[j] < 0.0)
                    || (q[j] >= high - LIMIT_MARGIN && dq[j] > 0.0);
                if stuck && free[j] {
                    free[j] = false;
                    blocked = true;
                }
            }
            if !blocked {
                break;
            }
        }
        let masked = mask(&jac, &free);
        let posture: [f64; ARM] =
            std::array::from_fn(|j| if free[j] { self.posture[j] - q[j] } else { 0.0 });
        let null = null_space(&masked, &posture);
        let gravity = gravity_torques(data);
        let mut action = [0.0; ROBOT_DOF];
        for j in 0..ARM {
            action[j] = joint_velocity(dq[j] + POSTURE_GAIN * null[j] + gravity[j] / self.kp[j]);
        }
        self.grip(&mut action, observed, grip);
        action
    }

    /// The finger actions toward an opening (closing fully at 0).
    fn grip(&self, action: &mut [f64; ROBOT_DOF], observed: &[f64; STATE_DIM], grip: f64) {
        for f in ARM..ROBOT_DOF {
            action[f] = if grip > 0.0 {
                joint_velocity(grip - observed[f])
            } else {
                -1.0
            };
        }
    }

    /// Backing off what `task` touched: a grasp opens first, then the fingertip moves back
    /// along the gripper's axis. The kettle counts as moved mid-carry, and is set down there; on
    /// the way to the knobs or the switch the hand then rises clear of its handle.
    fn retreat(
        &self,
        task: usize,
        next: usize,
        data: &MjData<Box<MjModel>>,
        observed: &[f64; STATE_DIM],
    ) -> Vec<Step> {
        let (mut tip, rot) = self.tip(data);
        let axis = gripper_axis(&rot);
        let mut plan = vec![];
        if task == KETTLE {
            // Done mid-carry: set it down where it is (by its height above where it rests),
            // then let go and back off from there.
            let height = (observed[KETTLE_Z] - INIT_QPOS[KETTLE_Z]).clamp(0.0, KETTLE_LIFT[2]);
            tip = sub(tip, [0.0, 0.0, height]);
            plan.push(Step::To(Waypoint::new(tip, rot, CLOSED).tolerance(0.02)));
        }
        if matches!(
            task,
            BOTTOM_BURNER | TOP_BURNER | HINGE_CABINET | MICROWAVE | KETTLE
        ) {
            plan.push(Step::To(Waypoint::new(tip, rot, OPEN).grip_for(3)));
        }
        let back = sub(tip, scale(axis, RETREAT));
        plan.push(Step::To(Waypoint::via(back, rot, OPEN, 0.5)));
        if task == KETTLE && matches!(next, BOTTOM_BURNER | TOP_BURNER | LIGHT_SWITCH) {
            // Up and clear of the kettle's handle before the arm swings on to the panel above.
            plan.push(Step::To(Waypoint::via(
                add(back, KETTLE_CLEAR),
                rot,
                OPEN,
                0.5,
            )));
        }
        plan
    }

    /// The arm posture that puts the fingertip at `pos` turned to `rot`, and how far from it
    /// that leaves the fingertip: damped least squares from `seed`, the null space pulling
    /// toward the preferred posture. The data's kinematics are back at its qpos afterwards.
    fn solve(
        &self,
        data: &mut MjData<Box<MjModel>>,
        pos: Vec3,
        rot: Mat3,
        seed: [f64; ARM],
    ) -> ([f64; ARM], f64) {
        let start: Vec<f64> = data.qpos()[..ARM].to_vec();
        let mut q = seed;
        for iteration in 0..IK_ITERATIONS {
            data.qpos_mut()[..ARM].copy_from_slice(&q);
            forward_kinematics(data);
            let (tip, current) = self.tip(data);
            let jac = self.jacobian(data, tip);
            let mut error = [0.0; 6];
            error[..3].copy_from_slice(&sub(pos, tip));
            error[3..].copy_from_slice(&rotation_error(&current, &rot));
            let dq = damped_solve(&jac, &error);
            // The posture pull leaks into the task through the damping: the last half is without.
            let pull = if 2 * iteration < IK_ITERATIONS {
                POSTURE_GAIN
            } else {
                0.0
            };
            let posture: [f64; ARM] = std::array::from_fn(|j| self.posture[j] - q[j]);
            let null = null_space(&jac, &posture);
            for j in 0..ARM {
                let change = (dq[j] + pull * null[j]).clamp(-IK_STEP, IK_STEP);
                let [low, high] = self.joint_range[j];
                q[j] = (q[j] + change).clamp(low + LIMIT_MARGIN, high - LIMIT_MARGIN);
            }
        }
        data.qpos_mut()[..ARM].copy_from_slice(&q);
        forward_kinematics(data);
        let (tip, current) = self.tip(data);
        let residual = norm(sub(pos, tip)) + norm(rotation_error(&current, &rot));
        data.qpos_mut()[..ARM].copy_from_slice(&start);
        forward_kinematics(data);
        (q, residual)
    }

    fn jacobian(&self, data: &MjData<Box<MjModel>>, point: Vec3) -> [[f64; ARM]; 6] {
        let nv = data.model().ffi().nv as usize;
        let mut jacp = vec![0.0; 3 * nv];
        let mut jacr = vec![0.0; 3 * nv];
        // SAFETY: 3 × nv buffers, a valid body id; the data's kinematics are current.
        unsafe {
            mj_jac(
                data.model().ffi() as *const mjModel,
                data.ffi() as *const mjData,
                jacp.as_mut_ptr(),
                jacr.as_mut_ptr(),
                &point,
                self.ee_body as i32,
            );
        }
        // Translation rows, then rotation rows.
        std::array::from_fn(|r| {
            let m = if r < 3 { &jacp } else { &jacr };
            std::array::from_fn(|c| m[(r % 3) * nv + c])
        })
    }

    /// A reach to a via point in front of the handle, then the handle itself; and the gripper
    /// orientation the rest of the plan keeps (see `orient`).
    fn approach(
        &self,
        data: &mut MjData<Box<MjModel>>,
        via: Vec3,
        at: Vec3,
        rot: Mat3,
        grip: f64,
    ) -> (Vec<Step>, Mat3) {
        let (q, rot) = self.orient(data, via, rot);
        let mut plan = vec![Step::Reach {
            q,
            grip,
            tolerance: REACH_TOLERANCE,
        }];
        // The last stretch in joint space too (near full reach the Jacobian steps drift), through
        // points on the line so the fingertip keeps to it.
        let mut seed = q;
        for i in 1..=FINE_POINTS {
            let point = add(via, scale(sub(at, via), i as f64 / FINE_POINTS as f64));
            let (fine, residual) = self.solve(data, point, rot, seed);
            if residual > IK_RESIDUAL {
                break;
            }
            let last = i == FINE_POINTS;
            plan.push(Step::Reach {
                q: fine,
                grip,
                tolerance: if last {
                    FINE_TOLERANCE
                } else {
                    REACH_TOLERANCE
                },
            });
            seed = fine;
        }
        plan.push(Step::To(Waypoint::new(at, rot, grip)));
        (plan, rot)
    }

    /// The posture that reaches `pos` turned to `rot`, or to `rot` half a turn about the
    /// gripper's axis (every grip here is symmetric under it), whichever is the shorter joint
    /// move from the observed posture; and that orientation. A knob's turn needs its headroom on
    /// the last joint.
    fn orient(&self, data: &mut MjData<Box<MjModel>>, pos: Vec3, rot: Mat3) -> ([f64; ARM], Mat3) {
        let observed: Vec<f64> = data.qpos()[..ARM].to_vec();
        let flipped = [
            -rot[0], -rot[1], rot[2], -rot[3], -rot[4], rot[5], -rot[6], -rot[7], rot[8],
        ];
        let headroom = if matches!(self.task, Some(BOTTOM_BURNER | TOP_BURNER)) {
            KNOB_TURN
        } else {
            0.0
        };
        let cost = |(q, residual): &([f64; ARM], f64)| {
            let travel = (0..ARM).fold(0.0f64, |m, j| m.max((q[j] - observed[j]).abs()));
            let cramped = q[ARM - 1] + headroom > self.joint_range[ARM - 1][1] - LIMIT_MARGIN;
            travel
                + if *residual > IK_RESIDUAL || cramped {
                    100.0
                } else {
                    0.0
                }
        };
        let candidates = [
            (self.solve(data, pos, rot, self.posture), rot),
            (self.solve(data, pos, flipped, self.posture), flipped),
        ];
        let best = if cost(&candidates[1].0) < cost(&candidates[0].0) {
            1
        } else {
            0
        };
        let ((q, _), rot) = candidates[best];
        (q, rot)
    }

    /// A subtask's plan, from where its handle is in the observed state.
    fn plan_for(
        &self,
        task: usize,
        data: &mut MjData<Box<MjModel>>,
        observed: &[f64; STATE_DIM],
    ) -> Vec<Step> {
        let at = self.site(data, task);
        let to = |w: Waypoint| Step::To(w);
        match task {
            BOTTOM_BURNER | TOP_BURNER => {
                let joint = if task == BOTTOM_BURNER { 11 } else { 15 };
                let (mut plan, rot) =
                    self.approach(data, add(at, [0.0, -0.1, 0.0]), at, FORWARD, OPEN);
                plan.push(to(Waypoint::new(at, rot, CLOSED).grip_for(GRIP_STEPS)));
                plan.push(Step::Twist {
                    pos: at,
                    joint,
                    stop: -0.9,
                });
                plan
            }
            LIGHT_SWITCH => {
                let start = add(at, [0.06, 0.0, 0.0]);
                let (mut plan, rot) =
                    self.approach(data, add(start, [0.0, -0.1, 0.0]), start, FORWARD, CLOSED);
                plan.push(to(Waypoint::new(
                    add(start, [-0.12, 0.0, 0.0]),
                    rot,
                    CLOSED,
                )
                .tolerance(0.02)));
                plan
            }
            SLIDE_CABINET => {
                // Fingers closing vertically, the hand's narrow side leading, straight in from
                // 30 cm out: an open hinge door stands just left of the handle.
                let start = add(at, [-0.045, 0.0, 0.0]);
                let (mut plan, rot) = self.approach(
                    data,
                    add(start, [0.0, -0.3, 0.0]),
                    start,
                    FORWARD_VERTICAL,
                    CLOSED,
                );
                plan.push(to(
                    Waypoint::new(add(start, [0.3, 0.0, 0.0]), rot, CLOSED).tolerance(0.03)
                ));
                plan
            }
            HINGE_CABINET | MICROWAVE => {
                let (center, yaw, joint, sign, lead, stop, turn) = if task == HINGE_CABINET {
                    ([-0.224, 0.71, 2.6], 0.0, 21, 1.0, 0.25, 1.6, HINGE_TURN)
                } else {
                    ([-1.128, 0.455, 1.792], 0.3, 22, -1.0, 0.2, -1.0, 1.0)
                };
                let facing = rotation_z(yaw);
                // Deep enough that the handle sits between the finger pads, not at their tips.
                let grasp = add(at, mat_vec(&facing, [0.0, 0.03, 0.0]));
                let (mut plan, rot) = self.approach(
                    data,
                    add(at, mat_vec(&facing, [0.0, -0.12, 0.0])),
                    grasp,
                    mat_mul(&facing, &FORWARD),
                    OPEN,
                );
                plan.push(to(Waypoint::new(grasp, rot, CLOSED).grip_for(GRIP_STEPS)));
                plan.push(Step::Arc {
                    center,
                    grasp,
                    rot,
                    joint,
                    sign,
                    lead,
                    stop,
                    turn,
                });
                plan
            }
            _ => {
                // The kettle: grasp the handle with the fingers closing vertically, lift, carry
                // to the top-left burner, set down, let go and back away.
                let handle_offset = sub(at, [observed[23], observed[24], observed[25]]);
                let goal = add([-0.23, 0.75, 1.62], handle_offset);
                let lift = KETTLE_LIFT;
                // Pointing down a little: level, the handle is out of reach (the shoulder, joint
                // 2, at its limit) and the last stretch in went Cartesian, pushing the kettle.
                let grasp = mat_mul(&rotation_x(-KETTLE_TILT), &FORWARD_VERTICAL);
                let back = scale(gripper_axis(&grasp), 0.12);
                let (mut plan, rot) = self.approach(data, sub(at, back), at, grasp, OPEN);
                plan.extend([
                    to(Waypoint::new(at, rot, OPEN).tolerance(0.012)),
                    to(Waypoint::new(at, rot, CLOSED).grip_for(10)),
                    to(Waypoint::new(add(at, lift), rot, CLOSED).tolerance(0.03)),
                ]);
                let carry = sub(goal, at);
                for i in 1..=6 {
                    let pos = add(add(at, lift), scale(carry, i as f64 / 6.0));
                    plan.push(to(Waypoint::new(pos, rot, CLOSED).tolerance(0.05)));
                }
                let down = add(goal, [0.0, 0.0, 0.01]);
                plan.push(to(Waypoint {
                    hold: 2,
                    ..Waypoint::new(down, rot, CLOSED).tolerance(0.02)
                }));
                plan.push(to(Waypoint {
                    hold: 4,
                    rotation_tolerance: 0.5,
                    ..Waypoint::new(down, rot, OPEN).tolerance(0.05)
                }));
                plan.push(to(Waypoint::via(
                    add(down, [0.0, -0.12, 0.05]),
                    rot,
                    OPEN,
                    0.5,
                )));
                plan
            }
        }
    }
}

const BOTTOM_BURNER: usize = 0;
const TOP_BURNER: usize = 1;
const LIGHT_SWITCH: usize = 2;
const SLIDE_CABINET: usize = 3;
const HINGE_CABINET: usize = 4;
const MICROWAVE: usize = 5;
const KETTLE: usize = 6;

/// D4RL's velocity action for a joint displacement: clip(Δq / 0.08 / 2, −1, 1).
fn joint_velocity(delta: f64) -> f64 {
    (delta / CONTROL_DT / ACTION_SCALE).clamp(-1.0, 1.0)
}

/// The gravity torques at the observed state (zero velocity), which the servos must offset.
fn gravity_torques(data: &mut MjData<Box<MjModel>>) -> [f64; ARM] {
    let nv = data.model().ffi().nv as usize;
    let velocity = data.qvel().to_vec();
    data.qvel_mut().fill(0.0);
    let mut bias = vec![0.0; nv];
    let m = data.model().ffi() as *const mjModel;
    // SAFETY: model and data belong together; `bias` has nv entries.
    unsafe {
        let d = data.ffi_mut();
        mj_comVel(m, d);
        mj_rne(m, d, 0, bias.as_mut_ptr());
    }
    data.qvel_mut().copy_from_slice(&velocity);
    std::array::from_fn(|j| bias[j])
}

fn mask(jac: &[[f64; ARM]; 6], free: &[bool; ARM]) -> [[f64; ARM]; 6] {
    let mut out = *jac;
    for row in &mut out {
        for (v, &f) in row.iter_mut().zip(free) {
            if !f {
                *v = 0.0;
            }
        }
    }
    out
}

/// dq = Jᵀ (J Jᵀ + λ² I)⁻¹ e.
fn damped_solve(jac: &[[f64; ARM]; 6], error: &[f64; 6]) -> [f64; ARM] {
    let w = solve_gram(jac, error);
    std::array::from_fn(|c| (0..6).map(|r| jac[r][c] * w[r]).sum())
}

/// (I − J⁺J) z with the damped pseudo-inverse J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹.
fn null_space(jac: &[[f64; ARM]; 6], z: &[f64; ARM]) -> [f64; ARM] {
    let jz: [f64; 6] = std::array::from_fn(|r| (0..ARM).map(|c| jac[r][c] * z[c]).sum());
    let back = damped_solve(jac, &jz);
    std::array::from_fn(|c| z[c] - back[c])
}

/// Solves (J Jᵀ + λ² I) w = b by Gaussian elimination (the matrix is symmetric positive definite).
fn solve_gram(jac: &[[f64; ARM]; 6], b: &[f64; 6]) -> [f64; 6] {
    let mut a = [[0.0; 7]; 6];
    for r in 0..6 {
        for c in 0..6 {
            a[r][c] = (0..ARM).map(|k| jac[r][k] * jac[c][k]).sum::<f64>();
        }
        a[r][r] += DAMPING * DAMPING;
        a[r][6] = b[r];
    }
    for p in 0..6 {
        let pivot = a[p];
        for row in a.iter_mut().skip(p + 1) {
            let f = row[p] / pivot[p];
            for (v, &above) in row.iter_mut().zip(&pivot).skip(p) {
                *v -= f * above;
            }
        }
    }
    let mut w = [0.0; 6];
    for r in (0..6).rev() {
        let s: f64 = (r + 1..6).map(|c| a[r][c] * w[c]).sum();
        w[r] = (a[r][6] - s) / a[r][r];
    }
    w
}

/// ½ Σ_j R_j × Rd_j over the columns: the axis-angle error to first order.
fn rotation_error(rot: &Mat3, target: &Mat3) -> Vec3 {
    let mut e = [0.0; 3];
    for j in 0..3 {
        let a = [rot[j], rot[3 + j], rot[6 + j]];
        let b = [target[j], target[3 + j], target[6 + j]];
        let c = cross(a, b);
        for k in 0..3 {
            e[k] += 0.5 * c[k];
        }
    }
    e
}

/// The direction the gripper points (its z axis) in orientation `rot`.
fn gripper_axis(rot: &Mat3) -> Vec3 {
    [rot[2], rot[5], rot[8]]
}

fn rotation_x(angle: f64) -> Mat3 {
    let (s, c) = angle.sin_cos();
    [1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c]
}

fn rotation_z(angle: f64) -> Mat3 {
    let (s, c) = angle.sin_cos();
    [c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0]
}

fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    std::array::from_fn(|i| (0..3).map(|k| a[3 * (i / 3) + k] * b[3 * k + i % 3]).sum())
}

fn mat_vec(a: &Mat3, v: Vec3) -> Vec3 {
    std::array::from_fn(|r| (0..3).map(|c| a[3 * r + c] * v[c]).sum())
}

fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn add(a: Vec3, b: Vec3) -> Vec3 {
    std::array::from_fn(|i| a[i] + b[i])
}

fn sub(a: Vec3, b: Vec3) -> Vec3 {
    std::array::from_fn(|i| a[i] - b[i])
}

fn scale(a: Vec3, s: f64) -> Vec3 {
    a.map(|x| x * s)
}

fn norm(a: Vec3) -> f64 {
    a.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// A standard normal draw (Box–Muller).
fn gaussian(rng: &mut SplitMix64) -> f64 {
    let u = rng.uniform_f64().max(f64::MIN_POSITIVE);
    let v = rng.uniform_f64();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_forward_frames_are_rotations() {
        for rot in [
            FORWARD,
            FORWARD_VERTICAL,
            mat_mul(&rotation_z(0.3), &FORWARD),
        ] {
            let product = mat_mul(
                &rot,
                &[
                    rot[0], rot[3], rot[6], rot[1], rot[4], rot[7], rot[2], rot[5], rot[8],
                ],
            );
            for (i, v) in product.iter().enumerate() {
                let identity = if i % 4 == 0 { 1.0 } else { 0.0 };
                assert!((v - identity).abs() < 1e-12, "{rot:?}");
            }
            assert!(norm(rotation_error(&rot, &rot)) < 1e-12);
        }
    }

    #[test]
    fn damped_least_squares_solves_a_well_posed_system() {
        let mut jac = [[0.0; ARM]; 6];
        for (r, row) in jac.iter_mut().enumerate() {
            row[r] = 1.0;
        }
        let dq = damped_solve(&jac, &[0.1, -0.2, 0.3, 0.0, 0.0, 0.05]);
        let scale = 1.0 / (1.0 + DAMPING * DAMPING);
        for (j, want) in [0.1, -0.2, 0.3, 0.0, 0.0, 0.05, 0.0].iter().enumerate() {
            assert!((dq[j] - want * scale).abs() < 1e-12);
        }
        // The seventh joint is free in this Jacobian: the null space is exactly it.
        let null = null_space(&jac, &[1.0; ARM]);
        assert!((null[6] - 1.0).abs() < 1e-12 && null[0].abs() < 1e-3);
    }
}
