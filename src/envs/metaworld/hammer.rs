//! `hammer`: pick up the hammer and drive the nail into the box (metaworld 3.1.1's
//! `SawyerHammerEnvV3` and its scripted policy).

use super::sawyer::{distance, Sawyer};
use super::task::{act, add, any_layout, within, Obs, Task, TaskSpec, HAND_HIGH, HAND_LOW};
use anyhow::Result;

pub const SPEC: TaskSpec = TaskSpec {
    name: "hammer",
    model: "sawyer_xyz/sawyer_hammer.xml",
    hand_low: HAND_LOW,
    hand_high: HAND_HIGH,
    hand_init: [0.0, 0.4, 0.2],
    layout_low: &[-0.1, 0.4, 0.0],
    layout_high: &[0.1, 0.5, 0.0],
    goal_low: [0.2399, 0.7399, 0.109],
    goal_high: [0.2401, 0.7401, 0.111],
    accept: any_layout,
};
/// Where metaworld puts the nail's box, every reset.
const BOX_POS: [f64; 3] = [0.24, 0.85, 0.0];

pub struct Hammer {
    box_body: usize,
    hammer: usize,
    nail: usize,
    nail_qpos: usize,
    goal_site: usize,
}

impl Hammer {
    pub fn new(sawyer: &Sawyer) -> Result<Hammer> {
        Ok(Hammer {
            box_body: sawyer.body("box")?,
            hammer: sawyer.body("hammer")?,
            nail: sawyer.body("nail_link")?,
            nail_qpos: sawyer.joint("NailSlideJoint")?.0,
            goal_site: sawyer.site("goal")?,
        })
    }
}

impl Task for Hammer {
    fn spec(&self) -> &'static TaskSpec {
        &SPEC
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        sawyer.set_body_pos(self.box_body, &BOX_POS);
        // Read before any forward pass: the goal site as the last physics step left it.
        let target = sawyer.site_pos(self.goal_site);
        sawyer.set_object_xyz(layout);
        Ok(target)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        let mut out = sawyer.body_pos(self.hammer).to_vec();
        out.extend(sawyer.body_quat(self.hammer));
        out.extend(sawyer.body_pos(self.nail));
        out.extend(sawyer.body_quat(self.nail));
        out
    }

    /// The nail is driven in 9 cm.
    fn success(&self, sawyer: &Sawyer, _: &Obs, _: &[f64; 3]) -> bool {
        sawyer.qpos(self.nail_qpos) > 0.09
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let handle = add(&obs[4..7], [-0.04, 0.0, -0.01]);
        let goal = add(&[0.24, 0.71, 0.11], [-0.19, 0.0, 0.05]);
        let to = if distance(&hand[..2], &handle[..2]) > 0.04 {
            add(&handle, [0.0, 0.0, 0.1])
        } else if (hand[2] - handle[2]).abs() > 0.05 && handle[2] < 0.03 {
            add(&handle, [0.0, 0.0, 0.03])
        } else if distance(&[hand[0], hand[2]], &[goal[0], goal[2]]) > 0.02 {
            [goal[0], hand[1], goal[2]]
        } else {
            goal
        };
        let grab = if !within(hand, &handle, 0.04, 0.1) {
            0.0
        } else {
            0.8
        };
        act(hand, to, 10.0, grab)
    }
}
