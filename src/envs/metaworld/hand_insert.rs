//! `hand-insert`: carry the block into the hole in the table (metaworld 3.1.1's
//! `SawyerHandInsertEnvV3` and its scripted policy).

use super::sawyer::{distance, Sawyer};
use super::task::{
    act, add, f32_xyz, goal_far_from_object, object, within, xyz, Obs, Task, TaskSpec, HAND_HIGH,
};
use anyhow::Result;

pub const SPEC: TaskSpec = TaskSpec {
    name: "hand-insert",
    model: "sawyer_xyz/sawyer_table_with_hole.xml",
    hand_low: [-0.5, 0.40, -0.15],
    hand_high: HAND_HIGH,
    // metaworld declares it as float32.
    hand_init: f32_xyz(0.0, 0.6, 0.2),
    // Block xyz then hole xyz.
    layout_low: &[-0.1, 0.6, 0.05, -0.04, 0.8, -0.0201],
    layout_high: &[0.1, 0.7, 0.05, 0.04, 0.88, -0.0199],
    goal_low: [-0.04, 0.8, -0.0201],
    goal_high: [0.04, 0.88, -0.0199],
    accept: goal_far_from_object,
};
/// The block's height: `obj_init_pos`'s 0.05, whatever the layout says.
const BLOCK_Z: f64 = 0.05;

pub struct HandInsert {
    block: usize,
    goal_site: usize,
}

impl HandInsert {
    pub fn new(sawyer: &Sawyer) -> Result<HandInsert> {
        Ok(HandInsert {
            block: sawyer.body("obj")?,
            goal_site: sawyer.site("goal")?,
        })
    }
}

impl Task for HandInsert {
    fn spec(&self) -> &'static TaskSpec {
        &SPEC
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        let target = xyz(&layout[3..]);
        sawyer.set_object_xyz(&[layout[0], layout[1], BLOCK_Z]);
        sawyer.set_site_pos(self.goal_site, &target);
        Ok(target)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        object(sawyer.body_pos(self.block), sawyer.body_quat(self.block))
    }

    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        distance(&obs[4..7], target) <= 0.05
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let block = &obs[4..7];
        let goal = xyz(&obs[36..39]);
        let to = if distance(&hand[..2], &block[..2]) > 0.02 {
            add(block, [0.0, 0.0, 0.1])
        } else if (hand[2] - block[2]).abs() > 0.05 {
            add(block, [0.0, 0.0, 0.03])
        } else if distance(&hand[..2], &goal[..2]) > 0.04 {
            [goal[0], goal[1], hand[2]]
        } else {
            goal
        };
        let grab = if !within(hand, block, 0.02, 0.1) {
            0.0
        } else {
            0.65
        };
        act(hand, to, 10.0, grab)
    }
}
