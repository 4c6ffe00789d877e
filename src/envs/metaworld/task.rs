//! What differs between Meta-World tasks: reset ranges, object placement, the objects observed,
//! the success test and the scripted expert (metaworld 3.1.1's `Sawyer*EnvV3` and
//! `Sawyer*V3Policy` classes).

use super::sawyer::Sawyer;
use anyhow::Result;

/// The 39-d observation: hand xyz, gripper opening, two object slots (pos + quat xyzw), the same
/// 18 values one step earlier, and the goal.
pub type Obs = [f64; 39];

/// A task's constants, as its metaworld constructor sets them.
pub struct TaskSpec {
    /// The metaworld name without the version suffix, e.g. "pick-place".
    pub name: &'static str,
    /// The model file under `metaworld/assets/`.
    pub model: &'static str,
    /// The hand's (and the mocap's) reachable box.
    pub hand_low: [f64; 3],
    pub hand_high: [f64; 3],
    /// `hand_init_pos`: where `_reset_hand` holds the hand before jitter.
    pub hand_init: [f64; 3],
    /// `_random_reset_space`: the layout vector (object and/or goal positions) a context fixes.
    pub layout_low: &'static [f64],
    pub layout_high: &'static [f64],
    /// `goal_space`: the bounds the observation's goal is clipped to.
    pub goal_low: [f64; 3],
    pub goal_high: [f64; 3],
    /// Whether a drawn layout is kept (pick-place redraws goals too close to the object).
    pub accept: fn(&[f64]) -> bool,
}

/// The hand box most tasks share (`hand_low`, `hand_high`).
pub const HAND_LOW: [f64; 3] = [-0.5, 0.40, 0.05];
pub const HAND_HIGH: [f64; 3] = [0.5, 1.0, 0.5];

/// A position metaworld declares as float32 (many initial hand positions), kept at that rounding.
pub const fn f32_xyz(x: f32, y: f32, z: f32) -> [f64; 3] {
    [x as f64, y as f64, z as f64]
}

pub fn any_layout(_: &[f64]) -> bool {
    true
}

/// For layouts of object xyz then goal xyz: `reset_model` redraws until the goal is at least 15 cm
/// (in xy) from the object.
pub fn goal_far_from_object(layout: &[f64]) -> bool {
    any_layout_apart(layout, 0.15)
}

/// Whether a layout's two xyz points are at least `gap` apart in xy.
pub fn any_layout_apart(layout: &[f64], gap: f64) -> bool {
    super::sawyer::distance(&layout[..2], &layout[3..5]) >= gap
}

pub trait Task: Send {
    fn spec(&self) -> &'static TaskSpec;
    /// `reset_model` after `_reset_hand`: place the objects for `layout`, return the target.
    fn place(&mut self, sawyer: &mut Sawyer, layout: &[f64]) -> Result<[f64; 3]>;
    /// `_get_pos_objects` and `_get_quat_objects`, interleaved per object (7 values each).
    fn objects(&self, sawyer: &Sawyer) -> Vec<f64>;
    /// `evaluate_state(...)["success"]` on the (clipped) observation; some tasks also read the
    /// simulator (the fingers' centre, a joint).
    fn success(&self, sawyer: &Sawyer, obs: &Obs, target: &[f64; 3]) -> bool;
    /// For a task whose target is a live view of the simulation (basketball keeps a reference to
    /// a site's world position, not a copy): the target after a step.
    fn live_target(&self, _: &Sawyer) -> Option<[f64; 3]> {
        None
    }
    /// The scripted policy's action for an observation, before clipping.
    fn expert(&self, obs: &Obs) -> [f64; 4];
}

/// The policies' `move`: a P controller towards `to`.
pub fn toward(from: &[f64], to: [f64; 3], p: f64) -> [f64; 3] {
    [0, 1, 2].map(|i| p * (to[i] - from[i]))
}

/// An object's observation slot: its position, then its quaternion.
pub fn object(pos: [f64; 3], quat: impl IntoIterator<Item = f64>) -> Vec<f64> {
    pos.into_iter().chain(quat).collect()
}

/// The policies' grip test: `hand` within `xy` of `p` horizontally and within `z` vertically.
pub fn within(hand: &[f64], p: &[f64], xy: f64, z: f64) -> bool {
    super::sawyer::distance(&hand[..2], &p[..2]) <= xy && (hand[2] - p[2]).abs() <= z
}

/// A scripted policy's action: move towards `to` with gain `p`, gripper effort `grab`.
pub fn act(from: &[f64], to: [f64; 3], p: f64, grab: f64) -> [f64; 4] {
    let [x, y, z] = toward(from, to, p);
    [x, y, z, grab]
}

pub fn add(a: &[f64], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub fn xyz(v: &[f64]) -> [f64; 3] {
    [v[0], v[1], v[2]]
}

/// `np.isclose(a, b, atol)` with NumPy's default relative tolerance, for the policies' tests.
pub fn isclose(a: f64, b: f64, atol: f64) -> bool {
    (a - b).abs() <= atol + 1e-5 * b.abs()
}
