//! N environments stepped together on a pool of worker threads.
//!
//! Each worker builds and owns its environments (a renderer's EGL context belongs to the thread
//! that made it), and environment i always sees exactly its own seed, context and actions, so the
//! results do not depend on the thread count.

use super::{Env, Observation};
use anyhow::{anyhow, Context, Result};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;

/// Builds one environment; called on the worker thread that will own it.
pub type EnvFactory = Arc<dyn Fn() -> Result<Box<dyn Env>> + Send + Sync>;

enum Command {
    Reset(Vec<(u64, Vec<f64>)>),
    Step(Vec<Vec<f32>>),
    Advance(Vec<Advance>),
    Observe,
    States,
    Expert,
}

/// What one environment does in [`VecEnv::advance`]: step with an action, or start an episode.
#[derive(Clone, Debug)]
pub enum Advance {
    Step(Vec<f32>),
    Reset(u64, Vec<f64>),
}

enum Reply {
    Done,
    Observations(Vec<(Observation, bool)>),
    States(Vec<(Vec<f32>, bool)>),
    Actions(Vec<Vec<f32>>),
}

struct Worker {
    commands: Sender<Command>,
    replies: Receiver<Result<Reply>>,
    handle: Option<JoinHandle<()>>,
    envs: usize,
}

pub struct VecEnv {
    workers: Vec<Worker>,
    pub len: usize,
}

impl VecEnv {
    /// `count` environments from `factory`, split into contiguous chunks over `threads` workers.
    pub fn new(factory: EnvFactory, count: usize, threads: usize) -> Result<VecEnv> {
        let threads = threads.clamp(1, count.max(1));
        let mut workers = Vec::new();
        for t in 0..threads {
            let envs = count / threads + usize::from(t < count % threads);
            let (commands, inbox) = channel::<Command>();
            let (outbox, replies) = channel::<Result<Reply>>();
            let factory = factory.clone();
            let handle = std::thread::Builder::new()
                .name(format!("env-worker-{t}"))
                .spawn(move || serve(factory, envs, inbox, outbox))
                .context("spawning an environment worker")?;
            workers.push(Worker {
                commands,
                replies,
                handle: Some(handle),
                envs,
            });
        }
        let vec_env = VecEnv {
            workers,
            len: count,
        };
        vec_env
            .gather(|_| Command::Observe)
            .context("building the environments")?;
        Ok(vec_env)
    }

    /// Sends each worker its command, then collects the replies in environment order.
    fn gather(
        &self,
        mut command: impl FnMut(std::ops::Range<usize>) -> Command,
    ) -> Result<Vec<Reply>> {
        let mut start = 0;
        for worker in &self.workers {
            let range = start..start + worker.envs;
            start = range.end;
            worker
                .commands
                .send(command(range))
                .map_err(|_| anyhow!("an environment worker died"))?;
        }
        self.workers
            .iter()
            .map(|w| {
                w.replies
                    .recv()
                    .map_err(|_| anyhow!("an environment worker died"))?
            })
            .collect()
    }

    pub fn reset(&self, episodes: &[(u64, Vec<f64>)]) -> Result<()> {
        self.check_len(episodes.len())?;
        self.gather(|range| Command::Reset(episodes[range].to_vec()))?;
        Ok(())
    }

    /// Resets up to `len` environments to `episodes`; the rest repeat the first episode, so that a
    /// last, short group of a longer list still steps every environment. Callers drop those extra
    /// results.
    pub fn reset_padded(&self, episodes: &[(u64, Vec<f64>)]) -> Result<()> {
        anyhow::ensure!(
            !episodes.is_empty() && episodes.len() <= self.len,
            "{} episodes for {} environments",
            episodes.len(),
            self.len
        );
        let mut padded = episodes.to_vec();
        padded.resize(self.len, episodes[0].clone());
        self.reset(&padded)
    }

    pub fn step(&self, actions: &[Vec<f32>]) -> Result<()> {
        self.check_len(actions.len())?;
        self.gather(|range| Command::Step(actions[range].to_vec()))?;
        Ok(())
    }

    /// Steps some environments and resets the others (Gymnasium's autoreset), each as told.
    pub fn advance(&self, per_env: &[Advance]) -> Result<()> {
        self.check_len(per_env.len())?;
        self.gather(|range| Command::Advance(per_env[range].to_vec()))?;
        Ok(())
    }

    /// Every environment's observation and success flag.
    pub fn observe(&self) -> Result<Vec<(Observation, bool)>> {
        let mut all = Vec::with_capacity(self.len);
        for reply in self.gather(|_| Command::Observe)? {
            if let Reply::Observations(chunk) = reply {
                all.extend(chunk);
            }
        }
        Ok(all)
    }

    /// Every environment's low-dimensional state and success flag, without rendering.
    pub fn states(&self) -> Result<Vec<(Vec<f32>, bool)>> {
        let mut all = Vec::with_capacity(self.len);
        for reply in self.gather(|_| Command::States)? {
            if let Reply::States(chunk) = reply {
                all.extend(chunk);
            }
        }
        Ok(all)
    }

    pub fn expert_actions(&self) -> Result<Vec<Vec<f32>>> {
        let mut all = Vec::with_capacity(self.len);
        for reply in self.gather(|_| Command::Expert)? {
            if let Reply::Actions(chunk) = reply {
                all.extend(chunk);
            }
        }
        Ok(all)
    }

    fn check_len(&self, n: usize) -> Result<()> {
        anyhow::ensure!(n == self.len, "{n} inputs for {} environments", self.len);
        Ok(())
    }
}

impl Drop for VecEnv {
    fn drop(&mut self) {
        for worker in &mut self.workers {
            // Closing the channel ends the worker's loop.
            let (closed, _) = channel();
            worker.commands = closed;
            if let Some(handle) = worker.handle.take() {
                let _ = handle.join();
            }
        }
    }
}

fn serve(
    factory: EnvFactory,
    count: usize,
    inbox: Receiver<Command>,
    outbox: Sender<Result<Reply>>,
) {
    let envs: Result<Vec<Box<dyn Env>>> = (0..count).map(|_| factory()).collect();
    let mut envs = match envs {
        Ok(envs) => envs,
        Err(error) => {
            // Answer every command with the construction error until the pool is dropped.
            let message = format!("{error:#}");
            for _ in inbox {
                let _ = outbox.send(Err(anyhow!("{message}")));
            }
            return;
        }
    };
    for command in inbox {
        let reply = match command {
            Command::Reset(episodes) => envs
                .iter_mut()
                .zip(episodes)
                .try_for_each(|(env, (seed, context))| env.reset(seed, &context))
                .map(|_| Reply::Done),
            Command::Step(actions) => envs
                .iter_mut()
                .zip(actions)
                .try_for_each(|(env, a)| env.step(&a))
                .map(|_| Reply::Done),
            Command::Advance(per_env) => envs
                .iter_mut()
                .zip(per_env)
                .try_for_each(|(env, what)| match what {
                    Advance::Step(action) => env.step(&action),
                    Advance::Reset(seed, context) => env.reset(seed, &context),
                })
                .map(|_| Reply::Done),
            Command::Observe => envs
                .iter_mut()
                .map(|env| Ok((env.observe()?, env.success())))
                .collect::<Result<Vec<_>>>()
                .map(Reply::Observations),
            Command::States => Ok(Reply::States(
                envs.iter()
                    .map(|env| (env.state(), env.success()))
                    .collect(),
            )),
            Command::Expert => Ok(Reply::Actions(
                envs.iter().map(|env| env.expert_action()).collect(),
            )),
        };
        if outbox.send(reply).is_err() {
            return;
        }
    }
}

/// The simulation worker threads to use when the user names none: every core.
pub fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
