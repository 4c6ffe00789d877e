//! `soccer`: push the ball into the goal (metaworld 3.1.1's `SawyerSoccerEnvV3` and its scripted
//! policy).

use super::rotation::matrix_to_quat;
use super::sawyer::{distance, Sawyer};
use super::task::{
    act, add, goal_far_from_object, object, xyz, Obs, Task, TaskSpec, HAND_HIGH, HAND_LOW,
};
use anyhow::Result;

pub const SPEC: TaskSpec = TaskSpec {
    name: "soccer",
    model: "sawyer_xyz/sawyer_soccer.xml",
    hand_low: HAND_LOW,
    hand_high: HAND_HIGH,
    hand_init: [0.0, 0.6, 0.2],
    // Ball xyz then goal xyz.
    layout_low: &[-0.1, 0.6, 0.03, -0.1, 0.8, 0.0],
    layout_high: &[0.1, 0.7, 0.03, 0.1, 0.9, 0.0],
    goal_low: [-0.1, 0.8, 0.0],
    goal_high: [0.1, 0.9, 0.0],
    accept: goal_far_from_object,
};
/// The ball's height: `obj_init_pos`'s 0.03, whatever the layout says.
const BALL_Z: f64 = 0.03;

pub struct Soccer {
    ball: usize,
    goal_body: usize,
    goal_site: usize,
}

impl Soccer {
    pub fn new(sawyer: &Sawyer) -> Result<Soccer> {
        Ok(Soccer {
            ball: sawyer.body("soccer_ball")?,
            goal_body: sawyer.body("goal_whole")?,
            goal_site: sawyer.site("goal")?,
        })
    }
}

impl Task for Soccer {
    fn spec(&self) -> &'static TaskSpec {
        &SPEC
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        let target = xyz(&layout[3..]);
        sawyer.set_body_pos(self.goal_body, &target);
        sawyer.set_object_xyz(&[layout[0], layout[1], BALL_Z]);
        sawyer.set_site_pos(self.goal_site, &target);
        Ok(target)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        object(
            sawyer.body_pos(self.ball),
            matrix_to_quat(&sawyer.body_mat(self.ball)),
        )
    }

    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        distance(&obs[4..7], target) <= 0.07
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let ball = add(&obs[4..7], [0.0, 0.0, 0.03]);
        let goal = &obs[36..39];
        let desired_z = if distance(&hand[..2], &ball[..2]) < 0.02 {
            0.1
        } else {
            0.03
        };
        // Push from behind the ball, or from its side when it is off to one side of the goal.
        let offset = 0.03;
        let mut push = if ball[0] - goal[0] < -0.05 {
            add(&ball, [-offset, 0.0, 0.0])
        } else if ball[0] - goal[0] > 0.05 {
            add(&ball, [offset, 0.0, 0.0])
        } else {
            add(&ball, [0.0, -offset, 0.0])
        };
        push[2] = desired_z;
        let to = if distance(hand, &push) > 0.01 {
            push
        } else {
            ball
        };
        act(hand, to, 25.0, 1.0)
    }
}
