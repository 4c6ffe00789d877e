//! The hockey puck and its net: `plate-slide` and `plate-slide-side` slide the puck into the
//! net, `plate-slide-back` and `plate-slide-back-side` slide it back out (metaworld 3.1.1's
//! `SawyerPlateSlide*EnvV3` and their scripted policies).

use super::rotation::matrix_to_quat;
use super::sawyer::{distance, Sawyer};
use super::task::{
    act, add, any_layout, f32_xyz, object, xyz, Obs, Task, TaskSpec, HAND_HIGH, HAND_LOW,
};
use anyhow::Result;

/// metaworld declares these tasks' initial hand position as float32.
const HAND_INIT: [f64; 3] = f32_xyz(0.0, 0.6, 0.2);

const fn plate(
    name: &'static str,
    model: &'static str,
    layout_low: &'static [f64],
    layout_high: &'static [f64],
) -> TaskSpec {
    TaskSpec {
        name,
        model,
        hand_low: HAND_LOW,
        hand_high: HAND_HIGH,
        hand_init: HAND_INIT,
        layout_low,
        layout_high,
        goal_low: [layout_low[3], layout_low[4], layout_low[5]],
        goal_high: [layout_high[3], layout_high[4], layout_high[5]],
        accept: any_layout,
    }
}

pub const SLIDE: TaskSpec = plate(
    "plate-slide",
    "sawyer_xyz/sawyer_plate_slide.xml",
    &[0.0, 0.6, 0.0, -0.1, 0.85, 0.0],
    &[0.0, 0.6, 0.0, 0.1, 0.9, 0.0],
);
pub const SLIDE_BACK: TaskSpec = plate(
    "plate-slide-back",
    "sawyer_xyz/sawyer_plate_slide.xml",
    &[0.0, 0.85, 0.0, -0.1, 0.6, 0.015],
    &[0.0, 0.85, 0.0, 0.1, 0.6, 0.015],
);
pub const SLIDE_SIDE: TaskSpec = plate(
    "plate-slide-side",
    "sawyer_xyz/sawyer_plate_slide_sideway.xml",
    &[0.0, 0.6, 0.0, -0.3, 0.54, 0.0],
    &[0.0, 0.6, 0.0, -0.25, 0.66, 0.0],
);
pub const SLIDE_BACK_SIDE: TaskSpec = plate(
    "plate-slide-back-side",
    "sawyer_xyz/sawyer_plate_slide_sideway.xml",
    &[-0.25, 0.6, 0.0, -0.05, 0.6, 0.015],
    &[-0.25, 0.6, 0.0, 0.15, 0.6, 0.015],
);

pub struct Plate {
    spec: &'static TaskSpec,
    puck: usize,
    net: usize,
    goal_site: usize,
}

impl Plate {
    pub fn new(sawyer: &Sawyer, spec: &'static TaskSpec) -> Result<Plate> {
        Ok(Plate {
            spec,
            puck: sawyer.geom("puck")?,
            net: sawyer.body("puck_goal")?,
            goal_site: sawyer.site("goal")?,
        })
    }
}

impl Task for Plate {
    fn spec(&self) -> &'static TaskSpec {
        self.spec
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        let target = xyz(&layout[3..]);
        // Where the puck starts on its two slide joints (qpos 9 and 10), and where metaworld
        // moves the net in the model (the other two write data that the next forward pass
        // overwrites).
        let puck = match self.spec.name {
            "plate-slide" => {
                sawyer.set_body_pos(self.net, &target);
                [0.0, 0.0]
            }
            "plate-slide-back" => [0.0, 0.15],
            "plate-slide-side" => [0.0, 0.0],
            _ => {
                sawyer.set_body_pos(self.net, &layout[..3]);
                [-0.15, 0.0]
            }
        };
        sawyer.set_joint(9, &puck, 9, 0);
        sawyer.set_site_pos(self.goal_site, &target);
        Ok(target)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        object(
            sawyer.geom_pos(self.puck),
            matrix_to_quat(&sawyer.geom_mat(self.puck)),
        )
    }

    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        distance(&obs[4..7], target) <= 0.07
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let (to, p, grab) = match self.spec.name {
            "plate-slide" => {
                let puck = add(&obs[4..7], [0.0, -0.055, 0.03]);
                let to = if distance(&hand[..2], &puck[..2]) > 0.03 {
                    add(&puck, [0.0, 0.0, 0.1])
                } else if (hand[2] - puck[2]).abs() > 0.04 {
                    puck
                } else {
                    // The goal's x is the net's ("shelf_x").
                    [obs[36], 0.9, puck[2]]
                };
                (to, 10.0, -1.0)
            }
            "plate-slide-back" => {
                let puck = add(&obs[4..7], [0.0, -0.065, 0.025]);
                let to = if distance(&hand[..2], &puck[..2]) > 0.01 {
                    add(&puck, [0.0, 0.0, 0.1])
                } else if (hand[2] - puck[2]).abs() > 0.04 {
                    puck
                } else if hand[1] > 0.7 {
                    add(hand, [0.0, -0.1, 0.0])
                } else if hand[1] > 0.6 {
                    [0.15, 0.55, hand[2]]
                } else {
                    [hand[0] - 0.1, 0.55, hand[2]]
                };
                (to, 10.0, -1.0)
            }
            "plate-slide-side" => {
                let puck = add(&obs[4..7], [0.07, 0.0, -0.005]);
                let to = if distance(&hand[..2], &puck[..2]) > 0.04 {
                    add(&puck, [0.0, 0.0, 0.1])
                } else if (hand[2] - puck[2]).abs() > 0.04 {
                    puck
                } else if hand[0] > -0.2 {
                    [hand[0] - 0.1, 0.6, hand[2]]
                } else {
                    add(&puck, [-0.1, 0.0, 0.0])
                };
                (to, 25.0, 1.0)
            }
            _ => {
                let puck = add(&obs[4..7], [0.023, 0.0, 0.025]);
                let to = if distance(&hand[..2], &puck[..2]) > 0.01 {
                    add(&puck, [0.0, 0.0, 0.07])
                } else if (hand[2] - puck[2]).abs() > 0.04 {
                    puck
                } else {
                    [hand[0] + 0.1, 0.6, hand[2]]
                };
                (to, 10.0, 1.0)
            }
        };
        act(hand, to, p, grab)
    }
}
