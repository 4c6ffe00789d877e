//! Several Meta-World tasks behind one `Env`, for datasets that mix them (the door, ML45 and R3M
//! splits): a context is (task index, layout…). Each task's simulator is built on first use, and
//! only the most recently used few are kept: a rendered env holds a GL context and the model's
//! textures, and ML45 draws from 48 entries (`idx generate` of ML45 on 2 workers peaked at 6.2 GB
//! with every built env kept, 3.4 GB with four). Resets do not depend on an env's history (the
//! oracle runs 100 episodes on one env against a fresh metaworld env each), so rebuilding one
//! changes nothing but time (about 0.1 s, against seconds per rendered episode).

use super::{draw_layout, spec, MetaWorld, Pixels, StateKeys};
use crate::envs::{Env, Observation};
use crate::seeded::SplitMix64;
use anyhow::{bail, Result};

/// How many tasks' simulators a `MultiTask` keeps built (the door split's four all fit).
const KEPT: usize = 4;

pub struct MultiTask {
    tasks: &'static [&'static str],
    pixels: Option<Pixels>,
    state_keys: StateKeys,
    envs: Vec<Option<MetaWorld>>,
    current: usize,
    /// Built envs' indices, least recently used first.
    recent: Vec<usize>,
}

impl MultiTask {
    pub fn new(
        tasks: &'static [&'static str],
        pixels: Option<Pixels>,
        state_keys: StateKeys,
    ) -> Result<MultiTask> {
        for task in tasks {
            spec(task)?;
        }
        let mut envs: Vec<Option<MetaWorld>> = tasks.iter().map(|_| None).collect();
        envs[0] = Some(MetaWorld::new(tasks[0], pixels, state_keys)?);
        Ok(MultiTask {
            tasks,
            pixels,
            state_keys,
            envs,
            current: 0,
            recent: vec![0],
        })
    }

    /// The context of task `index` of `tasks` with a layout drawn from `rng`.
    pub fn context(tasks: &[&str], index: usize, rng: &mut SplitMix64) -> Vec<f64> {
        let spec = spec(tasks[index]).expect("a ported task");
        let mut context = vec![index as f64];
        context.extend(draw_layout(spec, rng));
        context
    }

    fn env(&self) -> &MetaWorld {
        self.envs[self.current]
            .as_ref()
            .expect("the current task's env is built at reset")
    }

    fn env_mut(&mut self) -> &mut MetaWorld {
        self.envs[self.current]
            .as_mut()
            .expect("the current task's env is built at reset")
    }
}

impl Env for MultiTask {
    fn action_dim(&self) -> usize {
        4
    }

    fn max_steps(&self) -> usize {
        self.env().max_steps()
    }

    fn reset(&mut self, seed: u64, context: &[f64]) -> Result<()> {
        let index = context.first().copied().unwrap_or(f64::NAN);
        if index.fract() != 0.0 || index < 0.0 || index as usize >= self.tasks.len() {
            bail!(
                "a context of {:?} starts with a task index below {}, got {context:?}",
                self.tasks,
                self.tasks.len()
            );
        }
        let index = index as usize;
        if self.envs[index].is_none() {
            let env = MetaWorld::new(self.tasks[index], self.pixels, self.state_keys)?;
            if self.recent.len() >= KEPT {
                let oldest = self.recent.remove(0);
                self.envs[oldest] = None;
            }
            self.envs[index] = Some(env);
        }
        self.recent.retain(|&i| i != index);
        self.recent.push(index);
        self.current = index;
        self.env_mut().reset(seed, &context[1..])
    }

    fn step(&mut self, action: &[f32]) -> Result<()> {
        self.env_mut().step(action)
    }

    fn observe(&mut self) -> Result<Observation> {
        self.env_mut().observe()
    }

    fn success(&self) -> bool {
        self.env().success()
    }

    fn expert_action(&self) -> Vec<f32> {
        self.env().expert_action()
    }

    fn state(&self) -> Vec<f32> {
        self.env().state()
    }
}
