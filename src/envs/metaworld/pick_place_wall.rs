//! `pick-place-wall`: carry the puck over a wall to a goal in the air (metaworld 3.1.1's
//! `SawyerPickPlaceWallEnvV3` and its scripted policy).

use super::rotation::matrix_to_quat;
use super::sawyer::{distance, Sawyer};
use super::task::{
    act, add, goal_far_from_object, object, within, xyz, Obs, Task, TaskSpec, HAND_HIGH, HAND_LOW,
};
use anyhow::Result;

pub const SPEC: TaskSpec = TaskSpec {
    name: "pick-place-wall",
    model: "sawyer_xyz/sawyer_pick_place_wall_v3.xml",
    hand_low: HAND_LOW,
    hand_high: HAND_HIGH,
    hand_init: [0.0, 0.6, 0.2],
    layout_low: &[-0.05, 0.6, 0.015, -0.05, 0.85, 0.05],
    layout_high: &[0.05, 0.65, 0.015, 0.05, 0.9, 0.3],
    goal_low: [-0.05, 0.85, 0.05],
    goal_high: [0.05, 0.9, 0.3],
    accept: goal_far_from_object,
};

pub struct PickPlaceWall {
    geom: usize,
    goal_site: usize,
}

impl PickPlaceWall {
    pub fn new(sawyer: &Sawyer) -> Result<PickPlaceWall> {
        Ok(PickPlaceWall {
            geom: sawyer.geom("objGeom")?,
            goal_site: sawyer.site("goal")?,
        })
    }
}

impl Task for PickPlaceWall {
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
        object(
            sawyer.geom_pos(self.geom),
            matrix_to_quat(&sawyer.geom_mat(self.geom)),
        )
    }

    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        distance(&obs[4..7], target) <= 0.07
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let puck = add(&obs[4..7], [-0.005, 0.0, 0.0]);
        let goal = xyz(&obs[36..39]);
        let behind_wall = (-0.15..=0.35).contains(&hand[0]) && (0.60..=0.80).contains(&hand[1]);
        let to = if distance(&hand[..2], &puck[..2]) > 0.015 {
            add(&puck, [0.0, 0.0, 0.1])
        } else if (hand[2] - puck[2]).abs() > 0.04 && puck[2] < 0.03 {
            add(&puck, [0.0, 0.0, 0.03])
        } else if behind_wall && hand[2] < 0.25 {
            add(hand, [0.0, 0.0, 1.0])
        } else if behind_wall && hand[2] < 0.35 {
            [goal[0], goal[1], hand[2]]
        } else if (hand[2] - goal[2]).abs() > 0.01 {
            [hand[0], hand[1], goal[2]]
        } else {
            goal
        };
        let raw = &obs[4..7];
        let grab = if !within(hand, raw, 0.015, 0.1) {
            0.0
        } else {
            0.9
        };
        act(hand, to, 10.0, grab)
    }
}
