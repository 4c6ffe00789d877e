//! `idx.VecEnv`: N environments stepped on Rust threads, in Gymnasium's vector conventions.
//!
//! Seeds: `reset(seed=s)` starts environment i's episode at seed s + i, and every later episode
//! (autoreset or a `reset()` without a seed) takes the next unused seed, s + N, s + N + 1, ... So
//! a run is reproducible, and an episode with seed s and context c renders exactly the frames
//! `idx generate` stored for the same seed and context and actions.
//!
//! Autoreset follows Gymnasium's default (next-step) mode: the step that ends an episode
//! (terminated: success where the env stops on success, Meta-World and the kitchen; truncated: its
//! step limit) returns that episode's last observation; the next `step` resets that environment
//! instead of stepping it, ignores its action, and returns the new episode's first observation
//! with reward 0 and neither flag set.

use crate::value_error;
use idx::envs::{self, Advance, ContextOf, EnvSetup, RenderSettings};
use numpy::ndarray::{Array1, Array2, Array4};
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArray4, PyArrayLike2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Mutex;

/// Every environment's observation as Rust gathered it, before it becomes numpy arrays.
struct Gathered {
    /// Rendered frames, concatenated (empty without pixels).
    pixels: Vec<u8>,
    states: Vec<Vec<f32>>,
    success: Vec<bool>,
    experts: Vec<Vec<f32>>,
}

/// One step's outcome per environment, before it becomes numpy arrays.
struct Stepped {
    gathered: Gathered,
    reward: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

#[pyclass(module = "idx")]
pub struct VecEnv {
    envs: Mutex<Option<envs::VecEnv>>,
    /// The task name, or the config's env for `make_vec_from_config`.
    #[pyo3(get)]
    task: String,
    #[pyo3(get)]
    num_envs: usize,
    #[pyo3(get)]
    image_size: usize,
    /// Whether observations carry `pixels`; without, nothing is rendered.
    #[pyo3(get)]
    pixels: bool,
    #[pyo3(get)]
    action_dim: usize,
    #[pyo3(get)]
    state_dim: usize,
    /// The width of `obs["goal"]`: the episode's context (the point mass's goal, a Meta-World
    /// layout, the kitchen's subtask ordering).
    #[pyo3(get)]
    context_dim: usize,
    #[pyo3(get)]
    max_episode_steps: usize,
    stop_on_success: bool,
    context_of: ContextOf,
    fixed_context: Option<Vec<f64>>,
    episodes: Vec<Episode>,
    next_seed: u64,
}

/// One environment's current episode.
#[derive(Clone)]
struct Episode {
    seed: u64,
    context: Vec<f64>,
    steps: usize,
    /// It ended on the last step: the next `step` resets it.
    ended: bool,
}

impl VecEnv {
    #[allow(clippy::too_many_arguments)]
    fn build(
        task: String,
        setup: EnvSetup,
        num_envs: usize,
        image_size: usize,
        pixels: bool,
        threads: Option<usize>,
        seed: u64,
        context: Option<Vec<f64>>,
    ) -> PyResult<VecEnv> {
        // Episodes draw their contexts from the setup's pretraining contexts.
        let context_of = setup.context_of.clone();
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs must be at least 1"));
        }
        let threads = threads.unwrap_or_else(envs::default_threads);
        if threads == 0 {
            return Err(PyValueError::new_err("threads must be at least 1"));
        }
        let probe = context
            .clone()
            .unwrap_or_else(|| context_of(context_id(seed)));
        let envs =
            envs::VecEnv::new(setup.factory.clone(), num_envs, threads).map_err(value_error)?;
        let probe_env = (setup.factory)().map_err(value_error)?;
        let mut vec_env = VecEnv {
            envs: Mutex::new(Some(envs)),
            task,
            num_envs,
            image_size,
            pixels,
            action_dim: probe_env.action_dim(),
            state_dim: probe_env.state().len(),
            context_dim: probe.len(),
            max_episode_steps: setup.max_steps,
            stop_on_success: setup.stop_on_success,
            context_of,
            fixed_context: context,
            episodes: Vec::new(),
            next_seed: seed,
        };
        // Start every episode now, so that a bad context fails here, naming itself.
        vec_env.start_all(Some(seed))?;
        Ok(vec_env)
    }

    fn new_episode(&mut self) -> Episode {
        let seed = self.next_seed;
        self.next_seed = self.next_seed.wrapping_add(1);
        let context = self
            .fixed_context
            .clone()
            .unwrap_or_else(|| (self.context_of)(context_id(seed)));
        Episode {
            seed,
            context,
            steps: 0,
            ended: false,
        }
    }

    fn start_all(&mut self, seed: Option<u64>) -> PyResult<()> {
        if let Some(seed) = seed {
            self.next_seed = seed;
        }
        let episodes: Vec<Episode> = (0..self.num_envs).map(|_| self.new_episode()).collect();
        let resets: Vec<(u64, Vec<f64>)> = episodes
            .iter()
            .map(|e| (e.seed, e.context.clone()))
            .collect();
        self.with_envs(|envs| envs.reset(&resets))?;
        self.episodes = episodes;
        Ok(())
    }

    /// Runs `f` on the environments with the GIL released.
    fn with_envs<T: Send>(
        &self,
        f: impl FnOnce(&envs::VecEnv) -> anyhow::Result<T> + Send,
    ) -> PyResult<T> {
        let envs = &self.envs;
        let run = || {
            let guard = envs
                .lock()
                .map_err(|_| anyhow::anyhow!("the environments were poisoned by a panic"))?;
            let envs = guard
                .as_ref()
                .ok_or_else(|| anyhow::anyhow!("the environments are closed"))?;
            f(envs)
        };
        Python::attach(|py| py.detach(run)).map_err(value_error)
    }

    /// Every environment's observation (rendered only with `pixels`), success and expert action.
    fn gather(&self) -> PyResult<Gathered> {
        let pixels = self.pixels;
        let size = self.image_size * self.image_size * 3;
        self.with_envs(|envs| {
            let mut frames = Vec::new();
            let (states, success) = if pixels {
                frames.reserve(envs.len * size);
                let mut states = Vec::with_capacity(envs.len);
                let mut success = Vec::with_capacity(envs.len);
                for (observation, done) in envs.observe()? {
                    frames.extend_from_slice(&observation.pixels);
                    states.push(observation.state);
                    success.push(done);
                }
                (states, success)
            } else {
                envs.states()?.into_iter().unzip()
            };
            Ok(Gathered {
                pixels: frames,
                states,
                success,
                experts: envs.expert_actions()?,
            })
        })
    }

    /// Steps every environment with its action, or resets the ones whose episode ended on the
    /// last step (next-step autoreset), and gathers the result.
    fn advance(&mut self, actions: Vec<Vec<f32>>) -> PyResult<Stepped> {
        let mut per_env = Vec::with_capacity(self.num_envs);
        let mut restarted = vec![false; self.num_envs];
        let mut episodes = self.episodes.clone();
        for (i, action) in actions.into_iter().enumerate() {
            if episodes[i].ended {
                let episode = self.new_episode();
                per_env.push(Advance::Reset(episode.seed, episode.context.clone()));
                episodes[i] = episode;
                restarted[i] = true;
            } else {
                per_env.push(Advance::Step(action));
                episodes[i].steps += 1;
            }
        }
        self.with_envs(|envs| envs.advance(&per_env))?;
        self.episodes = episodes;
        let gathered = self.gather()?;
        let mut reward = Vec::with_capacity(self.num_envs);
        let mut terminated = Vec::with_capacity(self.num_envs);
        let mut truncated = Vec::with_capacity(self.num_envs);
        for (i, episode) in self.episodes.iter_mut().enumerate() {
            let live = !restarted[i];
            let success = gathered.success[i];
            let term = live && self.stop_on_success && success;
            let trunc = live && !term && episode.steps >= self.max_episode_steps;
            episode.ended = term || trunc;
            reward.push(if live && success { 1.0 } else { 0.0 });
            terminated.push(term);
            truncated.push(trunc);
        }
        Ok(Stepped {
            gathered,
            reward,
            terminated,
            truncated,
        })
    }

    /// The obs dict and the info dict of what [`Self::gather`] returned; the arrays move into
    /// numpy without a copy.
    fn to_python<'py>(
        &self,
        py: Python<'py>,
        gathered: Gathered,
    ) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
        let n = self.num_envs;
        let shape_error = |what: &str, e: numpy::ndarray::ShapeError| {
            PyRuntimeError::new_err(format!("{} {what}: {e}", self.task))
        };
        let rows = |what: &str, width: usize, rows: Vec<Vec<f32>>| {
            Array2::from_shape_vec((n, width), rows.into_iter().flatten().collect())
                .map_err(|e| shape_error(what, e))
        };
        let obs = PyDict::new(py);
        if self.pixels {
            let size = self.image_size;
            let pixels = Array4::from_shape_vec((n, size, size, 3), gathered.pixels)
                .map_err(|e| shape_error("pixels", e))?;
            obs.set_item("pixels", PyArray4::from_owned_array(py, pixels))?;
        }
        let states = rows("state", self.state_dim, gathered.states)?;
        obs.set_item("state", PyArray2::from_owned_array(py, states))?;
        let goals: Vec<Vec<f32>> = (self.episodes.iter())
            .map(|e| e.context.iter().map(|&c| c as f32).collect())
            .collect();
        let goals = rows("goal", self.context_dim, goals)?;
        obs.set_item("goal", PyArray2::from_owned_array(py, goals))?;
        let info = PyDict::new(py);
        let success = Array1::from(gathered.success);
        info.set_item("success", PyArray1::from_owned_array(py, success))?;
        let expert = rows("expert actions", self.action_dim, gathered.experts)?;
        info.set_item("expert_action", PyArray2::from_owned_array(py, expert))?;
        let seeds: Array1<u64> = self.episodes.iter().map(|e| e.seed).collect();
        info.set_item("episode_seed", PyArray1::from_owned_array(py, seeds))?;
        Ok((obs, info))
    }
}

#[pymethods]
impl VecEnv {
    /// Starts a new episode in every environment: environment i at seed `seed + i`, or at the
    /// next unused seeds. Returns `(obs, info)`.
    #[pyo3(signature = (*, seed = None, options = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        options: Option<Bound<'py, PyDict>>,
    ) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
        if options.is_some_and(|o| !o.is_empty()) {
            return Err(PyValueError::new_err("reset takes no options"));
        }
        self.start_all(seed)?;
        let gathered = self.gather()?;
        self.to_python(py, gathered)
    }

    /// Steps every environment with `actions` (shape (num_envs, action_dim), finite; Meta-World
    /// and the point mass clip to [-1, 1]). Returns `(obs, reward, terminated, truncated, info)`;
    /// the reward is 1 where the episode is a success at this step, else 0.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyArrayLike2<'py, f32, AllowTypeChange>,
    ) -> PyResult<(
        Bound<'py, PyDict>,
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyDict>,
    )> {
        let shape = actions.shape();
        if shape != [self.num_envs, self.action_dim] {
            return Err(PyValueError::new_err(format!(
                "actions must have shape ({}, {}) for {} {} environments, got {shape:?}",
                self.num_envs, self.action_dim, self.num_envs, self.task
            )));
        }
        let actions = actions.as_array();
        if let Some(bad) = actions.iter().find(|a| !a.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "actions must be finite, got {bad}"
            )));
        }
        let actions: Vec<Vec<f32>> = actions.outer_iter().map(|r| r.to_vec()).collect();
        let stepped = self.advance(actions)?;
        let (obs, info) = self.to_python(py, stepped.gathered)?;
        Ok((
            obs,
            PyArray1::from_vec(py, stepped.reward),
            PyArray1::from_vec(py, stepped.terminated),
            PyArray1::from_vec(py, stepped.truncated),
            info,
        ))
    }

    /// Runs `steps` steps of `step(info["expert_action"])` entirely in Rust, from the current
    /// state, and returns the seconds they took: the same stepping, rendering, expert and
    /// autoreset work, without building numpy arrays or crossing into Python. The benchmark's
    /// baseline for the boundary's cost per step.
    fn time_expert_loop(&mut self, steps: usize) -> PyResult<f64> {
        let start = std::time::Instant::now();
        let mut actions = self.gather()?.experts;
        for _ in 0..steps {
            actions = self.advance(actions)?.gathered.experts;
        }
        Ok(start.elapsed().as_secs_f64())
    }

    /// Stops the worker threads and frees the renderers; the env cannot be used afterwards.
    fn close(&self) -> PyResult<()> {
        if let Ok(mut envs) = self.envs.lock() {
            envs.take();
        }
        Ok(())
    }

    fn __repr__(&self) -> String {
        format!(
            "VecEnv({:?}, num_envs={}, image_size={}, action_dim={}, max_episode_steps={})",
            self.task, self.num_envs, self.image_size, self.action_dim, self.max_episode_steps
        )
    }
}

/// `idx.make_vec(task, num_envs, ...)`: `task` is `point-mass`, `kitchen` or a Meta-World task
/// (`idx.tasks()`). Without `context`, each episode's context (goal, layout, ordering) is drawn
/// from its seed ([`context_id`]). `pixels=False` renders nothing: observations hold `state` and
/// `goal` only. Frames are drawn as MuJoCo's defaults draw them (shadows, reflections,
/// multisampling: the reference's pixels); `fast=True` turns those off (the CLI's `render.fast`).
#[pyfunction]
#[pyo3(signature = (
    task, num_envs, *, image_size = 84, pixels = true, threads = None, seed = 0, context = None,
    fast = false
))]
#[allow(clippy::too_many_arguments)]
pub fn make_vec(
    task: &str,
    num_envs: usize,
    image_size: u32,
    pixels: bool,
    threads: Option<usize>,
    seed: u64,
    context: Option<Vec<f64>>,
    fast: bool,
) -> PyResult<VecEnv> {
    check_image_size(image_size)?;
    let settings = if fast {
        RenderSettings::fast()
    } else {
        RenderSettings::mujoco_defaults()
    };
    let setup =
        envs::single_task(task, image_size, pixels.then_some(settings)).map_err(value_error)?;
    VecEnv::build(
        task.to_string(),
        setup,
        num_envs,
        image_size as usize,
        pixels,
        threads,
        seed,
        context,
    )
}

/// `idx.make_vec_from_config(path, split=...)`: the environments of an idx config, with the
/// contexts of its pretraining or finetuning datasets (an episode of seed s takes the context of
/// task id [`context_id`]`(s)` there).
#[pyfunction]
#[pyo3(signature = (path, num_envs, *, split = "pretrain", pixels = true, threads = None, seed = 0))]
pub fn make_vec_from_config(
    path: std::path::PathBuf,
    num_envs: usize,
    split: &str,
    pixels: bool,
    threads: Option<usize>,
    seed: u64,
) -> PyResult<VecEnv> {
    let config = idx::config::Config::load(&path).map_err(value_error)?;
    let mut setup = envs::setup(&config.env, (&config.render).into()).map_err(value_error)?;
    setup.context_of = match split {
        "pretrain" => setup.context_of,
        "finetune" => setup.finetune_context_of.clone(),
        other => {
            return Err(PyValueError::new_err(format!(
                "split must be \"pretrain\" or \"finetune\", got {other:?}"
            )))
        }
    };
    VecEnv::build(
        format!("{:?}", config.env.name),
        setup,
        num_envs,
        config.env.image_size as usize,
        pixels,
        threads,
        seed,
        None,
    )
}

/// The task id whose context an episode of `seed` draws: a stream apart from the seed's own,
/// which places the initial state (drawing both from one stream would start the point mass on
/// its goal).
fn context_id(seed: u64) -> u64 {
    idx::seeded::SplitMix64::new(seed).next_u64()
}

fn check_image_size(image_size: u32) -> PyResult<()> {
    if !(8..=512).contains(&image_size) {
        return Err(PyValueError::new_err(format!(
            "image_size must be between 8 and 512 px, got {image_size}"
        )));
    }
    Ok(())
}
