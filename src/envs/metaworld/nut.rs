//! The round nut and its peg: `assembly` puts the nut onto the peg and `disassemble` lifts it
//! off (metaworld 3.1.1's `SawyerNutAssemblyEnvV3`, `SawyerNutDisassembleEnvV3` and their
//! scripted policies).

use super::sawyer::{distance, Sawyer};
use super::task::{
    act, add, any_layout_apart, f32_xyz, object, xyz, Obs, Task, TaskSpec, HAND_HIGH, HAND_LOW,
};
use anyhow::Result;

pub const ASSEMBLY: TaskSpec = TaskSpec {
    name: "assembly",
    model: "sawyer_xyz/sawyer_assembly_peg.xml",
    hand_low: HAND_LOW,
    hand_high: HAND_HIGH,
    hand_init: f32_xyz(0.0, 0.6, 0.2),
    // Nut xyz then the peg's top.
    layout_low: &[0.0, 0.6, 0.02, -0.1, 0.75, 0.1],
    layout_high: &[0.0, 0.6, 0.02, 0.1, 0.85, 0.1],
    goal_low: [-0.1, 0.75, 0.1],
    goal_high: [0.1, 0.85, 0.1],
    accept: peg_away_from_nut,
};
pub const DISASSEMBLE: TaskSpec = TaskSpec {
    name: "disassemble",
    model: "sawyer_xyz/sawyer_assembly_peg.xml",
    hand_low: HAND_LOW,
    hand_high: HAND_HIGH,
    hand_init: f32_xyz(0.0, 0.4, 0.2),
    // The nut (on its peg) xyz then a goal that reset ignores: the target is above the nut.
    layout_low: &[0.0, 0.6, 0.025, -0.1, 0.6, 0.1699],
    layout_high: &[0.1, 0.75, 0.02501, 0.1, 0.75, 0.1701],
    goal_low: [-0.1, 0.6, 0.1699 + 0.005],
    goal_high: [0.1, 0.75, 0.1701 + 0.005],
    accept: peg_away_from_nut,
};

/// `reset_model` redraws until the two layout points are at least 10 cm apart in xy.
fn peg_away_from_nut(layout: &[f64]) -> bool {
    any_layout_apart(layout, 0.1)
}

pub struct Nut {
    spec: &'static TaskSpec,
    nut: usize,
    handle: usize,
    centre: usize,
    peg: usize,
    peg_top: usize,
}

impl Nut {
    pub fn new(sawyer: &Sawyer, spec: &'static TaskSpec) -> Result<Nut> {
        Ok(Nut {
            spec,
            nut: sawyer.body("RoundNut")?,
            handle: sawyer.site("RoundNut-8")?,
            centre: sawyer.site("RoundNut")?,
            peg: sawyer.body("peg")?,
            peg_top: sawyer.site("pegTop")?,
        })
    }

    fn assembles(&self) -> bool {
        self.spec.name == ASSEMBLY.name
    }
}

impl Task for Nut {
    fn spec(&self) -> &'static TaskSpec {
        self.spec
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        let nut = xyz(layout);
        if self.assembles() {
            let target = xyz(&layout[3..]);
            sawyer.set_object_xyz(&nut);
            sawyer.set_body_pos(self.peg, &add(&target, [0.0, 0.0, -0.05]));
            sawyer.set_site_pos(self.peg_top, &target);
            Ok(target)
        } else {
            sawyer.set_body_pos(self.peg, &add(&nut, [0.0, 0.0, 0.03]));
            sawyer.set_site_pos(self.peg_top, &add(&nut, [0.0, 0.0, 0.08]));
            sawyer.forward();
            sawyer.set_object_xyz(&nut);
            Ok(add(&nut, [0.0, 0.0, 0.15]))
        }
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        object(sawyer.site_pos(self.handle), sawyer.body_quat(self.nut))
    }

    /// Assembly: the nut's centre within 2 cm of the peg in xy and below its top. Disassembly:
    /// the handle lifted above the target.
    fn success(&self, sawyer: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        if self.assembles() {
            let centre = sawyer.site_pos(self.centre);
            distance(&target[..2], &centre[..2]) < 0.02 && target[2] - centre[2] > 0.0
        } else {
            obs[6] > target[2]
        }
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        if self.assembles() {
            // SawyerAssemblyV3Policy
            let wrench = add(&obs[4..7], [-0.02, 0.0, 0.0]);
            let peg = add(&obs[36..39], [0.12, 0.0, 0.14]);
            let to = if distance(&hand[..2], &wrench[..2]) > 0.02 {
                add(&wrench, [0.0, 0.0, 0.1])
            } else if distance(&hand[..2], &peg[..2]) <= 0.02 {
                add(&peg, [0.0, 0.0, -0.2])
            } else if (hand[2] - wrench[2]).abs() > 0.05 {
                add(&wrench, [0.0, 0.0, 0.03])
            } else if (hand[2] - peg[2]).abs() > 0.04 {
                [hand[0], hand[1], peg[2]]
            } else {
                peg
            };
            let far = distance(&hand[..2], &wrench[..2]) > 0.02;
            let grab = if far || (hand[2] - wrench[2]).abs() > 0.12 {
                0.0
            } else {
                0.6
            };
            act(hand, to, 10.0, grab)
        } else {
            // SawyerDisassembleV3Policy
            let wrench = add(&obs[4..7], [-0.02, 0.0, 0.01]);
            let far = distance(&hand[..2], &wrench[..2]) > 0.02;
            let to = if far {
                add(&wrench, [0.0, 0.0, 0.1])
            } else if (hand[2] - wrench[2]).abs() > 0.03 {
                wrench
            } else {
                add(hand, [0.0, 0.0, 0.1])
            };
            let grab = if far || (hand[2] - wrench[2]).abs() > 0.07 {
                0.0
            } else {
                0.8
            };
            act(hand, to, 10.0, grab)
        }
    }
}
