//! Meta-World (metaworld 3.1.1, goal-observable v3 tasks) in Rust, on the package's own XML
//! assets, with the reference's wrapper on top (docs/reference.md §1.2): hand jitter of ±5 cm and one
//! random action per reset, episodes of 250 steps, 120×120 crops of camera `corner2`.

mod basketball;
mod bin_picking;
mod box_close;
mod button;
mod coffee;
mod dial;
mod door;
mod drawer;
mod faucet;
mod hammer;
mod hand_insert;
mod handle;
mod lever;
mod multitask;
mod nut;
mod peg_side;
mod pick_out_of_hole;
mod pick_place;
mod pick_place_wall;
mod plate;
mod puck;
mod rotation;
mod sawyer;
mod shelf_place;
mod soccer;
mod stick;
mod sweep;
mod task;
mod window;

pub use multitask::MultiTask;
pub use pick_place::SPEC as PICK_PLACE;
pub use task::{Obs, TaskSpec};

use super::{asset_dir, Camera, Env, Observation, RenderInputs, RenderSettings, Window};
use crate::seeded::SplitMix64;
use anyhow::{bail, Context, Result};
use sawyer::{Sawyer, FRAME_SKIP};
use task::Task;

/// The reference's `max_path_length`: the reset's random action plus 249 agent steps.
pub const EPISODE_STEPS: usize = 250;
/// Agent steps per episode: the reset's random action is the first of the 250.
pub const AGENT_STEPS: usize = EPISODE_STEPS - 1;
/// The crop of the 320×240 `corner2` render at the reference's 120 px.
pub const IMAGE_SIZE: usize = 120;
const HAND_JITTER: f64 = 0.05;
/// `action_scale`: an action of 1 moves the mocap 1 cm.
const ACTION_SCALE: f32 = 0.01;
const ASSETS: &str = "metaworld/assets";
/// `_HAND_SPACE`: the bounds the observed hand position is clipped to.
const HAND_SPACE_LOW: [f64; 3] = [-0.525, 0.348, -0.0525];
const HAND_SPACE_HIGH: [f64; 3] = [0.525, 1.025, 0.7];

/// The reference's `ENV_LIST` (docs/reference.md §1.2): metaworld's ML45 test tasks, then its train
/// list as the v2 benchmark had it, 48 entries with peg-insert-side, push and reach twice (at 28/39,
/// 33/45 and 31/47). Its splits are index ranges: ML45 pretrains on [5..] and finetunes on [..5].
/// Five to a row, so that row r, column c is entry 5r + c.
#[rustfmt::skip]
pub const ENV_LIST: [&str; 53] = [
    "bin-picking", "box-close", "hand-insert", "door-lock", "door-unlock",
    "assembly", "basketball", "button-press-topdown", "button-press-topdown-wall", "button-press",
    "button-press-wall", "coffee-button", "coffee-pull", "coffee-push", "dial-turn",
    "disassemble", "door-close", "door-open", "drawer-close", "drawer-open",
    "faucet-open", "faucet-close", "hammer", "handle-press-side", "handle-press",
    "handle-pull-side", "handle-pull", "lever-pull", "peg-insert-side", "pick-place-wall",
    "pick-out-of-hole", "reach", "push-back", "push", "pick-place",
    "plate-slide", "plate-slide-side", "plate-slide-back", "plate-slide-back-side", "peg-insert-side",
    "peg-unplug-side", "soccer", "stick-push", "stick-pull", "push-wall",
    "push", "reach-wall", "reach", "shelf-place", "sweep-into",
    "sweep", "window-open", "window-close",
];
/// The R3M paper's evaluation tasks, which the `r3m` split holds out of pretraining.
pub const R3M_FINETUNE_TASKS: [&str; 5] = [
    "assembly",
    "bin-picking",
    "button-press",
    "drawer-open",
    "hammer",
];

/// A multi-task Meta-World split: the `ENV_LIST` entries it pretrains on (a context draws one
/// uniformly, so duplicates count twice) and the five it finetunes and evaluates on.
pub struct Split {
    pub pretrain: Vec<usize>,
    pub finetune: [usize; 5],
}

impl Split {
    /// ML45 (`split_0`): pretrain on ENV_LIST[5..], finetune on metaworld's ML45 test tasks.
    pub fn ml45() -> Split {
        Split {
            pretrain: (5..ENV_LIST.len()).collect(),
            finetune: [0, 1, 2, 3, 4],
        }
    }

    /// `r3m`: pretrain on every entry but the R3M tasks', finetune on those (first occurrences).
    pub fn r3m() -> Split {
        let finetune =
            R3M_FINETUNE_TASKS.map(|t| ENV_LIST.iter().position(|e| *e == t).expect("listed"));
        Split {
            pretrain: (0..ENV_LIST.len())
                .filter(|i| !R3M_FINETUNE_TASKS.contains(&ENV_LIST[*i]))
                .collect(),
            finetune,
        }
    }

    /// The in-distribution variant (the reference's `all` split): pretrain on all 53 entries.
    pub fn with_finetune_tasks_in_pretraining(mut self) -> Split {
        self.pretrain = (0..ENV_LIST.len()).collect();
        self
    }

    /// A pretraining context from a task seed: a uniformly drawn entry, then its layout.
    pub fn pretrain_context(&self, task_id: u64) -> Vec<f64> {
        let mut rng = SplitMix64::new(task_id);
        let entry = self.pretrain[rng.below(self.pretrain.len() as u64) as usize];
        MultiTask::context(&ENV_LIST, entry, &mut rng)
    }

    /// A finetuning context of finetuning task `task` (0–4) from a task seed.
    pub fn finetune_context(&self, task: usize, task_id: u64) -> Vec<f64> {
        MultiTask::context(
            &ENV_LIST,
            self.finetune[task],
            &mut SplitMix64::new(task_id),
        )
    }
}

/// The door split (docs/reference.md §1.2): pretraining draws one of the first three tasks per
/// context; finetuning and its evaluation use door-lock.
pub const DOOR_TASKS: &[&str] = &["door-unlock", "door-close", "door-open", "door-lock"];
pub const DOOR_PRETRAIN_TASKS: usize = 3;

/// Which observation parts make up the States baseline's input (docs/reference.md §5).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StateKeys {
    /// `position_object`: hand, gripper and objects (pick-place, 18-d).
    PositionObject,
    /// `position_goal_object`: hand, gripper, goal and objects (Meta-World and door, 21-d).
    PositionGoalObject,
}

/// How a task renders: `None` skips the renderer (state-only rollouts and tests).
#[derive(Clone, Copy, Debug)]
pub struct Pixels {
    pub settings: RenderSettings,
    pub image_size: usize,
    /// Hide every site whose name contains "goal" (the reference's `_nogoal` envs).
    pub hide_goal: bool,
}

struct Crop {
    camera: Camera,
}

pub struct MetaWorld {
    sawyer: Sawyer,
    task: Box<dyn Task>,
    crop: Option<Crop>,
    state_keys: StateKeys,
    target: [f64; 3],
    prev: [f64; 18],
    obs: Obs,
}

/// Builds a task's state on its loaded model.
type Build = fn(&Sawyer, &'static TaskSpec) -> Result<Box<dyn Task>>;

fn boxed<T: Task + 'static>(task: Result<T>) -> Result<Box<dyn Task>> {
    Ok(Box::new(task?))
}

/// Every ported task: its constants and how to build it. Porting a task adds one line here.
const PORTED: &[(&TaskSpec, Build)] = &[
    (&pick_place::SPEC, |s, _| {
        boxed(pick_place::PickPlace::new(s))
    }),
    (&door::OPEN, |s, spec| boxed(door::Hinge::new(s, spec))),
    (&door::CLOSE, |s, spec| boxed(door::Hinge::new(s, spec))),
    (&door::LOCK, |s, spec| boxed(door::Lock::new(s, spec))),
    (&door::UNLOCK, |s, spec| boxed(door::Lock::new(s, spec))),
    (&button::PRESS, |s, spec| {
        boxed(button::Button::new(s, spec))
    }),
    (&button::PRESS_WALL, |s, spec| {
        boxed(button::Button::new(s, spec))
    }),
    (&button::TOPDOWN, |s, spec| {
        boxed(button::Button::new(s, spec))
    }),
    (&button::TOPDOWN_WALL, |s, spec| {
        boxed(button::Button::new(s, spec))
    }),
    (&puck::REACH, |s, spec| boxed(puck::Puck::new(s, spec))),
    (&puck::REACH_WALL, |s, spec| boxed(puck::Puck::new(s, spec))),
    (&puck::PUSH, |s, spec| boxed(puck::Puck::new(s, spec))),
    (&puck::PUSH_WALL, |s, spec| boxed(puck::Puck::new(s, spec))),
    (&puck::PUSH_BACK, |s, spec| boxed(puck::Puck::new(s, spec))),
    (&plate::SLIDE, |s, spec| boxed(plate::Plate::new(s, spec))),
    (&plate::SLIDE_BACK, |s, spec| {
        boxed(plate::Plate::new(s, spec))
    }),
    (&plate::SLIDE_SIDE, |s, spec| {
        boxed(plate::Plate::new(s, spec))
    }),
    (&plate::SLIDE_BACK_SIDE, |s, spec| {
        boxed(plate::Plate::new(s, spec))
    }),
    (&handle::PRESS, |s, spec| {
        boxed(handle::Handle::new(s, spec))
    }),
    (&handle::PRESS_SIDE, |s, spec| {
        boxed(handle::Handle::new(s, spec))
    }),
    (&handle::PULL, |s, spec| boxed(handle::Handle::new(s, spec))),
    (&handle::PULL_SIDE, |s, spec| {
        boxed(handle::Handle::new(s, spec))
    }),
    (&drawer::OPEN, |s, spec| boxed(drawer::Drawer::new(s, spec))),
    (&drawer::CLOSE, |s, spec| {
        boxed(drawer::Drawer::new(s, spec))
    }),
    (&window::OPEN, |s, spec| boxed(window::Window::new(s, spec))),
    (&window::CLOSE, |s, spec| {
        boxed(window::Window::new(s, spec))
    }),
    (&faucet::OPEN, |s, spec| boxed(faucet::Faucet::new(s, spec))),
    (&faucet::CLOSE, |s, spec| {
        boxed(faucet::Faucet::new(s, spec))
    }),
    (&coffee::BUTTON, |s, spec| {
        boxed(coffee::Coffee::new(s, spec))
    }),
    (&coffee::PULL, |s, spec| boxed(coffee::Coffee::new(s, spec))),
    (&coffee::PUSH, |s, spec| boxed(coffee::Coffee::new(s, spec))),
    (&dial::SPEC, |s, _| boxed(dial::Dial::new(s))),
    (&lever::SPEC, |s, _| boxed(lever::Lever::new(s))),
    (&basketball::SPEC, |s, _| {
        boxed(basketball::Basketball::new(s))
    }),
    (&bin_picking::SPEC, |s, _| {
        boxed(bin_picking::BinPicking::new(s))
    }),
    (&box_close::SPEC, |s, _| boxed(box_close::BoxClose::new(s))),
    (&hand_insert::SPEC, |s, _| {
        boxed(hand_insert::HandInsert::new(s))
    }),
    (&hammer::SPEC, |s, _| boxed(hammer::Hammer::new(s))),
    (&pick_place_wall::SPEC, |s, _| {
        boxed(pick_place_wall::PickPlaceWall::new(s))
    }),
    (&pick_out_of_hole::SPEC, |s, _| {
        boxed(pick_out_of_hole::PickOutOfHole::new(s))
    }),
    (&shelf_place::SPEC, |s, _| {
        boxed(shelf_place::ShelfPlace::new(s))
    }),
    (&nut::ASSEMBLY, |s, spec| boxed(nut::Nut::new(s, spec))),
    (&nut::DISASSEMBLE, |s, spec| boxed(nut::Nut::new(s, spec))),
    (&peg_side::INSERT, |s, spec| {
        boxed(peg_side::PegSide::new(s, spec))
    }),
    (&peg_side::UNPLUG, |s, spec| {
        boxed(peg_side::PegSide::new(s, spec))
    }),
    (&soccer::SPEC, |s, _| boxed(soccer::Soccer::new(s))),
    (&sweep::SWEEP, |s, spec| boxed(sweep::Sweep::new(s, spec))),
    (&sweep::SWEEP_INTO, |s, spec| {
        boxed(sweep::Sweep::new(s, spec))
    }),
    (&stick::PULL, |s, spec| boxed(stick::Stick::new(s, spec))),
    (&stick::PUSH, |s, spec| boxed(stick::Stick::new(s, spec))),
];

/// The tasks ported so far, by metaworld name.
pub fn tasks() -> impl Iterator<Item = &'static str> {
    PORTED.iter().map(|(spec, _)| spec.name)
}

/// `task`'s documented example frame (docs/frames/README.md): 120×120 through the default
/// rendering, after 30 expert steps from seed 3; pick-place hides its goal, as its configs do.
pub fn example_frame(task: &str) -> Result<Vec<u8>> {
    let pixels = Pixels {
        settings: RenderSettings::fast(),
        image_size: 120,
        hide_goal: task == "pick-place",
    };
    let mut env = MetaWorld::new(task, Some(pixels), StateKeys::PositionGoalObject)?;
    let layout = env.draw_layout(&mut SplitMix64::new(3));
    env.reset(3, &layout)?;
    for _ in 0..30 {
        let action = env.expert_action();
        env.step(&action)?;
    }
    Ok(env.observe()?.pixels)
}

fn ported(name: &str) -> Result<&'static (&'static TaskSpec, Build)> {
    PORTED
        .iter()
        .find(|(spec, _)| spec.name == name)
        .with_context(|| {
            format!(
                "unknown Meta-World task {name:?}; the ported tasks are {}",
                tasks().collect::<Vec<_>>().join(", ")
            )
        })
}

/// The constants of task `name`.
pub fn spec(name: &str) -> Result<&'static TaskSpec> {
    Ok(ported(name)?.0)
}

/// A layout drawn uniformly from the task's reset space, redrawn until the task accepts it: the
/// context that a task seed fixes.
pub fn draw_layout(spec: &TaskSpec, rng: &mut SplitMix64) -> Vec<f64> {
    loop {
        let layout: Vec<f64> = spec
            .layout_low
            .iter()
            .zip(spec.layout_high)
            .map(|(lo, hi)| lo + (hi - lo) * rng.uniform_f64())
            .collect();
        if (spec.accept)(&layout) {
            return layout;
        }
    }
}

/// The task's XML under the extracted metaworld assets.
pub fn model_path(spec: &TaskSpec) -> Result<std::path::PathBuf> {
    let relative = format!("{ASSETS}/{}", spec.model);
    Ok(asset_dir(&relative)?.join(relative))
}

impl MetaWorld {
    pub fn new(name: &str, pixels: Option<Pixels>, state_keys: StateKeys) -> Result<MetaWorld> {
        let &(spec, build) = ported(name)?;
        let mut sawyer = Sawyer::load(&model_path(spec)?)?;
        let task = build(&sawyer, spec)?;
        let crop = match pixels {
            Some(p) => Some(corner2_crop(&mut sawyer, p)?),
            None => None,
        };
        let mut env = MetaWorld {
            sawyer,
            task,
            crop,
            state_keys,
            target: [0.0; 3],
            prev: [0.0; 18],
            obs: [0.0; 39],
        };
        env.sawyer.forward();
        Ok(env)
    }

    pub fn spec(&self) -> &'static TaskSpec {
        self.task.spec()
    }

    /// The current 39-d observation (clipped after a step, as metaworld returns it).
    pub fn observation(&self) -> &Obs {
        &self.obs
    }

    /// Whether the task accepts `layout` (pick-place keeps goals ≥ 15 cm from the object).
    pub fn accepts(&self, layout: &[f64]) -> bool {
        (self.spec().accept)(layout)
    }

    /// The scripted policy's action on any observation, as float32 values before clipping.
    pub fn expert_on(&self, obs: &[f64]) -> [f64; 4] {
        let mut o = [0.0; 39];
        o.copy_from_slice(obs);
        self.task.expert(&o).map(|a| a as f32 as f64)
    }

    /// A fresh layout for this task from `rng`.
    pub fn draw_layout(&self, rng: &mut SplitMix64) -> Vec<f64> {
        draw_layout(self.spec(), rng)
    }

    /// metaworld's `reset()` with the layout frozen to `layout` and the hand starting from
    /// `hand_init`: `mj_resetData`, `reset_model`, and an observation whose past equals its present.
    pub fn reset_to(&mut self, layout: &[f64], hand_init: [f64; 3]) -> Result<()> {
        let spec = self.spec();
        if layout.len() != spec.layout_low.len() || layout.iter().any(|x| !x.is_finite()) {
            bail!(
                "a {} context is a layout of {} finite numbers, got {layout:?}",
                spec.name,
                spec.layout_low.len()
            );
        }
        // metaworld's reset() runs reset_model twice, mj_resetData in between: the first run's
        // edits to the model (the door's position, the goal site) stay in place while the second
        // run's hand reset moves the arm, which can touch them.
        self.sawyer.reset_data();
        self.task.place(&mut self.sawyer, layout)?;
        self.sawyer.reset_data();
        self.sawyer.reset_hand(hand_init);
        self.target = self.task.place(&mut self.sawyer, layout)?;
        let current = self.current();
        self.prev = current;
        self.obs = self.compose(&current);
        Ok(())
    }

    /// The scripted expert from the current state until success or the episode's end; whether it
    /// succeeded (at any step, as the reference counts it).
    pub fn run_expert(&mut self) -> Result<bool> {
        for _ in 0..AGENT_STEPS {
            if self.success() {
                return Ok(true);
            }
            let action = self.expert_action();
            self.step(&action)?;
        }
        Ok(self.success())
    }

    /// metaworld's `step()`: move the mocap by xyz/100 within the hand box, drive the gripper, run
    /// five physics steps, observe and clip.
    pub fn step_raw(&mut self, action: [f64; 4]) {
        let a = action.map(|x| x.clamp(-1.0, 1.0));
        let spec = self.spec();
        let mocap = self.sawyer.mocap_pos();
        // metaworld scales the float32 action in float32 (NumPy 2's scalar promotion).
        let moved = [0, 1, 2].map(|i| {
            let delta = (a[i] as f32 * ACTION_SCALE) as f64;
            (mocap[i] + delta).clamp(spec.hand_low[i], spec.hand_high[i])
        });
        self.sawyer.set_mocap(moved);
        self.sawyer.simulate([a[3], -a[3]], FRAME_SKIP);
        self.sawyer.forward();
        if let Some(target) = self.task.live_target(&self.sawyer) {
            self.target = target;
        }
        let current = self.current();
        let mut obs = self.compose(&current);
        self.prev = current;
        clip_observation(&mut obs, spec);
        self.obs = obs;
    }

    /// `_get_curr_obs_combined_no_goal`.
    fn current(&self) -> [f64; 18] {
        let mut out = [0.0; 18];
        out[..3].copy_from_slice(&self.sawyer.hand_pos());
        out[3] = self.sawyer.gripper_opening();
        let objects = self.task.objects(&self.sawyer);
        out[4..4 + objects.len()].copy_from_slice(&objects);
        out
    }

    /// `_get_obs` for a goal-observable task: present, past, goal.
    fn compose(&self, current: &[f64; 18]) -> Obs {
        let mut obs = [0.0; 39];
        obs[..18].copy_from_slice(current);
        obs[18..36].copy_from_slice(&self.prev);
        obs[36..].copy_from_slice(&self.target);
        obs
    }

    /// What the next frame is drawn from; `None` without pixels.
    pub fn render_inputs(&self) -> Option<RenderInputs<'_>> {
        let crop = self.crop.as_ref()?;
        let data = &self.sawyer.data;
        Some(RenderInputs::of(data.model(), data, &crop.camera))
    }

    fn render(&mut self) -> Result<Vec<u8>> {
        let Some(crop) = self.crop.as_mut() else {
            return Ok(Vec::new());
        };
        // The reference read mujoco-py's buffer, bottom row first, and cropped that; the camera's
        // window is that crop, read in the same order.
        crop.camera.render_bottom_up(&mut self.sawyer.data)
    }
}

/// The observation space's bounds: the hand box, the gripper in [-1, 1], the goal space.
fn clip_observation(obs: &mut Obs, spec: &TaskSpec) {
    for base in [0, 18] {
        for i in 0..3 {
            obs[base + i] = obs[base + i].clamp(HAND_SPACE_LOW[i], HAND_SPACE_HIGH[i]);
        }
        obs[base + 3] = obs[base + 3].clamp(-1.0, 1.0);
    }
    for i in 0..3 {
        obs[36 + i] = obs[36 + i].clamp(spec.goal_low[i], spec.goal_high[i]);
    }
}

/// Camera `corner2` at 320×240 scaled by image_size/120, cropped to rows and columns 80:200
/// (scaled likewise) of the bottom-row-first image, with goal sites hidden when asked.
fn corner2_crop(sawyer: &mut Sawyer, pixels: Pixels) -> Result<Crop> {
    let size = pixels.image_size;
    if size == 0
        || !(size * 320).is_multiple_of(IMAGE_SIZE)
        || !(size * 80).is_multiple_of(IMAGE_SIZE)
    {
        bail!(
            "Meta-World images crop a 320×240 render at 120 px; image_size must make 320·size/120 \
             and 80·size/120 whole (a multiple of 3, e.g. 48, 84, 120), got {size}"
        );
    }
    let (width, height) = (size * 320 / IMAGE_SIZE, size * 240 / IMAGE_SIZE);
    let offset = size * 80 / IMAGE_SIZE;
    if pixels.hide_goal {
        let goal_sites: Vec<usize> = (0..sawyer.model().ffi().nsite as usize)
            .filter(|&i| {
                sawyer
                    .model()
                    .id_to_name(mujoco_rs::prelude::MjtObjBase::mjOBJ_SITE, i)
                    .is_some_and(|n| n.contains("goal"))
            })
            .collect();
        let raw = sawyer.model_raw();
        for i in goal_sites {
            // SAFETY: i < nsite; site_rgba has 4 entries per site.
            unsafe { *raw.site_rgba.add(4 * i + 3) = 0.0 };
        }
    }
    // SAFETY: the renderer only reads the model; apply() writes visual options and colours.
    let model = unsafe { sawyer.data.model_mut() };
    let window = Window {
        full_width: width,
        full_height: height,
        left: offset,
        bottom: offset,
        width: size,
        height: size,
    };
    let shifted = pixels.settings.crop_viewport;
    let (buffer_width, buffer_height) = window.buffer(shifted);
    pixels.settings.apply(model, buffer_width, buffer_height);
    let camera_id = model
        .name_to_id(mujoco_rs::prelude::MjtObjBase::mjOBJ_CAMERA, "corner2")
        .context("the Meta-World model has no `corner2` camera")?;
    let camera = Camera::fixed_window(model, camera_id, window, shifted)?;
    Ok(Crop { camera })
}

impl Env for MetaWorld {
    fn action_dim(&self) -> usize {
        4
    }

    fn max_steps(&self) -> usize {
        AGENT_STEPS
    }

    /// The reference's reset: the hand starts within ±5 cm of the task's initial position, and
    /// one uniform random action follows, both drawn from `seed`; `context` is the layout.
    fn reset(&mut self, seed: u64, context: &[f64]) -> Result<()> {
        let spec = self.spec();
        let outside = context
            .iter()
            .zip(spec.layout_low.iter().zip(spec.layout_high))
            .any(|(x, (lo, hi))| *x < lo - 1e-9 || *x > hi + 1e-9);
        if context.len() != spec.layout_low.len() || outside {
            bail!(
                "a {} context is a layout within {:?}..{:?}, got {context:?}",
                spec.name,
                spec.layout_low,
                spec.layout_high
            );
        }
        let mut rng = SplitMix64::new(seed);
        let hand = spec
            .hand_init
            .map(|h| h + HAND_JITTER * (2.0 * rng.uniform_f64() - 1.0));
        self.reset_to(context, hand)?;
        let random = [0; 4].map(|_| 2.0 * rng.uniform_f64() - 1.0);
        self.step_raw(random);
        Ok(())
    }

    fn step(&mut self, action: &[f32]) -> Result<()> {
        if action.len() != 4 || action.iter().any(|a| !a.is_finite()) {
            bail!("a Meta-World action is 4 finite numbers, got {action:?}");
        }
        self.step_raw([0, 1, 2, 3].map(|i| action[i] as f64));
        Ok(())
    }

    fn observe(&mut self) -> Result<Observation> {
        let pixels = self.render()?;
        let part = |r: std::ops::Range<usize>| self.obs[r].iter().map(|&x| x as f32).collect();
        Ok(Observation {
            pixels,
            parts: vec![
                ("position", part(0..4)),
                ("object", part(4..18)),
                ("position_past", part(18..22)),
                ("object_past", part(22..36)),
                ("goal", part(36..39)),
                ("success", vec![self.success() as u8 as f32]),
                ("position_object", part(0..18)),
            ],
            state: self.state(),
        })
    }

    fn success(&self) -> bool {
        self.task.success(&self.sawyer, &self.obs, &self.target)
    }

    /// The scripted policy on the current observation, as float32 and clipped.
    fn expert_action(&self) -> Vec<f32> {
        self.task
            .expert(&self.obs)
            .iter()
            .map(|&a| (a as f32).clamp(-1.0, 1.0))
            .collect()
    }

    fn state(&self) -> Vec<f32> {
        let o = &self.obs;
        let picked: Vec<f64> = match self.state_keys {
            StateKeys::PositionObject => o[0..18].to_vec(),
            StateKeys::PositionGoalObject => [&o[0..4], &o[36..39], &o[4..18]].concat(),
        };
        picked.iter().map(|&x| x as f32).collect()
    }
}
