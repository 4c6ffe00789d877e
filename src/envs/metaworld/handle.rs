//! The spring-loaded handle: `handle-press` pushes it down and `handle-pull` lifts it, each from
//! the front or from the side (`-side`) (metaworld 3.1.1's `SawyerHandle*EnvV3` and their
//! scripted policies).

use super::sawyer::{distance, Sawyer};
use super::task::{act, add, any_layout, object, xyz, Obs, Task, TaskSpec, HAND_HIGH, HAND_LOW};
use anyhow::Result;

const FRONT_LOW: &[f64] = &[-0.1, 0.8, -0.001];
const FRONT_HIGH: &[f64] = &[0.1, 0.9, 0.001];

const fn handle(
    name: &'static str,
    model: &'static str,
    (layout_low, layout_high): (&'static [f64], &'static [f64]),
    (goal_low, goal_high): ([f64; 3], [f64; 3]),
) -> TaskSpec {
    TaskSpec {
        name,
        model,
        hand_low: HAND_LOW,
        hand_high: HAND_HIGH,
        hand_init: [0.0, 0.6, 0.2],
        layout_low,
        layout_high,
        goal_low,
        goal_high,
        accept: any_layout,
    }
}

pub const PRESS: TaskSpec = handle(
    "handle-press",
    "sawyer_xyz/sawyer_handle_press.xml",
    (FRONT_LOW, FRONT_HIGH),
    ([-0.1, 0.55, 0.04], [0.1, 0.70, 0.08]),
);
pub const PRESS_SIDE: TaskSpec = handle(
    "handle-press-side",
    "sawyer_xyz/sawyer_handle_press_sideways.xml",
    (&[-0.35, 0.65, -0.001], &[-0.25, 0.75, 0.001]),
    (HAND_LOW, HAND_HIGH),
);
pub const PULL: TaskSpec = handle(
    "handle-pull",
    "sawyer_xyz/sawyer_handle_press.xml",
    (FRONT_LOW, FRONT_HIGH),
    ([-0.1, 0.55, 0.04], [0.1, 0.70, 0.18]),
);
pub const PULL_SIDE: TaskSpec = handle(
    "handle-pull-side",
    "sawyer_xyz/sawyer_handle_press_sideways.xml",
    (&[-0.35, 0.65, 0.0], &[-0.25, 0.75, 0.0]),
    (HAND_LOW, HAND_HIGH),
);

pub struct Handle {
    spec: &'static TaskSpec,
    box_body: usize,
    /// The site observed as the handle.
    grip: usize,
    goal: usize,
}

impl Handle {
    pub fn new(sawyer: &Sawyer, spec: &'static TaskSpec) -> Result<Handle> {
        let (grip, goal) = match spec.name {
            "handle-press" | "handle-press-side" => ("handleStart", "goalPress"),
            "handle-pull" => ("handleRight", "goalPull"),
            _ => ("handleCenter", "goalPull"),
        };
        Ok(Handle {
            spec,
            box_body: sawyer.body("box")?,
            grip: sawyer.site(grip)?,
            goal: sawyer.site(goal)?,
        })
    }

    fn presses(&self) -> bool {
        self.spec.name.starts_with(PRESS.name)
    }
}

impl Task for Handle {
    fn spec(&self) -> &'static TaskSpec {
        self.spec
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        sawyer.set_body_pos(self.box_body, layout);
        // The handle's slide joint is qpos[9]: pressing starts it up, pulling down.
        let start = if self.presses() { -0.001 } else { -0.1 };
        sawyer.set_joint(9, &[start], 9, 1);
        Ok(sawyer.site_pos(self.goal))
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        object(sawyer.site_pos(self.grip), [0.0; 4])
    }

    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        match self.spec.name {
            "handle-press" | "handle-press-side" => (obs[6] - target[2]).abs() <= 0.02,
            "handle-pull" => (target[2] - obs[6]).abs() <= 0.05,
            _ => distance(&obs[4..7], target) <= 0.08,
        }
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let (to, grab) = match self.spec.name {
            "handle-press" | "handle-press-side" => {
                let (offset, grab) = if self.spec.name == PRESS.name {
                    ([0.0, -0.02, 0.0], -1.0)
                } else {
                    ([0.0; 3], 1.0)
                };
                let h = add(&obs[4..7], offset);
                let to = if distance(&hand[..2], &h[..2]) > 0.02 {
                    add(&h, [0.0, 0.0, 0.2])
                } else {
                    add(&h, [0.0, 0.0, -0.5])
                };
                (to, grab)
            }
            "handle-pull" => {
                let h = add(&obs[4..7], [0.0, -0.04, 0.0]);
                let to = if distance(&hand[..2], &h[..2]) > 0.02 {
                    h
                } else if (hand[2] - h[2]).abs() > 0.02 {
                    // metaworld returns the scalar h[2] here, which NumPy broadcasts.
                    [h[2]; 3]
                } else {
                    add(&h, [0.0, 0.0, 0.1])
                };
                (to, 1.0)
            }
            _ => {
                let h = xyz(&obs[4..7]);
                let far = distance(&hand[..2], &h[..2]) > 0.04;
                let to = if far {
                    add(&h, [0.0, 0.0, 0.1])
                } else if (hand[2] - h[2]).abs() > 0.03 {
                    h
                } else {
                    add(&h, [0.0, 0.0, 1.0])
                };
                let grab = if far || (hand[2] - h[2]).abs() > 0.04 {
                    0.0
                } else {
                    0.6
                };
                (to, grab)
            }
        };
        act(hand, to, 25.0, grab)
    }
}
