//! The four door tasks (docs/reference.md §1.2's door split): `door-open` and `door-close` swing the
//! door of `sawyer_door_pull.xml` by its handle; `door-lock` and `door-unlock` turn the lock of
//! `sawyer_door_lock.xml`. Each follows its metaworld 3.1.1 env and scripted policy.

use super::rotation::matrix_to_quat;
use super::sawyer::{distance, Sawyer, FRAME_SKIP};
use super::task::{
    act, add, any_layout, f32_xyz, object, xyz, Obs, Task, TaskSpec, HAND_HIGH, HAND_LOW,
};
use anyhow::Result;

const DOOR_LAYOUT_LOW: &[f64] = &[0.0, 0.85, 0.15];
const DOOR_LAYOUT_HIGH: &[f64] = &[0.1, 0.95, 0.15];
const LOCK_LAYOUT_LOW: &[f64] = &[-0.1, 0.8, 0.15];
const LOCK_LAYOUT_HIGH: &[f64] = &[0.1, 0.85, 0.15];
/// metaworld's literal 1.5708 (not π/2): the closed door's hinge angle and the unlocked dial's.
#[allow(clippy::approx_constant)]
const QUARTER_TURN: f64 = 1.5708;
/// metaworld declares some initial hand positions as float32; keep their rounding.
const F32_HAND_INIT: [f64; 3] = f32_xyz(0.0, 0.6, 0.2);

pub const OPEN: TaskSpec = TaskSpec {
    name: "door-open",
    model: "sawyer_xyz/sawyer_door_pull.xml",
    hand_low: HAND_LOW,
    hand_high: HAND_HIGH,
    hand_init: [0.0, 0.6, 0.2],
    layout_low: DOOR_LAYOUT_LOW,
    layout_high: DOOR_LAYOUT_HIGH,
    goal_low: [-0.3, 0.4, 0.1499],
    goal_high: [-0.2, 0.5, 0.1501],
    accept: any_layout,
};

pub const CLOSE: TaskSpec = TaskSpec {
    name: "door-close",
    model: "sawyer_xyz/sawyer_door_pull.xml",
    hand_low: HAND_LOW,
    hand_high: HAND_HIGH,
    hand_init: f32_xyz(-0.5, 0.6, 0.2),
    layout_low: DOOR_LAYOUT_LOW,
    layout_high: DOOR_LAYOUT_HIGH,
    goal_low: [0.2, 0.65, 0.1499],
    goal_high: [0.3, 0.75, 0.1501],
    accept: any_layout,
};

pub const LOCK: TaskSpec = TaskSpec {
    name: "door-lock",
    model: "sawyer_xyz/sawyer_door_lock.xml",
    hand_low: [-0.5, 0.40, -0.15],
    hand_high: HAND_HIGH,
    hand_init: F32_HAND_INIT,
    layout_low: LOCK_LAYOUT_LOW,
    layout_high: LOCK_LAYOUT_HIGH,
    goal_low: [-0.5, 0.40, -0.15],
    goal_high: [0.5, 1.0, 0.5],
    accept: any_layout,
};

pub const UNLOCK: TaskSpec = TaskSpec {
    name: "door-unlock",
    model: "sawyer_xyz/sawyer_door_lock.xml",
    hand_low: [-0.5, 0.40, -0.15],
    hand_high: HAND_HIGH,
    hand_init: F32_HAND_INIT,
    layout_low: LOCK_LAYOUT_LOW,
    layout_high: LOCK_LAYOUT_HIGH,
    goal_low: [0.0, 0.64, 0.21],
    goal_high: [0.2, 0.7, 0.2111],
    accept: any_layout,
};

/// `door-open` and `door-close`: the hinged door, observed through its handle geom.
pub struct Hinge {
    spec: &'static TaskSpec,
    door_body: usize,
    handle: usize,
    goal_site: usize,
    hinge_qpos: usize,
    hinge_qvel: usize,
}

impl Hinge {
    pub fn new(sawyer: &Sawyer, spec: &'static TaskSpec) -> Result<Hinge> {
        let (hinge_qpos, hinge_qvel) = sawyer.joint("doorjoint")?;
        Ok(Hinge {
            spec,
            door_body: sawyer.body("door")?,
            handle: sawyer.geom("handle")?,
            goal_site: sawyer.site("goal")?,
            hinge_qpos,
            hinge_qvel,
        })
    }

    fn opens(&self) -> bool {
        self.spec.name == OPEN.name
    }
}

impl Task for Hinge {
    fn spec(&self) -> &'static TaskSpec {
        self.spec
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        let (offset, angle) = if self.opens() {
            ([-0.3, -0.45, 0.0], 0.0)
        } else {
            ([0.2, -0.2, 0.0], -QUARTER_TURN)
        };
        let target = add(layout, offset);
        sawyer.set_body_pos(self.door_body, layout);
        sawyer.set_site_pos(self.goal_site, &target);
        sawyer.set_joint(self.hinge_qpos, &[angle], self.hinge_qvel, 1);
        Ok(target)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        object(
            sawyer.geom_pos(self.handle),
            matrix_to_quat(&sawyer.geom_mat(self.handle)),
        )
    }

    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        if self.opens() {
            (obs[4] - target[0]).abs() <= 0.08
        } else {
            distance(&obs[4..7], target) <= 0.08
        }
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let desired = if self.opens() {
            // SawyerDoorOpenV3Policy
            let door = add(&obs[4..7], [-0.05, 0.0, 0.0]);
            if distance(&hand[..2], &door[..2]) > 0.12 {
                add(&door, [0.06, 0.02, 0.2])
            } else if (hand[2] - door[2]).abs() > 0.04 {
                add(&door, [0.06, 0.02, 0.0])
            } else {
                door
            }
        } else {
            // SawyerDoorCloseV3Policy
            let door = add(&obs[4..7], [0.05, 0.12, 0.1]);
            if hand[0] > door[0] {
                if hand[2] < door[2] + 0.2 {
                    [hand[0], hand[1], door[2] + 0.25]
                } else {
                    [door[0] - 0.02, door[1], hand[2]]
                }
            } else if (hand[2] - door[2]).abs() > 0.04 {
                add(&door, [-0.02, 0.0, 0.0])
            } else {
                xyz(&obs[36..39])
            }
        };
        act(hand, desired, 25.0, 1.0)
    }
}

/// `door-lock` and `door-unlock`: the lock dial, observed at its start site.
pub struct Lock {
    spec: &'static TaskSpec,
    door_body: usize,
    door_link: usize,
    lock_link: usize,
    start_site: usize,
    lock_qpos: usize,
    lock_qvel: usize,
}

impl Lock {
    pub fn new(sawyer: &Sawyer, spec: &'static TaskSpec) -> Result<Lock> {
        let locks = spec.name == LOCK.name;
        let site = if locks {
            "lockStartLock"
        } else {
            "lockStartUnlock"
        };
        Ok(Lock {
            spec,
            door_body: sawyer.body("door")?,
            door_link: sawyer.body("door_link")?,
            lock_link: sawyer.body("lock_link")?,
            start_site: sawyer.site(site)?,
            // metaworld's `_set_obj_xyz` for the lock writes qpos[9] and qvel[9].
            lock_qpos: 9,
            lock_qvel: 9,
        })
    }

    fn locks(&self) -> bool {
        self.spec.name == LOCK.name
    }
}

impl Task for Lock {
    fn spec(&self) -> &'static TaskSpec {
        self.spec
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        sawyer.set_body_pos(self.door_body, layout);
        if self.locks() {
            // metaworld lets the lock settle for one control step's physics, without a forward
            // pass after it, so positions are read as of the last substep's start.
            sawyer.step_physics(FRAME_SKIP);
            Ok(add(&sawyer.body_pos(self.lock_link), [0.0, -0.04, -0.1]))
        } else {
            sawyer.set_joint(self.lock_qpos, &[QUARTER_TURN], self.lock_qvel, 1);
            Ok(add(&sawyer.body_pos(self.lock_link), [0.1, -0.04, 0.0]))
        }
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        let mut out = sawyer.site_pos(self.start_site).to_vec();
        // `data.body("door_link").xquat`: MuJoCo's own (w, x, y, z) order, unlike the others.
        out.extend(sawyer.body_quat(self.door_link));
        out
    }

    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        if self.locks() {
            (target[2] - obs[6]).abs() <= 0.02
        } else {
            (target[0] - obs[4]).abs() <= 0.02
        }
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let (desired, grab) = if self.locks() {
            // SawyerDoorLockV3Policy
            let lock = add(&obs[4..7], [-0.02, -0.02, 0.0]);
            let desired = if distance(&hand[..2], &lock[..2]) > 0.02 {
                if hand[2] < 0.25 {
                    add(hand, [0.0, -0.1, 0.1])
                } else {
                    add(&lock, [0.0, 0.0, 0.3])
                }
            } else if (hand[2] - lock[2]).abs() > 0.02 {
                lock
            } else {
                add(&lock, [-0.1, 0.0, -0.1])
            };
            (desired, -1.0)
        } else {
            // SawyerDoorUnlockV3Policy
            let lock = add(&obs[4..7], [-0.04, -0.02, -0.03]);
            let desired = if distance(&hand[..2], &lock[..2]) > 0.02 {
                if hand[2] > 0.15 {
                    add(hand, [0.0, -0.1, -0.1])
                } else {
                    lock
                }
            } else {
                add(&lock, [0.1, 0.0, 0.01])
            };
            (desired, 1.0)
        };
        act(hand, desired, 25.0, grab)
    }
}
