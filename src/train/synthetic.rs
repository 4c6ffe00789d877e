//! A synthetic dataset where the action is a function of (o, o'), for the demo and the tests.
//!
//! Each observation is a coloured square on a black image. The action a in [-1, 1]^A sets the
//! square's colour (dims 0..3 as RGB; channels no action dim sets are random), and o' shows the square moved by 3·a px. So BC can read a off
//! o, ID off (o, o'), FD can predict o' from (o, a), and the target (the square's position) is
//! predictable from o. Feature and state inputs get a = 0.9·tanh(2·x) of their first dims.

use crate::artifacts::TensorSpec;
use crate::data::{HostArray, HostBatch};
use crate::seeded::SplitMix64;
use anyhow::{bail, Result};

struct Sample {
    position: [usize; 2],
    next_position: [usize; 2],
    action: Vec<f32>,
    /// The square's free colour channels (those no action dim sets): random, so that scenes differ.
    free_colour: [u8; 3],
}

/// Draws one batch for `specs` (a shape set's batch inputs) from `seed`.
pub fn synthetic_batch(specs: &[TensorSpec], seed: u64) -> Result<HostBatch> {
    let mut rng = SplitMix64::new(seed);
    let action_spec = find(specs, "action")?;
    let (batch, action_dim) = (action_spec.shape[0] as usize, action_spec.shape[1] as usize);
    let obs = find(specs, "obs")?;
    let pixels = obs.dtype == "uint8";
    let features: Vec<f32> = if pixels {
        Vec::new()
    } else {
        (0..obs.num_elements())
            .map(|_| rng.range(-1.0, 1.0))
            .collect()
    };
    let image = if pixels { obs.shape[1] as usize } else { 0 };
    let side = (image / 4).max(3);
    let samples: Vec<Sample> = (0..batch)
        .map(|b| {
            let action: Vec<f32> = if pixels {
                (0..action_dim).map(|_| rng.range(-1.0, 1.0)).collect()
            } else {
                let width = obs.shape[1] as usize;
                (0..action_dim)
                    .map(|i| 0.9 * (2.0 * features[b * width + i % width]).tanh())
                    .collect()
            };
            let span = image.saturating_sub(side) as u64 + 1;
            let position = [rng.below(span) as usize, rng.below(span) as usize];
            let shift = |p: usize, a: f32| {
                (p as f32 + 3.0 * a).round().clamp(0.0, (span - 1) as f32) as usize
            };
            let next_position = [
                shift(position[0], action[0]),
                shift(position[1], action[1 % action_dim]),
            ];
            Sample {
                position,
                next_position,
                action,
                free_colour: [0u8; 3].map(|_| 30 + rng.below(200) as u8),
            }
        })
        .collect();

    let arrays = specs
        .iter()
        .map(|spec| match spec.name.as_str() {
            "obs" if pixels => HostArray::new(spec, render(&samples, image, side, |s| s.position)),
            "obs" => HostArray::from_f32(spec, &features),
            "next_obs" => HostArray::new(spec, render(&samples, image, side, |s| s.next_position)),
            "action" => {
                // (B, A) for policies; (B, A, n) n-step stacks of a constant action for pretraining.
                let repeat = spec.shape.get(2).copied().unwrap_or(1) as usize;
                let values: Vec<f32> = samples
                    .iter()
                    .flat_map(|s| {
                        s.action
                            .iter()
                            .flat_map(move |&a| std::iter::repeat_n(a, repeat))
                    })
                    .collect();
                HostArray::from_f32(spec, &values)
            }
            "target" => {
                let width = spec.shape[1] as usize;
                let scale = (image.saturating_sub(side)).max(1) as f32;
                let values: Vec<f32> = samples
                    .iter()
                    .flat_map(|s| {
                        (0..width).map(move |i| 2.0 * s.position[i % 2] as f32 / scale - 1.0)
                    })
                    .collect();
                HostArray::from_f32(spec, &values)
            }
            other => bail!("the synthetic dataset has no input {other:?}"),
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(HostBatch(arrays))
}

fn find<'a>(specs: &'a [TensorSpec], name: &str) -> Result<&'a TensorSpec> {
    match specs.iter().find(|s| s.name == name) {
        Some(spec) => Ok(spec),
        None => bail!("batch has no {name:?} input"),
    }
}

/// Renders each sample's square at `position(sample)`, coloured by its action, as uint8 HWC.
fn render(
    samples: &[Sample],
    image: usize,
    side: usize,
    position: impl Fn(&Sample) -> [usize; 2],
) -> Vec<u8> {
    let mut pixels = vec![0u8; samples.len() * image * image * 3];
    for (b, sample) in samples.iter().enumerate() {
        let colour: Vec<u8> = (0..3)
            .map(|c| match sample.action.get(c) {
                Some(a) => (128.0 + 100.0 * a).round() as u8,
                None => sample.free_colour[c],
            })
            .collect();
        let [row, col] = position(sample);
        for y in row..row + side {
            for x in col..col + side {
                let at = ((b * image + y) * image + x) * 3;
                pixels[at..at + 3].copy_from_slice(&colour);
            }
        }
    }
    pixels
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(name: &str, shape: &[i64], dtype: &str) -> TensorSpec {
        TensorSpec {
            name: name.into(),
            shape: shape.to_vec(),
            dtype: dtype.into(),
        }
    }

    #[test]
    fn same_seed_same_batch_and_action_sets_colour() {
        let specs = [
            spec("obs", &[4, 24, 24, 3], "uint8"),
            spec("next_obs", &[4, 24, 24, 3], "uint8"),
            spec("action", &[4, 2, 1], "float32"),
            spec("target", &[4, 2], "float32"),
        ];
        let a = synthetic_batch(&specs, 7).unwrap();
        let b = synthetic_batch(&specs, 7).unwrap();
        assert_eq!(a.0[0].bytes, b.0[0].bytes);
        let actions: Vec<f32> = a.0[2]
            .bytes
            .chunks(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect();
        // The brightest red in sample 0's image is 128 + 100·a0.
        let red = a.0[0].bytes[..24 * 24 * 3]
            .chunks(3)
            .map(|p| p[0])
            .max()
            .unwrap();
        assert_eq!(red, (128.0 + 100.0 * actions[0]).round() as u8);
        assert_ne!(a.0[0].bytes, synthetic_batch(&specs, 8).unwrap().0[0].bytes);
    }
}
