//! Policy rollouts: K environments step in lockstep with one batched policy call per step (the
//! frozen encoder's `encode`, then the head's `act`), dropout off and actions clipped to [-1, 1].
//! An episode succeeds if it is solved at any step. A vmapped head of S heads steps S × K
//! environments, head h driving environments h·K..(h+1)·K. A [`Recorder`] keeps the frames of the
//! rollouts it wants, for videos.

use crate::envs::{Observation, VecEnv};
use crate::runtime::{bytes_of, Buffer};
use crate::train::Inference;
use anyhow::{ensure, Result};

/// What the policy's `act` graph reads.
pub enum PolicyInput<'a> {
    /// Features of a frozen encoder: its `encode` graph and parameters.
    Encoded(&'a Inference, &'a [Buffer]),
    Pixels,
    States,
}

pub struct Policy<'a> {
    pub input: PolicyInput<'a>,
    pub act: &'a Inference,
    pub params: &'a [Buffer],
}

impl Policy<'_> {
    /// Actions for the observations of every environment, in calls of the graphs' batch size: one
    /// call for all of them when the batch is the pool's size, one per environment when it is 1.
    pub fn actions(&self, observed: &[(Observation, bool)]) -> Result<Vec<Vec<f32>>> {
        let k = self.act.batch();
        ensure!(
            observed.len().is_multiple_of(k),
            "{} observations for a policy batch of {k}",
            observed.len()
        );
        let mut out = Vec::with_capacity(observed.len());
        for chunk in observed.chunks(k) {
            out.extend(self.call(chunk)?);
        }
        Ok(out)
    }

    fn call(&self, observed: &[(Observation, bool)]) -> Result<Vec<Vec<f32>>> {
        let obs: Vec<u8> = match &self.input {
            PolicyInput::Encoded(encode, encoder) => {
                // A vmapped head's call spans several encoder batches (one per head).
                let mut features = Vec::new();
                for chunk in observed.chunks(encode.batch()) {
                    let pixels: Vec<u8> =
                        chunk.iter().flat_map(|(o, _)| o.pixels.clone()).collect();
                    features.extend(encode.run(encoder, &pixels)?);
                }
                bytes_of(&features).to_vec()
            }
            PolicyInput::Pixels => observed
                .iter()
                .flat_map(|(o, _)| o.pixels.clone())
                .collect(),
            PolicyInput::States => observed
                .iter()
                .flat_map(|(o, _)| bytes_of(&o.state).to_vec())
                .collect(),
        };
        let actions = self.act.run(self.params, &obs)?;
        let width = self.act.output_width();
        Ok(actions
            .chunks(width)
            .map(|a| a.iter().map(|x| x.clamp(-1.0, 1.0)).collect())
            .collect())
    }
}

/// One rollout's result.
#[derive(Clone, Debug)]
pub struct Rollout {
    pub seed: u64,
    pub success: bool,
    /// The first step at which the task was solved, if it was.
    pub first_success: Option<usize>,
}

/// What keeps the frames of some rollouts: the evaluation's videos.
pub trait Recorder {
    /// Whether to keep the frames of the rollout from `starts[index]`; asked as its group starts.
    fn wants(&self, index: usize) -> bool;
    /// A finished rollout whose frames were kept: the policy's observations up to its first
    /// success, or all of them.
    fn finished(&mut self, index: usize, rollout: &Rollout, frames: Vec<Vec<u8>>) -> Result<()>;
}

/// No videos.
impl Recorder for () {
    fn wants(&self, _: usize) -> bool {
        false
    }
    fn finished(&mut self, _: usize, _: &Rollout, _: Vec<Vec<u8>>) -> Result<()> {
        Ok(())
    }
}

/// Rolls `policy` out from every (seed, context) in `starts`, in groups of the pool's size.
pub fn evaluate(
    policy: &Policy,
    envs: &VecEnv,
    starts: &[(u64, Vec<f64>)],
    max_steps: usize,
) -> Result<Vec<Rollout>> {
    evaluate_recorded(policy, envs, starts, max_steps, &mut ())
}

/// As [`evaluate`], keeping the frames of the rollouts `recorder` wants.
pub fn evaluate_recorded(
    policy: &Policy,
    envs: &VecEnv,
    starts: &[(u64, Vec<f64>)],
    max_steps: usize,
    recorder: &mut dyn Recorder,
) -> Result<Vec<Rollout>> {
    ensure!(
        envs.len.is_multiple_of(policy.act.batch()),
        "the act graph takes {} observations, which does not divide the {} environments",
        policy.act.batch(),
        envs.len
    );
    let mut out = Vec::with_capacity(starts.len());
    for (g, group) in starts.chunks(envs.len).enumerate() {
        let base = g * envs.len;
        envs.reset_padded(group)?;
        let mut first_success = vec![None; envs.len];
        let kept: Vec<bool> = (0..group.len()).map(|j| recorder.wants(base + j)).collect();
        let mut frames: Vec<Vec<Vec<u8>>> = vec![Vec::new(); group.len()];
        for step in 0..=max_steps {
            let observed = envs.observe()?;
            for (j, (first, (obs, success))) in first_success.iter_mut().zip(&observed).enumerate()
            {
                if j < group.len() && kept[j] && first.is_none() {
                    frames[j].push(obs.pixels.clone());
                }
                if *success && first.is_none() {
                    *first = Some(step);
                }
            }
            if step == max_steps || first_success.iter().all(Option::is_some) {
                break;
            }
            envs.step(&policy.actions(&observed)?)?;
        }
        let rollouts = group
            .iter()
            .zip(first_success)
            .map(|((seed, _), first)| Rollout {
                seed: *seed,
                success: first.is_some(),
                first_success: first,
            });
        for (j, (rollout, frames)) in rollouts.zip(frames).enumerate() {
            if kept[j] {
                recorder.finished(base + j, &rollout, frames)?;
            }
            out.push(rollout);
        }
    }
    Ok(out)
}
