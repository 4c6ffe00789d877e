//! The peg and its box from the side: `peg-insert-side` pushes the peg into the box's hole and
//! `peg-unplug-side` pulls it out (metaworld 3.1.1's `SawyerPegInsertionSideEnvV3`,
//! `SawyerPegUnplugSideEnvV3` and their scripted policies).

use super::rotation::matrix_to_quat;
use super::sawyer::{distance, Sawyer};
use super::task::{
    act, add, any_layout, any_layout_apart, xyz, Obs, Task, TaskSpec, HAND_HIGH, HAND_LOW,
};
use anyhow::Result;

pub const INSERT: TaskSpec = TaskSpec {
    name: "peg-insert-side",
    model: "sawyer_xyz/sawyer_peg_insertion_side.xml",
    hand_low: HAND_LOW,
    hand_high: HAND_HIGH,
    hand_init: [0.0, 0.6, 0.2],
    // Peg xyz then box xyz.
    layout_low: &[0.0, 0.5, 0.02, -0.35, 0.4, -0.001],
    layout_high: &[0.2, 0.7, 0.02, -0.25, 0.7, 0.001],
    goal_low: [-0.35 + 0.03, 0.4, -0.001 + 0.13],
    goal_high: [-0.25 + 0.03, 0.7, 0.001 + 0.13],
    accept: box_away_from_peg,
};
/// The box's xyz; the plugged peg sits in its side.
pub const UNPLUG: TaskSpec = TaskSpec {
    name: "peg-unplug-side",
    model: "sawyer_xyz/sawyer_peg_unplug_side.xml",
    hand_low: HAND_LOW,
    hand_high: HAND_HIGH,
    hand_init: [0.0, 0.6, 0.2],
    layout_low: &[-0.25, 0.6, -0.001],
    layout_high: &[-0.15, 0.8, 0.001],
    goal_low: [-0.25 + 0.194, 0.6, -0.001 + 0.131],
    goal_high: [-0.15 + 0.194, 0.8, 0.001 + 0.131],
    accept: any_layout,
};

/// `reset_model` redraws until the box is at least 10 cm (in xy) from the peg.
fn box_away_from_peg(layout: &[f64]) -> bool {
    any_layout_apart(layout, 0.1)
}

pub struct PegSide {
    spec: &'static TaskSpec,
    box_body: usize,
    /// The site observed as the peg: where it is grasped (insert) or its end (unplug).
    peg_site: usize,
    /// The peg's head, whose distance to the target decides insertion.
    head: usize,
    plug: usize,
    goal_site: usize,
}

impl PegSide {
    pub fn new(sawyer: &Sawyer, spec: &'static TaskSpec) -> Result<PegSide> {
        let inserts = spec.name == INSERT.name;
        Ok(PegSide {
            spec,
            box_body: sawyer.body("box")?,
            peg_site: sawyer.site(if inserts { "pegGrasp" } else { "pegEnd" })?,
            head: if inserts { sawyer.site("pegHead")? } else { 0 },
            plug: if inserts { 0 } else { sawyer.body("plug1")? },
            goal_site: sawyer.site("goal")?,
        })
    }

    fn inserts(&self) -> bool {
        self.spec.name == INSERT.name
    }
}

impl Task for PegSide {
    fn spec(&self) -> &'static TaskSpec {
        self.spec
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        let target = if self.inserts() {
            let box_pos = xyz(&layout[3..]);
            sawyer.set_object_xyz(&layout[..3]);
            sawyer.set_body_pos(self.box_body, &box_pos);
            add(&box_pos, [0.03, 0.0, 0.13])
        } else {
            sawyer.set_body_pos(self.box_body, layout);
            let plug = add(layout, [0.044, 0.0, 0.131]);
            // The plug's free joint: position, upright orientation, and no linear velocity.
            sawyer.set_joint(9, &[plug[0], plug[1], plug[2], 1.0, 0.0, 0.0, 0.0], 9, 3);
            add(&plug, [0.15, 0.0, 0.0])
        };
        sawyer.set_site_pos(self.goal_site, &target);
        Ok(target)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        let mut out = sawyer.site_pos(self.peg_site).to_vec();
        if self.inserts() {
            out.extend(matrix_to_quat(&sawyer.site_mat(self.peg_site)));
        } else {
            out.extend(sawyer.body_quat(self.plug));
        }
        out
    }

    /// Insert: the peg's head within 7 cm of the hole, counting y and z twice. Unplug: the peg
    /// within 7 cm of the target.
    fn success(&self, sawyer: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        if self.inserts() {
            let head = sawyer.site_pos(self.head);
            let scaled = [0, 1, 2].map(|i| (head[i] - target[i]) * [1.0, 2.0, 2.0][i]);
            distance(&scaled, &[0.0; 3]) <= 0.07
        } else {
            distance(&obs[4..7], target) <= 0.07
        }
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        if self.inserts() {
            // SawyerPegInsertionSideV3Policy
            let peg = xyz(&obs[4..7]);
            let hole = [-0.35, obs[37], 0.16];
            let far = distance(&hand[..2], &peg[..2]) > 0.04;
            let to = if far {
                add(&peg, [0.0, 0.0, 0.3])
            } else if (hand[2] - peg[2]).abs() > 0.025 {
                peg
            } else if distance(&peg[1..], &hole[1..]) > 0.03 {
                add(&hole, [0.4, 0.0, 0.0])
            } else {
                hole
            };
            let grab = if far || (hand[2] - peg[2]).abs() > 0.15 {
                -1.0
            } else {
                0.6
            };
            act(hand, to, 25.0, grab)
        } else {
            // SawyerPegUnplugSideV3Policy
            let peg = add(&obs[4..7], [-0.02, 0.0, 0.035]);
            let far = distance(&hand[..2], &peg[..2]) > 0.04;
            let to = if far {
                add(&peg, [0.0, 0.0, 0.2])
            } else if (hand[2] - 0.15).abs() > 0.02 {
                [peg[0], peg[1], 0.15]
            } else {
                add(hand, [0.01, 0.0, 0.0])
            };
            let grab = if far || (hand[2] - peg[2]).abs() > 0.15 {
                -1.0
            } else {
                0.1
            };
            act(hand, to, 25.0, grab)
        }
    }
}
