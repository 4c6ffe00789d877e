//! `basketball`: pick up the ball and drop it through the hoop (metaworld 3.1.1's
//! `SawyerBasketballEnvV3` and its scripted policy).

use super::sawyer::{distance, Sawyer};
use super::task::{
    act, add, f32_xyz, goal_far_from_object, object, within, Obs, Task, TaskSpec, HAND_HIGH,
    HAND_LOW,
};
use anyhow::Result;

pub const SPEC: TaskSpec = TaskSpec {
    name: "basketball",
    model: "sawyer_xyz/sawyer_basketball.xml",
    hand_low: HAND_LOW,
    hand_high: HAND_HIGH,
    // metaworld declares it as float32.
    hand_init: f32_xyz(0.0, 0.6, 0.2),
    // Ball xyz then hoop xyz.
    layout_low: &[-0.1, 0.6, 0.0299, -0.1, 0.85, 0.0],
    layout_high: &[0.1, 0.7, 0.0301, 0.1, 0.9 + 1e-7, 0.0],
    goal_low: [-0.1, 0.85 - 0.083, 0.2499],
    goal_high: [0.1, 0.9 + 1e-7 - 0.083, 0.2501],
    accept: goal_far_from_object,
};
/// The ball's height: `obj_init_pos`'s float32 0.03, whatever the layout says.
const BALL_Z: f64 = 0.03_f32 as f64;

pub struct Basketball {
    ball: usize,
    hoop: usize,
    goal_site: usize,
}

impl Basketball {
    pub fn new(sawyer: &Sawyer) -> Result<Basketball> {
        Ok(Basketball {
            ball: sawyer.body("bsktball")?,
            hoop: sawyer.body("basket_goal")?,
            goal_site: sawyer.site("goal")?,
        })
    }
}

impl Task for Basketball {
    fn spec(&self) -> &'static TaskSpec {
        &SPEC
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        sawyer.set_body_pos(self.hoop, &layout[3..]);
        sawyer.set_object_xyz(&[layout[0], layout[1], BALL_Z]);
        // metaworld's target is the goal site's world position, which it then also writes as the
        // site's (body-relative) model position.
        let target = sawyer.site_pos(self.goal_site);
        sawyer.set_site_pos(self.goal_site, &target);
        Ok(target)
    }

    fn live_target(&self, sawyer: &Sawyer) -> Option<[f64; 3]> {
        Some(sawyer.site_pos(self.goal_site))
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        object(sawyer.body_pos(self.ball), sawyer.body_quat(self.ball))
    }

    /// Within 8 cm of the target moved to 30 cm up, counting height twice.
    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        let aim = [target[0], target[1], 0.3];
        let scaled = [0, 1, 2].map(|i| (obs[4 + i] - aim[i]) * [1.0, 1.0, 2.0][i]);
        distance(&scaled, &[0.0; 3]) <= 0.08
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let ball = add(&obs[4..7], [0.0, 0.0, 0.01]);
        let hoop = [obs[36], 0.875, 0.35];
        let to = if distance(&hand[..2], &ball[..2]) > 0.04 {
            add(&ball, [0.0, 0.0, 0.3])
        } else if (hand[2] - ball[2]).abs() > 0.025 {
            ball
        } else if (ball[2] - hoop[2]).abs() > 0.025 {
            [hand[0], hand[1], hoop[2]]
        } else {
            hoop
        };
        let raw = &obs[4..7];
        let grab = if !within(hand, raw, 0.04, 0.15) {
            -1.0
        } else {
            0.6
        };
        act(hand, to, 25.0, grab)
    }
}
