//! The coffee machine and its mug: `coffee-button` presses the machine's button, `coffee-pull`
//! drags the mug out from under the spout and `coffee-push` pushes it in (metaworld 3.1.1's
//! `SawyerCoffee*EnvV3` and their scripted policies).

use super::rotation::matrix_to_quat;
use super::sawyer::{distance, Sawyer};
use super::task::{
    act, add, any_layout, goal_far_from_object, object, within, xyz, Obs, Task, TaskSpec,
    HAND_HIGH, HAND_LOW,
};
use anyhow::Result;

/// The mug sits 22 cm in front of the machine; the button is 30 cm up.
const MUG_OFFSET: [f64; 3] = [0.0, -0.22, 0.0];
/// How far the button travels (`max_dist`).
const BUTTON_TRAVEL: f64 = 0.03;

const fn coffee(
    name: &'static str,
    (layout_low, layout_high): (&'static [f64], &'static [f64]),
    (goal_low, goal_high): ([f64; 3], [f64; 3]),
    accept: fn(&[f64]) -> bool,
) -> TaskSpec {
    TaskSpec {
        name,
        model: "sawyer_xyz/sawyer_coffee.xml",
        hand_low: HAND_LOW,
        hand_high: HAND_HIGH,
        hand_init: [0.0, 0.4, 0.2],
        layout_low,
        layout_high,
        goal_low,
        goal_high,
        accept,
    }
}

pub const BUTTON: TaskSpec = coffee(
    "coffee-button",
    (&[-0.1, 0.8, -0.001], &[0.1, 0.9, 0.001]),
    // The machine's reset range moved to where the pressed button ends up.
    (
        [-0.1 - 0.001, 0.8 + (-0.22 + BUTTON_TRAVEL), -0.001 + 0.299],
        [0.1 + 0.001, 0.9 + (-0.22 + BUTTON_TRAVEL), 0.001 + 0.301],
    ),
    any_layout,
);
/// Mug start xyz then mug goal xyz.
pub const PULL: TaskSpec = coffee(
    "coffee-pull",
    (
        &[-0.05, 0.7, -0.001, -0.1, 0.55, -0.001],
        &[0.05, 0.75, 0.001, 0.1, 0.65, 0.001],
    ),
    ([-0.1, 0.55, -0.001], [0.1, 0.65, 0.001]),
    goal_far_from_object,
);
pub const PUSH: TaskSpec = coffee(
    "coffee-push",
    (
        &[-0.1, 0.55, -0.001, -0.05, 0.7, -0.001],
        &[0.1, 0.65, 0.001, 0.05, 0.75, 0.001],
    ),
    ([-0.05, 0.7, -0.001], [0.05, 0.75, 0.001]),
    goal_far_from_object,
);

pub struct Coffee {
    spec: &'static TaskSpec,
    machine: usize,
    mug_body: usize,
    mug_geom: usize,
    button: usize,
    mug_goal: usize,
}

impl Coffee {
    pub fn new(sawyer: &Sawyer, spec: &'static TaskSpec) -> Result<Coffee> {
        Ok(Coffee {
            spec,
            machine: sawyer.body("coffee_machine")?,
            mug_body: sawyer.body("obj")?,
            mug_geom: sawyer.geom("mug")?,
            button: sawyer.site("buttonStart")?,
            mug_goal: sawyer.site("mug_goal")?,
        })
    }

    fn presses(&self) -> bool {
        self.spec.name == BUTTON.name
    }

    /// metaworld's `_set_obj_xyz` for the coffee tasks writes the mug position into qpos[0:3]
    /// (the arm's first joints, not the mug's) and zeroes the mug's velocity.
    fn set_mug(sawyer: &mut Sawyer, pos: &[f64; 3]) {
        sawyer.set_joint(0, pos, 9, 6);
    }
}

impl Task for Coffee {
    fn spec(&self) -> &'static TaskSpec {
        self.spec
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        if self.presses() {
            sawyer.set_body_pos(self.machine, layout);
            Self::set_mug(sawyer, &add(layout, MUG_OFFSET));
            return Ok(add(layout, [0.0, -0.22 + BUTTON_TRAVEL, 0.3]));
        }
        let (mug, goal) = (xyz(layout), xyz(&layout[3..]));
        Self::set_mug(sawyer, &mug);
        // The machine stands behind the mug's start when pulling, behind its goal when pushing.
        let under = if self.spec.name == PULL.name {
            mug
        } else {
            goal
        };
        sawyer.set_body_pos(self.machine, &add(&under, [0.0, 0.22, 0.0]));
        sawyer.set_site_pos(self.mug_goal, &goal);
        Ok(goal)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        if self.presses() {
            object(sawyer.site_pos(self.button), [1.0, 0.0, 0.0, 0.0])
        } else {
            object(
                sawyer.body_pos(self.mug_body),
                matrix_to_quat(&sawyer.geom_mat(self.mug_geom)),
            )
        }
    }

    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        if self.presses() {
            (target[1] - obs[5]).abs() <= 0.02
        } else {
            distance(&obs[4..7], target) <= 0.07
        }
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        if self.presses() {
            // SawyerCoffeeButtonV3Policy
            let b = add(&obs[4..7], [0.0, 0.0, -0.07]);
            let off_line = distance(&[hand[0], hand[2]], &[b[0], b[2]]) > 0.02;
            let to = if off_line {
                [b[0], hand[1], b[2]]
            } else {
                add(&b, [0.0, 0.2, 0.0])
            };
            return act(hand, to, 10.0, -1.0);
        }
        let pulls = self.spec.name == PULL.name;
        let mug = add(&obs[4..7], [if pulls { -0.005 } else { 0.01 }, 0.0, 0.05]);
        let to = if distance(&hand[..2], &mug[..2]) > 0.06 {
            add(&mug, [0.0, 0.0, if pulls { 0.15 } else { 0.2 }])
        } else if (hand[2] - mug[2]).abs() > 0.02 {
            mug
        } else if pulls {
            xyz(&obs[36..39])
        } else {
            [obs[36], obs[37], 0.1]
        };
        let held = add(&obs[4..7], [0.01, 0.0, 0.05]);
        let grab = if !within(hand, &held, 0.06, 0.1) {
            -1.0
        } else if pulls {
            0.7
        } else {
            0.5
        };
        act(hand, to, 10.0, grab)
    }
}
