//! `dial-turn`: turn the dial's knob a quarter turn (metaworld 3.1.1's `SawyerDialTurnEnvV3` and
//! its scripted policy).

use super::sawyer::{distance, Sawyer};
use super::task::{
    act, add, any_layout, f32_xyz, object, Obs, Task, TaskSpec, HAND_HIGH, HAND_LOW,
};
use anyhow::Result;

pub const SPEC: TaskSpec = TaskSpec {
    name: "dial-turn",
    model: "sawyer_xyz/sawyer_dial.xml",
    hand_low: HAND_LOW,
    hand_high: HAND_HIGH,
    // metaworld declares it as float32.
    hand_init: f32_xyz(0.0, 0.6, 0.2),
    layout_low: &[-0.1, 0.7, 0.0],
    layout_high: &[0.1, 0.8, 0.0],
    goal_low: [-0.1, 0.73, 0.0299],
    goal_high: [0.1, 0.83, 0.0301],
    accept: any_layout,
};
/// The knob's radius: the observed point is on its rim.
const DIAL_RADIUS: f64 = 0.05;

pub struct Dial {
    dial: usize,
    knob_qpos: usize,
    goal_site: usize,
}

impl Dial {
    pub fn new(sawyer: &Sawyer) -> Result<Dial> {
        Ok(Dial {
            dial: sawyer.body("dial")?,
            knob_qpos: sawyer.joint("knob_Joint_1")?.0,
            goal_site: sawyer.site("goal")?,
        })
    }
}

impl Task for Dial {
    fn spec(&self) -> &'static TaskSpec {
        &SPEC
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        sawyer.set_body_pos(self.dial, layout);
        let target = add(layout, [0.0, 0.03, 0.03]);
        sawyer.set_site_pos(self.goal_site, &target);
        Ok(target)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        let angle = sawyer.qpos(self.knob_qpos);
        let rim = [DIAL_RADIUS * angle.sin(), DIAL_RADIUS * -angle.cos(), 0.0];
        object(
            add(&sawyer.body_pos(self.dial), rim),
            sawyer.body_quat(self.dial),
        )
    }

    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        distance(&obs[4..7], target) <= 0.07
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let dial = add(&obs[4..7], [0.05, 0.02, 0.09]);
        let to = if distance(&hand[..2], &dial[..2]) > 0.02 {
            [dial[0], dial[1], 0.2]
        } else if (hand[2] - dial[2]).abs() > 0.02 {
            dial
        } else {
            add(&dial, [-0.05, 0.005, 0.0])
        };
        act(hand, to, 10.0, 1.0)
    }
}
