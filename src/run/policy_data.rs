//! The finetuning data of each policy kind, as (observation, action) rows: frozen-encoder features,
//! raw pixels (Pixels+Aug crops inside its graph) or low-dimensional states. Finetuning data is
//! encoded once, without crops, as in the reference (docs/reference.md §5).

use crate::artifacts::TensorSpec;
use crate::data::Episode;
use crate::data::{HostArray, HostBatch};
use crate::runtime::{bytes_of, Buffer};
use crate::seeded::SplitMix64;
use crate::train::Inference;
use anyhow::{ensure, Result};

/// One row per transition (o_t, a_t), o_t already in the policy's input layout.
pub struct Rows {
    pub obs: Vec<u8>,
    pub row_bytes: usize,
    pub actions: Vec<f32>,
    pub action_dim: usize,
}

impl Rows {
    pub fn len(&self) -> usize {
        self.actions.len() / self.action_dim
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// A uniform batch laid out as `specs` = [obs, action].
    pub fn sample(&self, specs: &[TensorSpec], rng: &mut SplitMix64) -> Result<HostBatch> {
        ensure!(!self.is_empty(), "no finetuning transitions to sample");
        let batch = specs[0].shape[0] as usize;
        let (mut obs, mut actions) = (Vec::new(), Vec::new());
        for _ in 0..batch {
            let i = rng.below(self.len() as u64) as usize;
            obs.extend_from_slice(&self.obs[i * self.row_bytes..(i + 1) * self.row_bytes]);
            actions
                .extend_from_slice(&self.actions[i * self.action_dim..(i + 1) * self.action_dim]);
        }
        Ok(HostBatch(vec![
            HostArray::new(&specs[0], obs)?,
            HostArray::from_f32(&specs[1], &actions)?,
        ]))
    }
}

fn rows(episodes: &[Episode], mut obs_of: impl FnMut(&Episode, usize) -> Vec<u8>) -> Rows {
    let mut out = Rows {
        obs: Vec::new(),
        row_bytes: 0,
        actions: Vec::new(),
        action_dim: episodes.first().map_or(1, |e| e.action_dim),
    };
    for episode in episodes {
        for t in 0..episode.len() {
            let obs = obs_of(episode, t);
            out.row_bytes = obs.len();
            out.obs.extend_from_slice(&obs);
            out.actions.extend_from_slice(episode.action(t));
        }
    }
    out
}

pub fn pixel_rows(episodes: &[Episode]) -> Rows {
    rows(episodes, |e, t| e.frame(t).to_vec())
}

pub fn state_rows(episodes: &[Episode]) -> Rows {
    rows(episodes, |e, t| bytes_of(e.state(t)).to_vec())
}

/// Features of the frozen encoder `params`, for every observation o_0..o_{T-1}.
pub fn feature_rows(episodes: &[Episode], encode: &Inference, params: &[Buffer]) -> Result<Rows> {
    let mut frames = Vec::new();
    for episode in episodes {
        for t in 0..episode.len() {
            frames.extend_from_slice(episode.frame(t));
        }
    }
    let features = encode_frames(encode, params, &frames)?;
    let width = encode.output_width();
    let mut i = 0;
    Ok(rows(episodes, |_, _| {
        let row = bytes_of(&features[i * width..(i + 1) * width]).to_vec();
        i += 1;
        row
    }))
}

/// Encodes stacked uint8 frames in chunks of the graph's batch, padding the last chunk.
pub fn encode_frames(encode: &Inference, params: &[Buffer], frames: &[u8]) -> Result<Vec<f32>> {
    let frame_bytes = encode.input.shape[1..].iter().product::<i64>() as usize;
    let (k, width) = (encode.batch(), encode.output_width());
    ensure!(
        frames.len().is_multiple_of(frame_bytes),
        "frames are not whole images"
    );
    let mut out = Vec::with_capacity(frames.len() / frame_bytes * width);
    for chunk in frames.chunks(k * frame_bytes) {
        let mut input = chunk.to_vec();
        input.resize(k * frame_bytes, 0);
        let features = encode.run(params, &input)?;
        out.extend_from_slice(&features[..chunk.len() / frame_bytes * width]);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two 1-pixel episodes whose frame t has value 10·e + t, state t is −(10·e + t) and action t
    /// is (10·e + t, 1): every row must pair o_t with a_t of the same episode.
    fn episodes() -> Vec<Episode> {
        (0..2)
            .map(|e| {
                let len = 3 + e;
                let value = |t: usize| (10 * e + t) as f32;
                Episode {
                    image_size: 1,
                    action_dim: 2,
                    target_dim: 1,
                    state_dim: 1,
                    frames: (0..=len).flat_map(|t| [value(t) as u8; 3]).collect(),
                    actions: (0..len).flat_map(|t| [value(t), 1.0]).collect(),
                    targets: vec![0.0; len + 1],
                    states: (0..=len).map(|t| -value(t)).collect(),
                    successes: vec![false; len + 1],
                }
            })
            .collect()
    }

    #[test]
    fn every_row_pairs_an_observation_with_its_own_action() {
        let episodes = episodes();
        let (pixels, states) = (pixel_rows(&episodes), state_rows(&episodes));
        // o_0..o_{T-1} of each episode: the last frame has no action and is no row.
        assert_eq!((pixels.len(), states.len()), (7, 7));
        for i in 0..pixels.len() {
            let action = pixels.actions[2 * i];
            assert_eq!(
                pixels.obs[3 * i..3 * i + 3],
                [action as u8; 3],
                "pixel row {i}"
            );
            let state = f32::from_le_bytes(states.obs[4 * i..4 * i + 4].try_into().unwrap());
            assert_eq!(state, -states.actions[2 * i], "state row {i}");
        }
        let expected: Vec<f32> = [0., 1., 2., 10., 11., 12., 13.].to_vec();
        let firsts: Vec<f32> = pixels.actions.chunks(2).map(|a| a[0]).collect();
        assert_eq!(firsts, expected);
    }
}
