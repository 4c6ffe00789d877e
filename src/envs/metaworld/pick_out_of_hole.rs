//! `pick-out-of-hole`: lift the peg out of its hole to a goal in the air (metaworld 3.1.1's
//! `SawyerPickOutOfHoleEnvV3` and its scripted policy).

use super::sawyer::{distance, Sawyer};
use super::task::{
    act, add, goal_far_from_object, object, within, xyz, Obs, Task, TaskSpec, HAND_HIGH,
};
use anyhow::Result;

pub const SPEC: TaskSpec = TaskSpec {
    name: "pick-out-of-hole",
    model: "sawyer_xyz/sawyer_pick_out_of_hole.xml",
    hand_low: [-0.5, 0.40, -0.05],
    hand_high: HAND_HIGH,
    hand_init: [0.0, 0.6, 0.2],
    layout_low: &[0.0, 0.75, 0.02, -0.1, 0.5, 0.15],
    layout_high: &[0.0, 0.75, 0.02, 0.1, 0.6, 0.3],
    goal_low: [-0.1, 0.5, 0.15],
    goal_high: [0.1, 0.6, 0.3],
    accept: goal_far_from_object,
};

pub struct PickOutOfHole {
    peg: usize,
    goal_site: usize,
}

impl PickOutOfHole {
    pub fn new(sawyer: &Sawyer) -> Result<PickOutOfHole> {
        Ok(PickOutOfHole {
            peg: sawyer.body("obj")?,
            goal_site: sawyer.site("goal")?,
        })
    }
}

impl Task for PickOutOfHole {
    fn spec(&self) -> &'static TaskSpec {
        &SPEC
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        let target = xyz(&layout[3..]);
        sawyer.set_object_xyz(&layout[..3]);
        sawyer.set_site_pos(self.goal_site, &target);
        Ok(target)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        object(sawyer.body_pos(self.peg), sawyer.body_quat(self.peg))
    }

    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        distance(&obs[4..7], target) <= 0.07
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let peg = add(&obs[4..7], [0.0, 0.0, 0.02]);
        let goal = xyz(&obs[36..39]);
        let to = if distance(&hand[..2], &peg[..2]) > 0.02 {
            add(&peg, [0.0, 0.0, 0.15])
        } else if (hand[2] - peg[2]).abs() > 0.01 {
            peg
        } else if (hand[2] - goal[2]).abs() > 0.04 {
            [hand[0], hand[1], goal[2]]
        } else {
            goal
        };
        let grab = if !within(hand, &peg, 0.02, 0.15) {
            0.0
        } else {
            0.1
        };
        act(hand, to, 25.0, grab)
    }
}
