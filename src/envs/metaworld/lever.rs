//! `lever-pull`: lift the lever until it points straight up (metaworld 3.1.1's
//! `SawyerLeverPullEnvV3` and its scripted policy).

use super::rotation::matrix_to_quat;
use super::sawyer::{distance, Sawyer};
use super::task::{act, add, any_layout, f32_xyz, object, Obs, Task, TaskSpec, HAND_HIGH};
use anyhow::Result;
use std::f64::consts::PI;

const HAND_LOW: [f64; 3] = [-0.5, 0.40, -0.15];

pub const SPEC: TaskSpec = TaskSpec {
    name: "lever-pull",
    model: "sawyer_xyz/sawyer_lever_pull.xml",
    hand_low: HAND_LOW,
    hand_high: HAND_HIGH,
    // metaworld declares it as float32.
    hand_init: f32_xyz(0.0, 0.4, 0.2),
    layout_low: &[-0.1, 0.7, 0.0],
    layout_high: &[0.1, 0.8, 0.0],
    goal_low: HAND_LOW,
    goal_high: HAND_HIGH,
    accept: any_layout,
};
const LEVER_RADIUS: f64 = 0.2;

pub struct Lever {
    lever: usize,
    start: usize,
    geom: usize,
    axis_qpos: usize,
    goal_site: usize,
}

impl Lever {
    pub fn new(sawyer: &Sawyer) -> Result<Lever> {
        Ok(Lever {
            lever: sawyer.body("lever")?,
            start: sawyer.site("leverStart")?,
            geom: sawyer.geom("objGeom")?,
            axis_qpos: sawyer.joint("LeverAxis")?.0,
            goal_site: sawyer.site("goal")?,
        })
    }
}

impl Task for Lever {
    fn spec(&self) -> &'static TaskSpec {
        &SPEC
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        sawyer.set_body_pos(self.lever, layout);
        let target = add(layout, [0.12, 0.0, 0.25 + LEVER_RADIUS]);
        sawyer.set_site_pos(self.goal_site, &target);
        Ok(target)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        object(
            sawyer.site_pos(self.start),
            matrix_to_quat(&sawyer.geom_mat(self.geom)),
        )
    }

    /// Within 7.5° of upright, by the lever joint's angle.
    fn success(&self, sawyer: &Sawyer, _: &Obs, _: &[f64; 3]) -> bool {
        let angle = -sawyer.qpos(self.axis_qpos);
        (angle - PI / 2.0).abs() <= PI / 24.0
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let lever = add(&obs[4..7], [0.0, -0.055, 0.0]);
        let to = if distance(&hand[..2], &lever[..2]) > 0.02 {
            add(&lever, [0.0, 0.0, -0.1])
        } else if (hand[2] - lever[2]).abs() > 0.02 {
            lever
        } else {
            add(&lever, [0.0, 0.08, 0.02])
        };
        act(hand, to, 25.0, 1.0)
    }
}
