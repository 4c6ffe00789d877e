//! The sliding window: `window-open` and `window-close` slide it along x by its handle
//! (metaworld 3.1.1's `SawyerWindow*EnvV3` and their scripted policies).

use super::sawyer::{distance, Sawyer};
use super::task::{add, any_layout, toward, xyz, Obs, Task, TaskSpec};
use anyhow::Result;

const HAND_LOW: [f64; 3] = [-0.5, 0.40, 0.05];
const HAND_HIGH: [f64; 3] = [0.5, 1.0, 0.5];

const fn window(name: &'static str, low: &'static [f64], high: &'static [f64]) -> TaskSpec {
    TaskSpec {
        name,
        model: "sawyer_xyz/sawyer_window_horizontal.xml",
        hand_low: HAND_LOW,
        hand_high: HAND_HIGH,
        // metaworld declares it as float32.
        hand_init: [0.0, 0.4_f32 as f64, 0.2_f32 as f64],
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
        let mut out = sawyer.site_pos(self.handle).to_vec();
        out.extend([0.0; 4]);
        out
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
        let [x, y, z] = toward(hand, to, 25.0);
        [x, y, z, 1.0]
    }
}
