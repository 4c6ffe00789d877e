//! The stick and the thermos: `stick-pull` hooks the thermos's handle with the stick and pulls
//! it, `stick-push` pushes the thermos with the stick (metaworld 3.1.1's `SawyerStickPullEnvV3`,
//! `SawyerStickPushEnvV3` and their scripted policies).

use super::rotation::matrix_to_quat;
use super::sawyer::{distance, Sawyer};
use super::task::{act, add, any_layout_apart, within, Obs, Task, TaskSpec, HAND_HIGH, HAND_LOW};
use anyhow::Result;

/// The stick's height: `stick_init_pos`'s 0.02, whatever the layout says.
const STICK_Z: f64 = 0.02;

/// Stick xyz then goal xyz, for both tasks.
pub const PULL: TaskSpec = TaskSpec {
    name: "stick-pull",
    model: "sawyer_xyz/sawyer_stick_obj.xml",
    hand_low: [-0.5, 0.35, 0.05],
    hand_high: HAND_HIGH,
    hand_init: [0.0, 0.6, 0.2],
    layout_low: &[-0.1, 0.55, 0.0, 0.35, 0.45, 0.0199],
    layout_high: &[0.0, 0.65, 0.001, 0.45, 0.55, 0.0201],
    goal_low: [0.35, 0.45, 0.0199],
    goal_high: [0.45, 0.55, 0.0201],
    accept: goal_away_from_stick,
};
pub const PUSH: TaskSpec = TaskSpec {
    name: "stick-push",
    model: "sawyer_xyz/sawyer_stick_obj.xml",
    hand_low: HAND_LOW,
    hand_high: HAND_HIGH,
    hand_init: [0.0, 0.6, 0.2],
    layout_low: &[-0.08, 0.58, 0.0, 0.399, 0.55, 0.1319],
    layout_high: &[-0.03, 0.62, 0.001, 0.401, 0.6, 0.1321],
    goal_low: [0.399, 0.55, 0.1319],
    goal_high: [0.401, 0.6, 0.1321],
    accept: goal_away_from_stick,
};

/// `reset_model` redraws until the goal is at least 10 cm (in xy) from the stick.
fn goal_away_from_stick(layout: &[f64]) -> bool {
    any_layout_apart(layout, 0.1)
}

pub struct Stick {
    spec: &'static TaskSpec,
    stick: usize,
    stick_geom: usize,
    stick_end: usize,
    insertion: usize,
    goal_site: usize,
}

impl Stick {
    pub fn new(sawyer: &Sawyer, spec: &'static TaskSpec) -> Result<Stick> {
        Ok(Stick {
            spec,
            stick: sawyer.body("stick")?,
            stick_geom: sawyer.geom("objGeom")?,
            stick_end: sawyer.site("stick_end")?,
            insertion: sawyer.site("insertion")?,
            goal_site: sawyer.site("goal")?,
        })
    }

    fn pulls(&self) -> bool {
        self.spec.name == PULL.name
    }
}

impl Task for Stick {
    fn spec(&self) -> &'static TaskSpec {
        self.spec
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        // Pulling aims at the stick's height; pushing at the thermos's insertion point's, read
        // before anything moves.
        let z = if self.pulls() {
            STICK_Z
        } else {
            sawyer.site_pos(self.insertion)[2]
        };
        let target = [layout[3], layout[4], z];
        sawyer.set_object_xyz(&[layout[0], layout[1], STICK_Z]);
        // The thermos's two slide joints (qpos 16 and 17): pulling starts it 9 cm back.
        let thermos = if self.pulls() {
            [0.0, 0.09]
        } else {
            [0.0, 0.0]
        };
        sawyer.set_joint(16, &thermos, 16, 2);
        sawyer.set_site_pos(self.goal_site, &target);
        Ok(target)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        let mut out = sawyer.body_pos(self.stick).to_vec();
        out.extend(matrix_to_quat(&sawyer.body_mat(self.stick)));
        let insertion = sawyer.site_pos(self.insertion);
        if self.pulls() {
            out.extend(insertion);
        } else {
            out.extend(add(&insertion, [0.0, 0.09, 0.0]));
        }
        out.extend([0.0; 4]);
        out
    }

    /// Pull: the thermos's handle within 12 cm of the goal with the stick's end hooked in it.
    /// Push: the thermos within 12 cm of the goal while the fingers grip the lifted stick.
    fn success(&self, sawyer: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        let thermos = &obs[11..14];
        let near = distance(thermos, target) <= 0.12;
        if self.pulls() {
            let end = sawyer.site_pos(self.stick_end);
            let hooked = end[0] >= thermos[0]
                && (end[1] - thermos[1]).abs() <= 0.040
                && (end[2] - thermos[2]).abs() <= 0.060;
            near && hooked
        } else {
            let gripped =
                sawyer.touching(self.stick_geom) && obs[3] > 0.0 && obs[6] - 0.01 > STICK_Z;
            near && gripped
        }
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let (dx, thermos, goal, p) = if self.pulls() {
            (
                -0.015,
                add(&obs[11..14], [-0.015, 0.0, 0.03]),
                add(&obs[36..39], [-0.05, 0.0, 0.0]),
                25.0,
            )
        } else {
            (
                0.015,
                add(&obs[11..14], [0.0; 3]),
                add(&obs[36..39], [0.0, 0.0, 0.132]),
                10.0,
            )
        };
        let stick = add(&obs[4..7], [dx, 0.0, 0.03]);
        let to = if (stick[0] - thermos[0]).abs() <= 0.04 {
            goal
        } else if distance(&hand[..2], &stick[..2]) > 0.02 {
            add(&stick, [0.0, 0.0, 0.1])
        } else if (hand[2] - stick[2]).abs() > 0.02 {
            stick
        } else if (stick[1] - thermos[1]).abs() > 0.02 {
            [stick[0], thermos[1], stick[2]]
        } else if (stick[2] - thermos[2]).abs() > 0.02 {
            [stick[0], thermos[1], thermos[2]]
        } else {
            thermos
        };
        let grab = if !within(hand, &stick, 0.02, 0.1) {
            -1.0
        } else {
            0.7
        };
        act(hand, to, p, grab)
    }
}
