//! `bin-picking`: carry the cube from one bin to the other (metaworld 3.1.1's
//! `SawyerBinPickingEnvV3` and its scripted policy).

use super::sawyer::{distance, Sawyer};
use super::task::{act, add, any_layout, object, within, Obs, Task, TaskSpec, HAND_HIGH};
use anyhow::Result;

pub const SPEC: TaskSpec = TaskSpec {
    name: "bin-picking",
    model: "sawyer_xyz/sawyer_bin_picking.xml",
    hand_low: [-0.5, 0.40, 0.07],
    hand_high: HAND_HIGH,
    hand_init: [0.0, 0.6, 0.2],
    // Cube xyz then a goal that reset ignores: the target is the goal bin's position.
    layout_low: &[-0.21, 0.65, 0.02, 0.1199, 0.699, -0.001],
    layout_high: &[-0.03, 0.75, 0.02, 0.1201, 0.701, 0.001],
    goal_low: [0.1199, 0.699, -0.001],
    goal_high: [0.1201, 0.701, 0.001],
    accept: any_layout,
};

pub struct BinPicking {
    cube: usize,
    goal_bin: usize,
}

impl BinPicking {
    pub fn new(sawyer: &Sawyer) -> Result<BinPicking> {
        Ok(BinPicking {
            cube: sawyer.body("obj")?,
            goal_bin: sawyer.body("bin_goal")?,
        })
    }
}

impl Task for BinPicking {
    fn spec(&self) -> &'static TaskSpec {
        &SPEC
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        // The cube keeps the height the hand reset left it at.
        let z = sawyer.body_pos(self.cube)[2];
        sawyer.set_object_xyz(&[layout[0], layout[1], z]);
        Ok(sawyer.body_pos(self.goal_bin))
    }

    /// metaworld keeps a view of the goal bin's position (`get_body_com`), not a copy.
    fn live_target(&self, sawyer: &Sawyer) -> Option<[f64; 3]> {
        Some(sawyer.body_pos(self.goal_bin))
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        object(sawyer.body_pos(self.cube), sawyer.body_quat(self.cube))
    }

    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        distance(&obs[4..7], target) <= 0.05
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let mut cube = add(&obs[4..7], [0.0, 0.0, 0.03]);
        cube[1] = cube[1].clamp(0.675, 0.725);
        let bin = [0.12, 0.7, 0.02];
        let to = if distance(&hand[..2], &cube[..2]) > 0.02 {
            add(&cube, [0.0, 0.0, 0.15])
        } else if (hand[2] - cube[2]).abs() > 0.01 {
            cube
        } else if distance(&hand[..2], &bin[..2]) > 0.02 {
            if hand[2] < 0.15 {
                add(hand, [0.0, 0.0, 0.1])
            } else {
                [bin[0], bin[1], 0.18]
            }
        } else {
            bin
        };
        let grab = if !within(hand, &cube, 0.02, 0.02) {
            -1.0
        } else {
            0.6
        };
        act(hand, to, 25.0, grab)
    }
}
