//! The puck on the table: `reach` and `reach-wall` bring the fingers to a goal, `push`,
//! `push-wall` and `push-back` slide the puck to one (metaworld 3.1.1's `SawyerReach*EnvV3`,
//! `SawyerPush*EnvV3` and their scripted policies).

use super::rotation::matrix_to_quat;
use super::sawyer::{distance, Sawyer};
use super::task::{
    act, add, f32_xyz, goal_far_from_object, within, xyz, Obs, Task, TaskSpec, HAND_HIGH, HAND_LOW,
};
use anyhow::Result;

const fn puck(
    name: &'static str,
    model: &'static str,
    hand_init: [f64; 3],
    layout_low: &'static [f64],
    layout_high: &'static [f64],
) -> TaskSpec {
    TaskSpec {
        name,
        model,
        hand_low: HAND_LOW,
        hand_high: HAND_HIGH,
        hand_init,
        layout_low,
        layout_high,
        goal_low: [layout_low[3], layout_low[4], layout_low[5]],
        goal_high: [layout_high[3], layout_high[4], layout_high[5]],
        accept: goal_far_from_object,
    }
}

pub const REACH: TaskSpec = puck(
    "reach",
    "sawyer_xyz/sawyer_reach_v3.xml",
    [0.0, 0.6, 0.2],
    &[-0.1, 0.6, 0.02, -0.1, 0.8, 0.05],
    &[0.1, 0.7, 0.02, 0.1, 0.9, 0.3],
);
pub const REACH_WALL: TaskSpec = puck(
    "reach-wall",
    "sawyer_xyz/sawyer_reach_wall_v3.xml",
    [0.0, 0.6, 0.2],
    &[-0.05, 0.6, 0.015, -0.05, 0.85, 0.05],
    &[0.05, 0.65, 0.015, 0.05, 0.9, 0.3],
);
pub const PUSH: TaskSpec = puck(
    "push",
    "sawyer_xyz/sawyer_push_v3.xml",
    [0.0, 0.6, 0.2],
    &[-0.1, 0.6, 0.02, -0.1, 0.8, 0.01],
    &[0.1, 0.7, 0.02, 0.1, 0.9, 0.02],
);
pub const PUSH_WALL: TaskSpec = puck(
    "push-wall",
    "sawyer_xyz/sawyer_push_wall_v3.xml",
    [0.0, 0.6, 0.2],
    &[-0.05, 0.6, 0.015, -0.05, 0.85, 0.01],
    &[0.05, 0.65, 0.015, 0.05, 0.9, 0.02],
);
pub const PUSH_BACK: TaskSpec = puck(
    "push-back",
    "sawyer_xyz/sawyer_push_back_v3.xml",
    // metaworld declares this one as float32.
    f32_xyz(0.0, 0.6, 0.2),
    &[-0.1, 0.8, 0.02, -0.1, 0.6, 0.0199],
    &[0.1, 0.85, 0.02, 0.1, 0.7, 0.0201],
);

pub struct Puck {
    spec: &'static TaskSpec,
    body: usize,
    geom: usize,
    goal_site: usize,
}

impl Puck {
    pub fn new(sawyer: &Sawyer, spec: &'static TaskSpec) -> Result<Puck> {
        Ok(Puck {
            spec,
            body: sawyer.body("obj")?,
            geom: sawyer.geom("objGeom")?,
            goal_site: sawyer.site("goal")?,
        })
    }

    fn reaches(&self) -> bool {
        self.spec.name.starts_with(REACH.name)
    }

    /// push-wall and push-back observe the puck's geom, the others its body.
    fn by_geom(&self) -> bool {
        matches!(self.spec.name, "push-wall" | "push-back")
    }
}

impl Task for Puck {
    fn spec(&self) -> &'static TaskSpec {
        self.spec
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        let (object, target) = if self.reaches() {
            (xyz(layout), xyz(&layout[3..]))
        } else {
            // The pushes keep the puck's height as the hand reset left it, for puck and goal.
            let z = if self.by_geom() {
                sawyer.geom_pos(self.geom)[2]
            } else {
                sawyer.body_pos(self.body)[2]
            };
            ([layout[0], layout[1], z], [layout[3], layout[4], z])
        };
        sawyer.set_object_xyz(&object);
        sawyer.set_site_pos(self.goal_site, &target);
        Ok(target)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        let mut out = if self.by_geom() {
            sawyer.geom_pos(self.geom).to_vec()
        } else {
            sawyer.body_pos(self.body).to_vec()
        };
        out.extend(matrix_to_quat(&sawyer.geom_mat(self.geom)));
        out
    }

    fn success(&self, sawyer: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        match self.spec.name {
            "reach" | "reach-wall" => distance(&sawyer.tcp_center(), target) <= 0.05,
            "push" => distance(&obs[4..7], target) <= 0.05,
            _ => distance(&obs[4..7], target) <= 0.07,
        }
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let puck = &obs[4..7];
        let goal = xyz(&obs[36..39]);
        match self.spec.name {
            "reach" | "reach-wall" => {
                let wall_ahead = self.spec.name == REACH_WALL.name
                    && (-0.1..=0.3).contains(&hand[0])
                    && (0.60..=0.80).contains(&hand[1])
                    && hand[2] < 0.25;
                let to = if wall_ahead {
                    add(&goal, [0.0, 0.0, 1.0])
                } else {
                    goal
                };
                act(hand, to, 5.0, 0.0)
            }
            "push-back" => {
                let far = distance(&hand[..2], &puck[..2]) > 0.04;
                let to = if far {
                    add(puck, [0.0, 0.0, 0.3])
                } else if (hand[2] - puck[2]).abs() > 0.055 {
                    xyz(puck)
                } else {
                    add(&goal, [0.0, 0.0, hand[2]])
                };
                let grab = if far || (hand[2] - puck[2]).abs() > 0.05 {
                    0.0
                } else {
                    0.9
                };
                act(hand, to, 10.0, grab)
            }
            _ => {
                // SawyerPushV3Policy and SawyerPushWallV3Policy
                let p = add(puck, [-0.005, 0.0, 0.0]);
                let to = if distance(&hand[..2], &p[..2]) > 0.02 {
                    add(&p, [0.0, 0.0, 0.2])
                } else if (hand[2] - p[2]).abs() > 0.04 {
                    add(&p, [0.0, 0.0, 0.03])
                } else if self.spec.name == PUSH.name {
                    goal
                } else if (-0.1..=0.3).contains(&p[0]) && (0.65..=0.75).contains(&p[1]) {
                    add(hand, [-1.0, 0.0, 0.0])
                } else if ((-0.15 < p[0] && p[0] < 0.05) || (0.15 < p[0] && p[0] < 0.35))
                    && (0.695..=0.755).contains(&p[1])
                {
                    add(hand, [0.0, 1.0, 0.0])
                } else {
                    goal
                };
                let grab = if !within(hand, puck, 0.02, 0.1) {
                    0.0
                } else {
                    0.6
                };
                act(hand, to, 10.0, grab)
            }
        }
    }
}
