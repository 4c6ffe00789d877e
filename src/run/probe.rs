//! The representation probes (docs/reference.md §6): a BC head (MLP 256-256, dropout 0.1, tanh output)
//! regresses one side from another on the first `probe.episodes` pretraining episodes, where a
//! side is a pretrained encoder's 64-d features or the low-dimensional state; validation is on
//! `pretrain-eval`. Every ordered pair runs (the cross-representation matrix, representation →
//! state, state → representation and state → state), each a resumable stage. The run's
//! `probes.json` gathers each pair's last train and validation loss for `idx report`.

use super::{feature_rows, state_rows, step_seed, train_loop, Rows, Run, Stage};
use crate::artifacts::ShapeKey;
use crate::config::Objective;
use crate::data::Episode;
use crate::stage_lock::StageLock;
use crate::train::{load_params, Inference, Learner, Schedule};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// One probe's result, as `probes.json` lists it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ProbeResult {
    pub source: String,
    pub target: String,
    pub train_loss: f64,
    pub val_loss: f64,
}

/// A side's values on the train and validation episodes: one row of `width` floats per step.
struct Side {
    name: String,
    train: Vec<f32>,
    val: Vec<f32>,
    width: usize,
}

fn floats(rows: &Rows) -> Vec<f32> {
    rows.obs
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

impl Run {
    pub(super) fn probe_all(&self) -> Result<()> {
        let (Some(probe), Some(pretrain)) = (&self.config.probe, &self.config.pretrain) else {
            return Ok(());
        };
        let mut objectives: Vec<Objective> = pretrain.objectives.clone();
        objectives.dedup();
        let names: Vec<String> = std::iter::once("state".to_string())
            .chain(objectives.iter().map(|o| o.name().to_string()))
            .collect();
        let pairs: Vec<(usize, usize)> = (0..names.len())
            .flat_map(|s| (0..names.len()).map(move |t| (s, t)))
            .collect();
        let dirs: Vec<PathBuf> = pairs
            .iter()
            .map(|&(s, t)| self.probe_dir(&names[s], &names[t]))
            .collect();
        if dirs.iter().any(|d| !train_loop::done_path(d).exists()) {
            let train_episodes = self.load("pretrain", Some(probe.episodes))?;
            let val_episodes = self.load("pretrain-eval", None)?;
            let mut sides = vec![Side {
                name: "state".into(),
                train: floats(&state_rows(&train_episodes)),
                val: floats(&state_rows(&val_episodes)),
                width: self.config.env.state_dim as usize,
            }];
            for &objective in &objectives {
                sides.push(self.encoded(objective, &train_episodes, &val_episodes)?);
            }
            for (&(s, t), dir) in pairs.iter().zip(&dirs) {
                self.probe_one(&sides[s], &sides[t], dir)?;
            }
        }
        let mut results = Vec::new();
        for (&(s, t), dir) in pairs.iter().zip(&dirs) {
            let last = |file: &str| {
                super::csv_log::last_value(&dir.join(file), "actor_loss")
                    .with_context(|| format!("{}: no actor_loss logged", dir.join(file).display()))
            };
            results.push(ProbeResult {
                source: names[s].clone(),
                target: names[t].clone(),
                train_loss: last("train.csv")?,
                val_loss: last("val.csv")?,
            });
        }
        crate::atomic_file::write_atomic(
            &self.dir.join("probes.json"),
            &serde_json::to_vec_pretty(&results)?,
        )
    }

    /// The frozen encoder's features of every frame of both splits.
    fn encoded(&self, objective: Objective, train: &[Episode], val: &[Episode]) -> Result<Side> {
        let set = self
            .artifacts
            .shape_set(&self.config.pretrain_key(objective)?)?;
        let params = load_params(&self.client, set, &self.pretrain_dir(&set.shape))?;
        let encode = Inference::new(&self.artifacts, &self.client, set, "encode")?;
        Ok(Side {
            name: objective.name().into(),
            train: floats(&feature_rows(train, &encode, &params)?),
            val: floats(&feature_rows(val, &encode, &params)?),
            width: encode.output_width(),
        })
    }

    /// A probe's directory: the run's own, or (in a sweep) shared by every run with the same
    /// encoders, data and probe settings.
    fn probe_dir(&self, source: &str, target: &str) -> PathBuf {
        let name = format!("{source}-to-{target}");
        match &self.shared {
            Some(shared) => {
                let probe = format!("{:?}", self.config.probe);
                let nstep = self.config.pretrain.as_ref().map_or(1, |p| p.nsteps[0]);
                let key = super::short_key(&[&shared.key, &probe, &nstep.to_string()]);
                shared.root.join("probe").join(format!("{name}-{key}"))
            }
            None => self.dir.join("probe").join(name),
        }
    }

    fn probe_one(&self, source: &Side, target: &Side, dir: &std::path::Path) -> Result<()> {
        let probe = self.config.probe.as_ref().expect("checked by the caller");
        let _lock = StageLock::acquire(dir)?;
        if train_loop::done_path(dir).exists() {
            return Ok(());
        }
        let rows = |from: &[f32], to: &[f32]| Rows {
            obs: crate::runtime::bytes_of(from).to_vec(),
            row_bytes: source.width * 4,
            actions: to.to_vec(),
            action_dim: target.width,
        };
        let (train_rows, val_rows) = (
            rows(&source.train, &target.train),
            rows(&source.val, &target.val),
        );
        let key = self.probe_key(source, target)?;
        let set = self.artifacts.shape_set(&key)?;
        let name = format!("{}-to-{}", source.name, target.name);
        let seed = step_seed(self.config.seed, super::stream_of(&name), 0);
        let schedule = Schedule {
            lr: probe.lr,
            total_steps: probe.steps,
        };
        let mut learner = Learner::new(&self.artifacts, &self.client, set, seed, schedule)?;
        let stage = Stage {
            dir: dir.to_path_buf(),
            label: format!("probe {name}"),
            steps: probe.steps,
            checkpoint_every: probe.checkpoint_every,
            resume: self.resume,
            head_dirs: Vec::new(),
            tensorboard: self.config.log.tensorboard,
        };
        super::train_on_rows(&stage, &mut learner, seed, &train_rows, &val_rows)?;
        Ok(())
    }

    /// The head that regresses `target` from `source`: the feature head, or the state policy.
    fn probe_key(&self, source: &Side, target: &Side) -> Result<ShapeKey> {
        let objective = match source.name.as_str() {
            "state" => "states",
            _ => "finetune_bc",
        };
        let probe_batch = self.config.probe.as_ref().map(|p| p.batch_size);
        self.config
            .shape_keys()
            .into_iter()
            .find(|k| {
                k.objective == objective
                    && k.action_dim as usize == target.width
                    && k.state_dim as usize == source.width
                    && Some(k.batch) == probe_batch
                    && k.heads == 1
            })
            .with_context(|| format!("no exported probe head {} -> {}", source.name, target.name))
    }
}

/// Each run's probe results, read back (for `idx report`).
pub fn read_probes(run_dir: &std::path::Path) -> Option<Vec<ProbeResult>> {
    let bytes = std::fs::read(run_dir.join("probes.json")).ok()?;
    serde_json::from_slice(&bytes).ok()
}
