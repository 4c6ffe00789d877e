//! The exported graphs a config needs: its shape sets, and the key of each stage's graph.

use super::{Config, Objective, Representation};
use crate::artifacts::{ShapeKey, DEFAULT_CROP_PAD};
use anyhow::{Context, Result};

impl Config {
    /// The shape sets this config's stages need: the one derivation (`idx shapes` writes it for
    /// the exporter).
    pub fn shape_keys(&self) -> Vec<ShapeKey> {
        let env = &self.env;
        let infer = self.eval.num_envs;
        let key = |objective: &str, image, target, state, nstep, batch| ShapeKey {
            objective: objective.into(),
            image_size: image,
            action_dim: env.action_dim,
            target_dim: target,
            state_dim: state,
            nstep,
            batch,
            infer_batch: infer,
            heads: 1,
            frames: 0,
            crop_pad: DEFAULT_CROP_PAD,
            shared_crop: false,
        };
        let mut keys = Vec::new();
        if let Some(pretrain) = &self.pretrain {
            for objective in &pretrain.objectives {
                let batch = *pretrain
                    .batch_overrides
                    .get(objective)
                    .unwrap_or(&pretrain.batch_size);
                for &nstep in &pretrain.nsteps {
                    let n = objective.horizon(nstep);
                    let crop = objective.effective_crop(pretrain.crop);
                    keys.push(ShapeKey {
                        crop_pad: crop.pad,
                        shared_crop: crop.shared,
                        ..key(
                            objective.name(),
                            env.image_size,
                            env.target_dim,
                            0,
                            n,
                            batch,
                        )
                    });
                }
            }
            // One gather per batch layout of the pretraining stages (deduplicated below).
            let gathers: Vec<ShapeKey> = keys.iter().filter_map(|k| self.gather_key(k)).collect();
            keys.extend(gathers);
        }
        if let Some(finetune) = &self.finetune {
            let batch = finetune.batch_size;
            for representation in &finetune.representations {
                let Some(width) = representation.feature_width() else {
                    keys.push(match representation {
                        Representation::PixelsAug => {
                            key("pixels_aug", env.image_size, 0, 0, 1, batch)
                        }
                        _ => key("states", 0, 0, env.state_dim, 1, batch),
                    });
                    continue;
                };
                keys.push(key("finetune_bc", 0, 0, width, 1, batch));
                for &heads in &finetune.head_batches {
                    keys.push(ShapeKey {
                        heads,
                        ..key("finetune_bc", 0, 0, width, 1, batch)
                    });
                }
                if representation.brings_weights() {
                    keys.push(resnet_key(env.image_size, infer));
                }
            }
        }
        if let (Some(probe), Some(pretrain)) = (&self.probe, &self.pretrain) {
            // Regressions between the 64-d features and the state, each way (ProbePair).
            let batch = probe.batch_size;
            let head = |input: u32, output: u32| ShapeKey {
                action_dim: output,
                ..key("finetune_bc", 0, 0, input, 1, batch)
            };
            let states = |output: u32| ShapeKey {
                action_dim: output,
                ..key("states", 0, 0, env.state_dim, 1, batch)
            };
            if !pretrain.objectives.is_empty() {
                keys.extend([head(64, 64), head(64, env.state_dim), states(64)]);
            }
            keys.push(states(env.state_dim));
        }
        keys.sort_by_key(|k| k.key());
        keys.dedup();
        keys
    }

    /// The device-resident sampler's gather for a pretraining stage's batch layout, when
    /// `pretrain.device_frames` asks for one.
    pub fn gather_key(&self, pretrain_key: &ShapeKey) -> Option<ShapeKey> {
        let frames = self.pretrain.as_ref()?.device_frames?;
        Some(ShapeKey {
            objective: "gather".into(),
            state_dim: 0,
            infer_batch: 0,
            heads: 1,
            frames,
            crop_pad: DEFAULT_CROP_PAD,
            shared_crop: false,
            ..pretrain_key.clone()
        })
    }

    /// The shape set of the frozen ResNet-18 behind `imagenet` and `r3m`.
    pub fn resnet_key(&self) -> ShapeKey {
        resnet_key(self.env.image_size, self.eval.num_envs)
    }

    /// The finetuning datasets (seed indices) this run finetunes on.
    pub fn finetune_seed_indices(&self) -> Vec<usize> {
        let all = self.data.as_ref().map_or(0, |d| d.finetune_seeds);
        match self.finetune.as_ref().and_then(|f| f.seeds.clone()) {
            Some(seeds) => seeds,
            None => (0..all).collect(),
        }
    }

    /// The pretraining shape set of one objective at its first n-step horizon.
    pub fn pretrain_key(&self, objective: Objective) -> Result<ShapeKey> {
        let nstep = self.pretrain.as_ref().map(|p| p.nsteps[0]).unwrap_or(1);
        let nstep = objective.horizon(nstep);
        self.shape_keys()
            .into_iter()
            .find(|k| k.objective == objective.name() && k.nstep == nstep)
            .with_context(|| {
                format!(
                    "{} does not pretrain {} (see pretrain.objectives)",
                    self.path.display(),
                    objective.name()
                )
            })
    }
}

/// The frozen ResNet-18's shape set: pixels in, 512-d features out, no training.
fn resnet_key(image_size: u32, infer_batch: u32) -> ShapeKey {
    ShapeKey {
        objective: "resnet18".into(),
        image_size,
        action_dim: 0,
        target_dim: 0,
        state_dim: 0,
        nstep: 1,
        batch: 0,
        infer_batch,
        heads: 1,
        frames: 0,
        crop_pad: DEFAULT_CROP_PAD,
        shared_crop: false,
    }
}
