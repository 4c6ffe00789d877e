//! `box-close`: put the lid on the box (metaworld 3.1.1's `SawyerBoxCloseEnvV3` and its scripted
//! policy).

use super::sawyer::{distance, Sawyer, FRAME_SKIP};
use super::task::{
    act, any_layout_apart, f32_xyz, object, within, xyz, Obs, Task, TaskSpec, HAND_HIGH, HAND_LOW,
};
use anyhow::Result;

pub const SPEC: TaskSpec = TaskSpec {
    name: "box-close",
    model: "sawyer_xyz/sawyer_box.xml",
    hand_low: HAND_LOW,
    hand_high: HAND_HIGH,
    // metaworld declares it as float32.
    hand_init: f32_xyz(0.0, 0.6, 0.2),
    // Lid xyz then box xyz.
    layout_low: &[-0.05, 0.5, 0.02, -0.1, 0.7, 0.133],
    layout_high: &[0.05, 0.55, 0.02, 0.1, 0.8, 0.133],
    goal_low: [-0.1, 0.7, 0.133],
    goal_high: [0.1, 0.8, 0.133],
    accept: box_far_from_lid,
};
/// The lid's height: `obj_init_pos`'s float32 0.02, whatever the layout says.
const LID_Z: f64 = 0.02_f32 as f64;

/// `reset_model` redraws until the box is at least 25 cm (in xy) from the lid.
fn box_far_from_lid(layout: &[f64]) -> bool {
    any_layout_apart(layout, 0.25)
}

pub struct BoxClose {
    box_body: usize,
    lid: usize,
    goal_site: usize,
}

impl BoxClose {
    pub fn new(sawyer: &Sawyer) -> Result<BoxClose> {
        Ok(BoxClose {
            box_body: sawyer.body("boxbody")?,
            lid: sawyer.body("top_link")?,
            goal_site: sawyer.site("goal")?,
        })
    }
}

impl Task for BoxClose {
    fn spec(&self) -> &'static TaskSpec {
        &SPEC
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        let target = xyz(&layout[3..]);
        let box_z = sawyer.body_pos(self.box_body)[2];
        sawyer.set_body_pos(self.box_body, &[target[0], target[1], box_z]);
        // metaworld lets the box settle for a control step's physics before placing the lid.
        sawyer.step_physics(FRAME_SKIP);
        sawyer.set_object_xyz(&[layout[0], layout[1], LID_Z]);
        sawyer.set_site_pos(self.goal_site, &target);
        Ok(target)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        object(sawyer.body_pos(self.lid), sawyer.body_quat(self.lid))
    }

    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        distance(&obs[4..7], target) < 0.08
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let lid = [obs[4], obs[5], obs[6] + 0.02];
        let box_top = [obs[36], obs[37], 0.15];
        let to = if distance(&hand[..2], &lid[..2]) > 0.01 {
            [lid[0], lid[1], 0.2]
        } else if (hand[2] - lid[2]).abs() > 0.05 {
            lid
        } else if (hand[2] - box_top[2]).abs() > 0.04 {
            [hand[0], hand[1], box_top[2]]
        } else {
            box_top
        };
        let grab = if !within(hand, &lid, 0.01, 0.13) {
            0.5
        } else {
            1.0
        };
        act(hand, to, 25.0, grab)
    }
}
