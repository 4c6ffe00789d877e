//! The nightstand drawer: `drawer-open` pulls it out by its handle, `drawer-close` pushes it in
//! (metaworld 3.1.1's `SawyerDrawer*EnvV3` and their scripted policies).

use super::sawyer::{distance, Sawyer};
use super::task::{
    act, add, any_layout, f32_xyz, object, Obs, Task, TaskSpec, HAND_HIGH, HAND_LOW,
};
use anyhow::Result;

const fn drawer(name: &'static str) -> TaskSpec {
    TaskSpec {
        name,
        model: "sawyer_xyz/sawyer_drawer.xml",
        hand_low: HAND_LOW,
        hand_high: HAND_HIGH,
        // metaworld declares it as float32.
        hand_init: f32_xyz(0.0, 0.6, 0.2),
        layout_low: &[-0.1, 0.9, 0.0],
        layout_high: &[0.1, 0.9, 0.0],
        goal_low: HAND_LOW,
        goal_high: HAND_HIGH,
        accept: any_layout,
    }
}

pub const OPEN: TaskSpec = drawer("drawer-open");
pub const CLOSE: TaskSpec = drawer("drawer-close");
/// How far the drawer travels: opening pulls it 0.2, closing starts it 0.15 out.
const OPEN_TRAVEL: f64 = 0.2;
const CLOSE_TRAVEL: f64 = 0.15;

pub struct Drawer {
    spec: &'static TaskSpec,
    drawer: usize,
    link: usize,
    goal_site: usize,
}

impl Drawer {
    pub fn new(sawyer: &Sawyer, spec: &'static TaskSpec) -> Result<Drawer> {
        Ok(Drawer {
            spec,
            drawer: sawyer.body("drawer")?,
            link: sawyer.body("drawer_link")?,
            goal_site: sawyer.site("goal")?,
        })
    }

    fn opens(&self) -> bool {
        self.spec.name == OPEN.name
    }
}

impl Task for Drawer {
    fn spec(&self) -> &'static TaskSpec {
        self.spec
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        sawyer.set_body_pos(self.drawer, layout);
        let target = if self.opens() {
            add(layout, [0.0, -0.16 - OPEN_TRAVEL, 0.09])
        } else {
            let target = add(layout, [0.0, -0.16, 0.09]);
            // The drawer's slide joint is qpos[9]; metaworld keeps qvel as it is.
            sawyer.set_joint(9, &[-CLOSE_TRAVEL], 9, 0);
            target
        };
        sawyer.set_site_pos(self.goal_site, &target);
        Ok(target)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        let link = sawyer.body_pos(self.link);
        if self.opens() {
            object(add(&link, [0.0, -0.16, 0.0]), sawyer.body_quat(self.link))
        } else {
            object(add(&link, [0.0, -0.16, 0.05]), [0.0; 4])
        }
    }

    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        // drawer-close compares with metaworld's base TARGET_RADIUS (0.05) + 0.015.
        let threshold = if self.opens() { 0.03 } else { 0.065 };
        distance(&obs[4..7], target) <= threshold
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let d = add(&obs[4..7], [0.0, 0.0, -0.02]);
        if self.opens() {
            // SawyerDrawerOpenV3Policy
            let (to, p) = if distance(&hand[..2], &d[..2]) > 0.06 {
                (add(&d, [0.0, 0.0, 0.3]), 4.0)
            } else if (hand[2] - d[2]).abs() > 0.04 {
                (d, 4.0)
            } else {
                (add(&d, [0.0, -0.06, 0.0]), 50.0)
            };
            act(hand, to, p, -1.0)
        } else {
            // SawyerDrawerCloseV3Policy
            let to = if hand[1] > d[1] {
                if hand[2] < d[2] + 0.23 {
                    [hand[0], hand[1], d[2] + 0.5]
                } else {
                    add(&d, [0.0, -0.075, 0.23])
                }
            } else if (hand[2] - d[2]).abs() > 0.04 {
                add(&d, [0.0, -0.075, 0.0])
            } else {
                d
            };
            act(hand, to, 25.0, 1.0)
        }
    }
}
