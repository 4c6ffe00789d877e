//! The cube on the table: `sweep` sweeps it off the table's edge and `sweep-into` sweeps it into
//! the hole (metaworld 3.1.1's `SawyerSweepEnvV3`, `SawyerSweepIntoGoalEnvV3` and their scripted
//! policies).

use super::rotation::matrix_to_quat;
use super::sawyer::{distance, Sawyer};
use super::task::{act, add, within, xyz, Obs, Task, TaskSpec, HAND_HIGH, HAND_LOW};
use anyhow::Result;

/// Where metaworld's `goal` puts each task's target (sweep takes its y from the cube).
const SWEEP_GOAL: [f64; 3] = [0.5, 0.65, 0.01];
const HOLE: [f64; 3] = [0.0, 0.84, 0.02];

pub const SWEEP: TaskSpec = TaskSpec {
    name: "sweep",
    model: "sawyer_xyz/sawyer_sweep_v3.xml",
    hand_low: HAND_LOW,
    hand_high: HAND_HIGH,
    hand_init: [0.0, 0.6, 0.2],
    layout_low: &[-0.1, 0.6, 0.02],
    layout_high: &[0.1, 0.7, 0.02],
    goal_low: [0.49, 0.6, 0.0],
    goal_high: [0.51, 0.7, 0.02],
    accept: super::task::any_layout,
};
/// Cube xyz then a goal that reset ignores: the target is the hole.
pub const SWEEP_INTO: TaskSpec = TaskSpec {
    name: "sweep-into",
    model: "sawyer_xyz/sawyer_table_with_hole.xml",
    hand_low: HAND_LOW,
    hand_high: HAND_HIGH,
    hand_init: [0.0, 0.6, 0.2],
    layout_low: &[-0.1, 0.6, 0.02, -0.001, 0.8399, 0.0199],
    layout_high: &[0.1, 0.7, 0.02, 0.001, 0.8401, 0.0201],
    goal_low: [-0.001, 0.8399, 0.0199],
    goal_high: [0.001, 0.8401, 0.0201],
    accept: cube_away_from_hole,
};
/// sweep's cube height: `obj_init_pos`'s 0.02, whatever the layout says.
const SWEEP_CUBE_Z: f64 = 0.02;

/// `reset_model` redraws until the cube is at least 15 cm (in xy) from the hole.
fn cube_away_from_hole(layout: &[f64]) -> bool {
    distance(&layout[..2], &HOLE[..2]) >= 0.15
}

pub struct Sweep {
    spec: &'static TaskSpec,
    cube: usize,
    geom: usize,
    goal_site: usize,
}

impl Sweep {
    pub fn new(sawyer: &Sawyer, spec: &'static TaskSpec) -> Result<Sweep> {
        Ok(Sweep {
            spec,
            cube: sawyer.body("obj")?,
            geom: sawyer.geom("objGeom")?,
            goal_site: sawyer.site("goal")?,
        })
    }

    fn sweeps_into_hole(&self) -> bool {
        self.spec.name == SWEEP_INTO.name
    }
}

impl Task for Sweep {
    fn spec(&self) -> &'static TaskSpec {
        self.spec
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        let (z, target) = if self.sweeps_into_hole() {
            // The cube keeps the height the hand reset left it at.
            (sawyer.body_pos(self.cube)[2], HOLE)
        } else {
            (SWEEP_CUBE_Z, [SWEEP_GOAL[0], layout[1], SWEEP_GOAL[2]])
        };
        sawyer.set_object_xyz(&[layout[0], layout[1], z]);
        sawyer.set_site_pos(self.goal_site, &target);
        Ok(target)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        let mut out = sawyer.body_pos(self.cube).to_vec();
        if self.sweeps_into_hole() {
            out.extend(matrix_to_quat(&sawyer.geom_mat(self.geom)));
        } else {
            out.extend(sawyer.body_quat(self.cube));
        }
        out
    }

    /// Within 5 cm of the target (sweep-into: in xy, at the cube's own height).
    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        if self.sweeps_into_hole() {
            distance(&obs[4..6], &target[..2]) <= 0.05
        } else {
            distance(&obs[4..7], target) <= 0.05
        }
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let raw = &obs[4..7];
        let goal = xyz(&obs[36..39]);
        let far = !within(hand, raw, 0.04, 0.15);
        let (to, grab) = if self.sweeps_into_hole() {
            // SawyerSweepIntoV3Policy
            let cube = add(raw, [-0.005, 0.0, 0.01]);
            let to = if distance(&hand[..2], &cube[..2]) > 0.04 {
                add(&cube, [0.0, 0.0, 0.3])
            } else if (hand[2] - cube[2]).abs() > 0.04 {
                cube
            } else {
                goal
            };
            (to, if far { -1.0 } else { 0.7 })
        } else {
            // SawyerSweepV3Policy
            let cube = add(raw, [0.0, 0.0, 0.015]);
            let to = if hand[0] < 0.2 && distance(&hand[..2], &cube[..2]) > 0.04 {
                add(&cube, [0.0, 0.0, 0.3])
            } else if hand[0] < 0.2 && (hand[2] - cube[2]).abs() > 0.04 {
                cube
            } else {
                add(&goal, [0.0, 0.0, 0.1])
            };
            (to, if !far && raw[0] < 0.4 { 0.7 } else { -1.0 })
        };
        act(hand, to, 25.0, grab)
    }
}
