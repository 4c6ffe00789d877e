//! Expert rollouts: K environments stepped in lockstep, each episode recorded whole.

use super::Episode;
use crate::envs::VecEnv;
use anyhow::{Context, Result};

/// Rolls out the scripted expert for every (seed, context) in `episodes`, in groups of the pool's
/// size, for `steps` control steps each. The target is the observation part `target_key`.
pub fn collect_expert(
    envs: &VecEnv,
    episodes: &[(u64, Vec<f64>)],
    steps: usize,
    image_size: usize,
    target_key: &str,
) -> Result<Vec<Episode>> {
    let mut out = Vec::with_capacity(episodes.len());
    for group in episodes.chunks(envs.len) {
        envs.reset_padded(group)?;
        let mut recording: Vec<Episode> = Vec::new();
        for (t, observed) in (0..=steps).map(|t| (t, envs.observe())) {
            let observed = observed?;
            if t == 0 {
                recording = observed
                    .iter()
                    .map(|(o, _)| Episode {
                        image_size,
                        action_dim: 0,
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
            for (episode, (observation, success)) in recording.iter_mut().zip(&observed) {
                episode.frames.extend_from_slice(&observation.pixels);
                let target = observation
                    .part(target_key)
                    .with_context(|| format!("no observation part {target_key:?}"))?;
                episode.targets.extend_from_slice(target);
                episode.states.extend_from_slice(&observation.state);
                episode.successes.push(*success);
            }
            if t == steps {
                break;
            }
            let actions = envs.expert_actions()?;
            for (episode, action) in recording.iter_mut().zip(&actions) {
                episode.action_dim = action.len();
                episode.actions.extend_from_slice(action);
            }
            envs.step(&actions)?;
        }
        recording.truncate(group.len());
        out.extend(recording);
    }
    Ok(out)
}
