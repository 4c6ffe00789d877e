//! The four button boxes: `button-press` and `button-press-wall` push a button along y from the
//! front, `button-press-topdown` and `button-press-topdown-wall` push it down along z (metaworld
//! 3.1.1's `SawyerButtonPress*EnvV3` and their scripted policies).

use super::sawyer::{distance, Sawyer};
use super::task::{
    act, add, any_layout, f32_xyz, isclose, object, Obs, Task, TaskSpec, HAND_HIGH, HAND_LOW,
};
use anyhow::Result;

/// metaworld declares these tasks' initial hand position as float32.
const HAND_INIT: [f64; 3] = f32_xyz(0.0, 0.4, 0.2);

const fn button(
    name: &'static str,
    model: &'static str,
    low: &'static [f64],
    high: &'static [f64],
) -> TaskSpec {
    TaskSpec {
        name,
        model,
        hand_low: HAND_LOW,
        hand_high: HAND_HIGH,
        hand_init: HAND_INIT,
        layout_low: low,
        layout_high: high,
        goal_low: HAND_LOW,
        goal_high: HAND_HIGH,
        accept: any_layout,
    }
}

pub const PRESS: TaskSpec = button(
    "button-press",
    "sawyer_xyz/sawyer_button_press.xml",
    &[-0.1, 0.85, 0.115],
    &[0.1, 0.9, 0.115],
);
pub const PRESS_WALL: TaskSpec = button(
    "button-press-wall",
    "sawyer_xyz/sawyer_button_press_wall.xml",
    &[-0.05, 0.85, 0.1149],
    &[0.05, 0.9, 0.1151],
);
pub const TOPDOWN: TaskSpec = button(
    "button-press-topdown",
    "sawyer_xyz/sawyer_button_press_topdown.xml",
    &[-0.1, 0.8, 0.115],
    &[0.1, 0.9, 0.115],
);
pub const TOPDOWN_WALL: TaskSpec = button(
    "button-press-topdown-wall",
    "sawyer_xyz/sawyer_button_press_topdown_wall.xml",
    &[-0.1, 0.8, 0.115],
    &[0.1, 0.9, 0.115],
);

pub struct Button {
    spec: &'static TaskSpec,
    box_body: usize,
    button_body: usize,
    hole: usize,
}

impl Button {
    pub fn new(sawyer: &Sawyer, spec: &'static TaskSpec) -> Result<Button> {
        Ok(Button {
            spec,
            box_body: sawyer.body("box")?,
            button_body: sawyer.body("button")?,
            hole: sawyer.site("hole")?,
        })
    }

    fn topdown(&self) -> bool {
        self.spec.name.starts_with(TOPDOWN.name)
    }

    /// The axis the button travels along: y from the front, z from the top.
    fn axis(&self) -> usize {
        if self.topdown() {
            2
        } else {
            1
        }
    }
}

impl Task for Button {
    fn spec(&self) -> &'static TaskSpec {
        self.spec
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        sawyer.set_body_pos(self.box_body, layout);
        if self.topdown() {
            sawyer.forward();
        } else {
            // `_set_obj_xyz(0)`: the button joint is qpos[9].
            sawyer.set_joint(9, &[0.0], 9, 1);
        }
        Ok(sawyer.site_pos(self.hole))
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        let offset = if self.topdown() {
            [0.0, 0.0, 0.193]
        } else {
            [0.0, -0.193, 0.0]
        };
        object(
            add(&sawyer.body_pos(self.button_body), offset),
            sawyer.body_quat(self.button_body),
        )
    }

    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        let threshold = match self.spec.name {
            "button-press" => 0.02,
            "button-press-wall" => 0.03,
            _ => 0.024,
        };
        let a = self.axis();
        (target[a] - obs[4 + a]).abs() <= threshold
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let button = &obs[4..7];
        match self.spec.name {
            "button-press" => {
                // SawyerButtonPressV3Policy
                let mut to = add(button, [0.0, 0.0, -0.07]);
                if isclose(hand[0], to[0], 0.02) && isclose(hand[2], to[2], 0.02) {
                    to[1] += 0.02;
                } else {
                    to[1] = hand[1] - 0.1;
                }
                act(hand, to, 25.0, 0.0)
            }
            "button-press-wall" => {
                // SawyerButtonPressWallV3Policy
                let b = add(button, [0.0, 0.0, 0.04]);
                let (to, grab) = if (hand[0] - b[0]).abs() > 0.02 {
                    ([b[0], hand[1], 0.3], 1.0)
                } else if b[1] - hand[1] > 0.09 {
                    ([b[0], b[1], 0.3], 1.0)
                } else if (hand[2] - b[2]).abs() > 0.02 {
                    (add(&b, [0.0, -0.05, 0.0]), 1.0)
                } else {
                    (add(&b, [0.0, -0.02, 0.0]), -1.0)
                };
                act(hand, to, 15.0, grab)
            }
            _ => {
                // SawyerButtonPressTopdown(Wall)V3Policy
                let (b, grab) = if self.spec.name == TOPDOWN.name {
                    (add(button, [0.0; 3]), 1.0)
                } else {
                    (add(button, [0.0, -0.06, 0.0]), -1.0)
                };
                let to = if distance(&hand[..2], &b[..2]) > 0.04 {
                    add(&b, [0.0, 0.0, 0.1])
                } else {
                    b
                };
                act(hand, to, 25.0, grab)
            }
        }
    }
}
