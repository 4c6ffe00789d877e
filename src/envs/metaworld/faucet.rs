//! The faucet: `faucet-open` and `faucet-close` turn its handle one way or the other
//! (metaworld 3.1.1's `SawyerFaucet*EnvV3` and their scripted policies).

use super::sawyer::{distance, Sawyer};
use super::task::{act, add, any_layout, object, Obs, Task, TaskSpec, HAND_HIGH};
use anyhow::Result;

const HAND_LOW: [f64; 3] = [-0.5, 0.40, -0.15];
const HANDLE_LENGTH: f64 = 0.175;

const fn faucet(name: &'static str, low: &'static [f64], high: &'static [f64]) -> TaskSpec {
    TaskSpec {
        name,
        model: "sawyer_xyz/sawyer_faucet.xml",
        hand_low: HAND_LOW,
        hand_high: HAND_HIGH,
        hand_init: [0.0, 0.4, 0.2],
        layout_low: low,
        layout_high: high,
        goal_low: HAND_LOW,
        goal_high: HAND_HIGH,
        accept: any_layout,
    }
}

pub const OPEN: TaskSpec = faucet("faucet-open", &[-0.05, 0.8, 0.0], &[0.05, 0.85, 0.0]);
pub const CLOSE: TaskSpec = faucet("faucet-close", &[-0.1, 0.8, 0.0], &[0.1, 0.85, 0.0]);

pub struct Faucet {
    spec: &'static TaskSpec,
    base: usize,
    handle: usize,
    goal_site: usize,
}

impl Faucet {
    pub fn new(sawyer: &Sawyer, spec: &'static TaskSpec) -> Result<Faucet> {
        let (handle, goal) = if spec.name == OPEN.name {
            ("handleStartOpen", "goal_open")
        } else {
            ("handleStartClose", "goal_close")
        };
        Ok(Faucet {
            spec,
            base: sawyer.body("faucetBase")?,
            handle: sawyer.site(handle)?,
            goal_site: sawyer.site(goal)?,
        })
    }

    fn opens(&self) -> bool {
        self.spec.name == OPEN.name
    }

    /// +1 when opening (the handle turns towards +x), -1 when closing.
    fn sign(&self) -> f64 {
        if self.opens() {
            1.0
        } else {
            -1.0
        }
    }
}

impl Task for Faucet {
    fn spec(&self) -> &'static TaskSpec {
        self.spec
    }

    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]> {
        sawyer.set_body_pos(self.base, layout);
        let target = add(layout, [self.sign() * HANDLE_LENGTH, 0.0, 0.125]);
        if !self.opens() {
            sawyer.forward();
        }
        sawyer.set_site_pos(self.goal_site, &target);
        Ok(target)
    }

    fn objects(&self, sawyer: &Sawyer) -> Vec<f64> {
        object(
            add(&sawyer.site_pos(self.handle), [0.0, 0.0, -0.01]),
            sawyer.body_quat(self.base),
        )
    }

    fn success(&self, _: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool {
        // faucet-open measures from a point offset from the handle, as its policy aims.
        let handle = if self.opens() {
            add(&obs[4..7], [-0.04, 0.0, 0.03])
        } else {
            add(&obs[4..7], [0.0; 3])
        };
        distance(&handle, target) <= 0.07
    }

    fn expert(&self, obs: &Obs) -> [f64; 4] {
        let hand = &obs[0..3];
        let f = add(&obs[4..7], [-self.sign() * 0.04, 0.0, 0.03]);
        let to = if distance(&hand[..2], &f[..2]) > 0.04 {
            add(&f, [0.0, 0.0, 0.1])
        } else if (hand[2] - f[2]).abs() > 0.04 {
            f
        } else {
            add(&f, [self.sign() * 0.1, 0.05, 0.0])
        };
        act(hand, to, 25.0, 1.0)
    }
}
