//! Expert rollouts: K environments stepped in lockstep, each episode recorded whole.

use super::Episode;
use crate::envs::VecEnv;
use anyhow::{Context, Result};

/// What an expert episode records, and when it ends.
#[derive(Clone, Copy, Debug)]
pub struct Recording<'a> {
    /// Agent steps after the reset, at most.
    pub steps: usize,
    pub image_size: usize,
    pub action_dim: usize,
    /// The observation part stored as the episode's target.
    pub target_key: &'a str,
    /// End an episode at its first success (Meta-World), rather than run it to `steps`.
    pub stop_on_success: bool,
}

/// Rolls out the scripted expert for every (seed, context) in `episodes`, in groups of the pool's
/// size, as `recording` says.
pub fn collect_expert(
    envs: &VecEnv,
    episodes: &[(u64, Vec<f64>)],
    recording: Recording,
) -> Result<Vec<Episode>> {
    let target_key = recording.target_key;
    let mut out = Vec::with_capacity(episodes.len());
    for group in episodes.chunks(envs.len) {
        envs.reset_padded(group)?;
        let mut recorded: Vec<Episode> = Vec::new();
        let mut done = vec![false; envs.len];
        for t in 0..=recording.steps {
            let observed = envs.observe()?;
            if t == 0 {
                recorded = observed
                    .iter()
                    .map(|(o, _)| Episode {
                        image_size: recording.image_size,
                        action_dim: recording.action_dim,
                        target_dim: o.part(target_key).map_or(0, |p| p.len()),
                        state_dim: o.state.len(),
                        frames: Vec::new(),
                        actions: Vec::new(),
                        targets: Vec::new(),
                        states: Vec::new(),
                        successes: Vec::new(),
                    })
                    .collect();
            }
            for ((episode, (observation, success)), done) in
                recorded.iter_mut().zip(&observed).zip(done.iter_mut())
            {
                if *done {
                    continue;
                }
                episode.frames.extend_from_slice(&observation.pixels);
                let target = observation
                    .part(target_key)
                    .with_context(|| format!("no observation part {target_key:?}"))?;
                episode.targets.extend_from_slice(target);
                episode.states.extend_from_slice(&observation.state);
                episode.successes.push(*success);
                *done = recording.stop_on_success && *success;
            }
            if t == recording.steps || done[..group.len()].iter().all(|&d| d) {
                break;
            }
            let actions = envs.expert_actions()?;
            for ((episode, action), done) in recorded.iter_mut().zip(&actions).zip(&done) {
                if !done {
                    episode.actions.extend_from_slice(action);
                }
            }
            envs.step(&actions)?;
        }
        recorded.truncate(group.len());
        out.extend(recorded);
    }
    Ok(out)
}
