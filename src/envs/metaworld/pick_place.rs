//! `pick-place-v3`: grasp the puck and carry it to a goal in the air (SawyerPickPlaceEnvV3 and
//! SawyerPickPlaceV3Policy).

use super::rotation::matrix_to_quat;
use super::sawyer::{distance, Sawyer};
use super::task::{
    act, add, goal_far_from_object, object, xyz, Obs, Task, TaskSpec, HAND_HIGH, HAND_LOW,
};
use anyhow::Result;

pub const SPEC: TaskSpec = TaskSpec {
    name: "pick-place",
    model: "sawyer_xyz/sawyer_pick_place_v3.xml",
    hand_low: HAND_LOW,
    hand_high: HAND_HIGH,
    hand_init: [0.0, 0.6, 0.2],
    // Object xyz then goal xyz.
    layout_low: &[-0.1, 0.6, 0.02, -0.1, 0.8, 0.05],
    layout_high: &[0.1, 0.7, 0.02, 0.1, 0.9, 0.3],
    goal_low: [-0.1, 0.8, 0.05],
    goal_high: [0.1, 0.9, 0.3],
    accept: goal_far_from_object,
};

pub struct PickPlace {
    object_body: usize,
    object_geom: usize,
    object_qpos: usize,
    object_qvel: usize,
    goal_site: usize,
}

impl PickPlace {
    pub fn new(sawyer: &Sawyer) -> Result<PickPlace> {
        let (object_qpos, object_qvel) = sawyer.joint("objjoint")?;
        Ok(PickPlace {
            object_body: sawyer.body("obj")?,
            object_geom: sawyer.geom("objGeom")?,
            object_qpos,
            object_qvel,
            goal_site: sawyer.site("goal")?,
        })
    }
}

impl Task for PickPlace {
    fn spec(&self) -> &'static TaskSpec {
        &SPEC
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        let target = xyz(&layout[3..]);
        sawyer.set_joint(self.object_qpos, &layout[..3], self.object_qvel, 6);
        sawyer.set_site_pos(self.goal_site, &target);
        Ok(target)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        object(
            sawyer.body_pos(self.object_body),
            matrix_to_quat(&sawyer.geom_mat(self.object_geom)),
        )
    }

    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        distance(&obs[4..7], target) <= 0.07
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let opening = obs[3];
        let puck = add(&obs[4..7], [-0.005, 0.0, 0.0]);
        let goal = xyz(&obs[36..39]);
        let desired = if distance(&hand[..2], &puck[..2]) > 0.02 {
            add(&puck, [0.0, 0.0, 0.1])
        } else if (hand[2] - puck[2]).abs() > 0.05 && puck[2] < 0.04 {
            add(&puck, [0.0, 0.0, 0.03])
        } else if opening > 0.73 {
            xyz(hand)
        } else {
            goal
        };
        let grab = if distance(hand, &obs[4..7]) < 0.07 {
            1.0
        } else {
            0.0
        };
        act(hand, desired, 10.0, grab)
    }
}
