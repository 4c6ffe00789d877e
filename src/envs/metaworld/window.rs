//! The sliding window: `window-open` and `window-close` slide it along x by its handle
//! (metaworld 3.1.1's `SawyerWindow*EnvV3` and their scripted policies).

use super::sawyer::{distance, Sawyer};
use super::task::{
    act, add, any_layout, f32_xyz, object, xyz, Obs, Task, TaskSpec, HAND_HIGH, HAND_LOW,
};
use anyhow::Result;

const fn window(name: &'static str, low: &'static [f64], high: &'static [f64]) -> TaskSpec {
    TaskSpec {
        name,
        model: "sawyer_xyz/sawyer_window_horizontal.xml",
        hand_low: HAND_LOW,
        hand_high: HAND_HIGH,
        // metaworld declares it as float32.
        hand_init: f32_xyz(0.0, 0.4, 0.2),
        layout_low: low,
        layout_high: high,
        goal_low: HAND_LOW,
        goal_high: HAND_HIGH,
        accept: any_layout,
    }
}

pub const OPEN: TaskSpec = window("window-open", &[-0.1, 0.7, 0.16], &[0.1, 0.9, 0.16]);
pub const CLOSE: TaskSpec = window("window-close", &[0.0, 0.75, 0.2], &[0.0, 0.9, 0.2]);

pub struct Window {
    spec: &'static TaskSpec,
    window: usize,
    handle: usize,
    slide_qpos: usize,
    goal_site: usize,
}

impl Window {
    pub fn new(sawyer: &Sawyer, spec: &'static TaskSpec) -> Result<Window> {
        let handle = if spec.name == OPEN.name {
            "handleOpenStart"
        } else {
            "handleCloseStart"
        };
        Ok(Window {
            spec,
            window: sawyer.body("window")?,
            handle: sawyer.site(handle)?,
            slide_qpos: sawyer.joint("window_slide")?.0,
            goal_site: sawyer.site("goal")?,
        })
    }

    fn opens(&self) -> bool {
        self.spec.name == OPEN.name
    }
}

impl Task for Window {
    fn spec(&self) -> &'static TaskSpec {
        self.spec
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        let (target, slide) = if self.opens() {
            (add(layout, [0.2, 0.0, 0.0]), 0.0)
        } else {
            (xyz(layout), 0.2)
        };
        sawyer.set_body_pos(self.window, layout);
        sawyer.write_qpos(self.slide_qpos, slide);
        sawyer.set_site_pos(self.goal_site, &target);
        Ok(target)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        object(sawyer.site_pos(self.handle), [0.0; 4])
    }

    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        (obs[4] - target[0]).abs() <= 0.05
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let (dx, lift) = if self.opens() {
            (-0.03, 0.3)
        } else {
            (0.03, 0.25)
        };
        let w = add(&obs[4..7], [dx, -0.03, -0.08]);
        let to = if distance(&hand[..2], &w[..2]) > 0.04 {
            add(&w, [0.0, 0.0, lift])
        } else if (hand[2] - w[2]).abs() > 0.02 {
            w
        } else {
            add(&w, [if self.opens() { 0.1 } else { -0.1 }, 0.0, 0.0])
        };
        act(hand, to, 25.0, 1.0)
    }
}
