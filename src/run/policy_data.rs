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
