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
use idx::envs::{self, Advance, ContextOf, EnvSetup, Observation, RenderSettings};
use numpy::ndarray::{Array1, Array2, Array4};
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArray4, PyArrayLike2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Mutex;

/// What `observe` returns: the obs dict, the info dict and the success flags behind `info`.
type Observed<'py> = (Bound<'py, PyDict>, Bound<'py, PyDict>, Vec<bool>);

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
    fn build(
        task: String,
        setup: EnvSetup,
        num_envs: usize,
        image_size: usize,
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

    /// The observation dict and the info dict of every environment, and its success flags.
    fn observe<'py>(&self, py: Python<'py>) -> PyResult<Observed<'py>> {
        let (observations, experts): (Vec<(Observation, bool)>, Vec<Vec<f32>>) =
            self.with_envs(|envs| Ok((envs.observe()?, envs.expert_actions()?)))?;
        let n = self.num_envs;
        let size = self.image_size;
        let mut pixels = Vec::with_capacity(n * size * size * 3);
        let mut states = Vec::with_capacity(n * self.state_dim);
        let mut goals = Vec::with_capacity(n * self.context_dim);
        for ((observation, _), episode) in observations.iter().zip(&self.episodes) {
            pixels.extend_from_slice(&observation.pixels);
            states.extend_from_slice(&observation.state);
            goals.extend(episode.context.iter().map(|&c| c as f32));
        }
        let shape_error = |what: &str, e: numpy::ndarray::ShapeError| {
            PyRuntimeError::new_err(format!("{} {what}: {e}", self.task))
        };
        let pixels = Array4::from_shape_vec((n, size, size, 3), pixels)
            .map_err(|e| shape_error("pixels", e))?;
        let states = Array2::from_shape_vec((n, self.state_dim), states)
            .map_err(|e| shape_error("state", e))?;
        let goals = Array2::from_shape_vec((n, self.context_dim), goals)
            .map_err(|e| shape_error("goal", e))?;
        let obs = PyDict::new(py);
        // The arrays move into numpy without a copy.
        obs.set_item("pixels", PyArray4::from_owned_array(py, pixels))?;
        obs.set_item("state", PyArray2::from_owned_array(py, states))?;
        obs.set_item("goal", PyArray2::from_owned_array(py, goals))?;
        let flags: Vec<bool> = observations.iter().map(|(_, s)| *s).collect();
        let success = Array1::from(flags.clone());
        let expert = Array2::from_shape_vec(
            (n, self.action_dim),
            experts.into_iter().flatten().collect(),
        )
        .map_err(|e| shape_error("expert actions", e))?;
        let info = PyDict::new(py);
        info.set_item("success", PyArray1::from_owned_array(py, success))?;
        info.set_item("expert_action", PyArray2::from_owned_array(py, expert))?;
        let seeds: Array1<u64> = self.episodes.iter().map(|e| e.seed).collect();
        info.set_item("episode_seed", PyArray1::from_owned_array(py, seeds))?;
        Ok((obs, info, flags))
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
        let (obs, info, _) = self.observe(py)?;
        Ok((obs, info))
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
        let mut per_env = Vec::with_capacity(self.num_envs);
        let mut restarted = vec![false; self.num_envs];
        let mut episodes = self.episodes.clone();
        for (i, row) in actions.outer_iter().enumerate() {
            if episodes[i].ended {
                let episode = self.new_episode();
                per_env.push(Advance::Reset(episode.seed, episode.context.clone()));
                episodes[i] = episode;
                restarted[i] = true;
            } else {
                per_env.push(Advance::Step(row.to_vec()));
                episodes[i].steps += 1;
            }
        }
        self.with_envs(|envs| envs.advance(&per_env))?;
        self.episodes = episodes;
        let (obs, info, success) = self.observe(py)?;
        let mut reward = Vec::with_capacity(self.num_envs);
        let mut terminated = Vec::with_capacity(self.num_envs);
        let mut truncated = Vec::with_capacity(self.num_envs);
        for (i, episode) in self.episodes.iter_mut().enumerate() {
            let live = !restarted[i];
            let term = live && self.stop_on_success && success[i];
            let trunc = live && !term && episode.steps >= self.max_episode_steps;
            episode.ended = term || trunc;
            reward.push(if live && success[i] { 1.0 } else { 0.0 });
            terminated.push(term);
            truncated.push(trunc);
        }
        Ok((
            obs,
            PyArray1::from_vec(py, reward),
            PyArray1::from_vec(py, terminated),
            PyArray1::from_vec(py, truncated),
            info,
        ))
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
/// from its seed ([`context_id`]).
#[pyfunction]
#[pyo3(signature = (task, num_envs, *, image_size = 84, threads = None, seed = 0, context = None))]
pub fn make_vec(
    task: &str,
    num_envs: usize,
    image_size: u32,
    threads: Option<usize>,
    seed: u64,
    context: Option<Vec<f64>>,
) -> PyResult<VecEnv> {
    check_image_size(image_size)?;
    let setup =
        envs::single_task(task, image_size, RenderSettings::default()).map_err(value_error)?;
    VecEnv::build(
        task.to_string(),
        setup,
        num_envs,
        image_size as usize,
        threads,
        seed,
        context,
    )
}

/// `idx.make_vec_from_config(path, split=...)`: the environments of an idx config, with the
/// contexts of its pretraining or finetuning datasets (an episode of seed s takes the context of
/// task id [`context_id`]`(s)` there).
#[pyfunction]
#[pyo3(signature = (path, num_envs, *, split = "pretrain", threads = None, seed = 0))]
pub fn make_vec_from_config(
    path: std::path::PathBuf,
    num_envs: usize,
    split: &str,
    threads: Option<usize>,
    seed: u64,
) -> PyResult<VecEnv> {
    let config = idx::config::Config::load(&path).map_err(value_error)?;
    let mut setup = envs::setup(&config.env, RenderSettings::default()).map_err(value_error)?;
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
