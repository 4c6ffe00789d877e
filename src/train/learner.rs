//! An objective-agnostic learner: the exported init / train_step / eval_step of one shape set, with
//! the training state held on the device.

use crate::artifacts::{Artifacts, ShapeSet};
use crate::checkpoint;
use crate::runtime::{Buffer, Client, Executable};
use crate::seeded::jax_key_data;
use anyhow::{bail, ensure, Context, Result};
use std::path::Path;
use std::sync::Arc;

/// One step's metrics, named as the manifest lists them.
#[derive(Clone, Debug)]
pub struct Metrics {
    pub names: Vec<String>,
    pub values: Vec<f32>,
}

impl Metrics {
    pub fn get(&self, name: &str) -> Option<f32> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.values[i])
    }

    pub fn loss(&self) -> f32 {
        self.get("loss").expect("every objective reports `loss`")
    }

    /// A vmapped shape set's metrics (heads × names, row-major), one `Metrics` per head.
    pub fn per_head(&self) -> Vec<Metrics> {
        self.values
            .chunks(self.names.len().max(1))
            .map(|values| Metrics {
                names: self.names.clone(),
                values: values.to_vec(),
            })
            .collect()
    }
}

/// Schedule settings, passed to train_step as `hparams` = (base lr, schedule length).
#[derive(Clone, Copy, Debug)]
pub struct Schedule {
    pub lr: f32,
    pub total_steps: u64,
}

pub struct Learner {
    pub set: ShapeSet,
    client: Client,
    train: Arc<Executable>,
    eval: Arc<Executable>,
    /// params, Adam mu, Adam nu, step: the manifest's state order. Donated to every train step.
    state: Vec<Buffer>,
    rng: Buffer,
    hparams: Buffer,
    pub steps_done: u64,
}

impl Learner {
    /// Compiles the shape set's graphs and initializes the state on the device from `seed`.
    pub fn new(
        artifacts: &Artifacts,
        client: &Client,
        set: &ShapeSet,
        seed: u64,
        schedule: Schedule,
    ) -> Result<Learner> {
        Learner::with_seeds(artifacts, client, set, &[seed], schedule)
    }

    /// As [`Learner::new`], for a shape set of `seeds.len()` vmapped heads: head h starts from
    /// seeds[h] exactly as a plain learner seeded with it would.
    pub fn with_seeds(
        artifacts: &Artifacts,
        client: &Client,
        set: &ShapeSet,
        seeds: &[u64],
        schedule: Schedule,
    ) -> Result<Learner> {
        let heads = set.shape.heads.max(1) as usize;
        ensure!(
            seeds.len() == heads,
            "{} has {heads} heads, given {} seeds",
            set.shape.key(),
            seeds.len()
        );
        let init = artifacts.compile(client, set, "init")?;
        let train = artifacts.compile(client, set, "train_step")?;
        let eval = artifacts.compile(client, set, "eval_step")?;
        let keys: Vec<u32> = seeds.iter().flat_map(|&s| jax_key_data(s)).collect();
        let rng_shape = &set.graph("init")?.inputs[0].shape;
        let rng = client.upload_u32(&keys, rng_shape)?;
        let state = init.execute(Vec::new(), &[&rng]).context("running init")?;
        if state.len() != set.num_state {
            bail!(
                "init returned {} arrays, the manifest says {}",
                state.len(),
                set.num_state
            );
        }
        let hparams = client.upload_f32(&[schedule.lr, schedule.total_steps as f32], &[2])?;
        Ok(Learner {
            set: set.clone(),
            client: client.clone(),
            train,
            eval,
            state,
            rng,
            hparams,
            steps_done: 0,
        })
    }

    pub fn client(&self) -> &Client {
        &self.client
    }

    /// Floating-point operations of one train step by XLA's cost analysis, where the plugin gives one.
    pub fn step_flops(&self) -> Result<Option<f64>> {
        Ok(self.train.cost_analysis()?.and_then(|properties| {
            properties
                .into_iter()
                .find(|(name, _)| name == "flops")
                .map(|(_, flops)| flops)
        }))
    }

    /// One update on a device batch (in the manifest's batch order). Only the metrics come back.
    pub fn step(&mut self, batch: &[Buffer]) -> Result<Metrics> {
        let mut borrowed: Vec<&Buffer> = batch.iter().collect();
        borrowed.push(&self.rng);
        borrowed.push(&self.hparams);
        let state = std::mem::take(&mut self.state);
        let mut outputs = self.train.execute(state, &borrowed)?;
        let metrics = outputs.pop().context("train_step returned no metrics")?;
        self.state = outputs;
        self.steps_done += 1;
        let metrics = self.metrics("train_step", &metrics)?;
        if let Some(bad) = metrics
            .values
            .iter()
            .zip(&metrics.names)
            .find(|(v, _)| !v.is_finite())
        {
            bail!(
                "{} produced a non-finite {} ({}) at step {}; the run stops here",
                self.set.shape.objective,
                bad.1,
                bad.0,
                self.steps_done
            );
        }
        Ok(metrics)
    }

    /// Losses with dropout and augmentation off.
    pub fn evaluate(&self, batch: &[Buffer]) -> Result<Metrics> {
        let mut borrowed: Vec<&Buffer> = self.params().iter().collect();
        borrowed.extend(batch.iter());
        let outputs = self.eval.execute(Vec::new(), &borrowed)?;
        self.metrics("eval_step", &outputs[0])
    }

    /// The parameter buffers, which encode / act / eval_step take first.
    pub fn params(&self) -> &[Buffer] {
        &self.state[..self.set.num_params]
    }

    /// Writes the whole state (params and optimizer) as a checkpoint in `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        let arrays = self
            .state
            .iter()
            .map(|b| b.to_bytes())
            .collect::<std::result::Result<Vec<_>, _>>()?;
        checkpoint::save(
            dir,
            &self.set.shape.key(),
            self.steps_done,
            self.set.num_params,
            self.set.state_specs()?,
            &arrays,
        )
    }

    /// Replaces the state with the checkpoint in `dir`, continuing from its step.
    pub fn restore(&mut self, dir: &Path) -> Result<()> {
        let saved = checkpoint::load(dir, &self.set.shape.key())?;
        self.state = upload_state(&self.client, &self.set, dir, &saved, self.set.num_state)?;
        self.steps_done = saved.layout.step;
        Ok(())
    }

    fn metrics(&self, graph: &str, buffer: &Buffer) -> Result<Metrics> {
        Ok(Metrics {
            names: self.set.graph(graph)?.metrics.clone(),
            values: buffer.to_f32()?,
        })
    }
}

/// The first `count` arrays of `saved` (the checkpoint in `dir`), uploaded, after checking they are
/// laid out as `set`'s state.
fn upload_state(
    client: &Client,
    set: &ShapeSet,
    dir: &Path,
    saved: &checkpoint::Checkpoint,
    count: usize,
) -> Result<Vec<Buffer>> {
    let expected = set.state_specs()?;
    for (want, got) in expected.iter().zip(&saved.specs) {
        ensure!(
            want.name == got.name && want.shape == got.shape && want.dtype == got.dtype,
            "{}: array {} is {:?} {}, the manifest says {} {:?} {}; re-run the stage",
            dir.display(),
            got.name,
            got.shape,
            got.dtype,
            want.name,
            want.shape,
            want.dtype
        );
    }
    ensure!(
        saved.specs.len() == expected.len(),
        "{}: {} arrays, the manifest's state has {}",
        dir.display(),
        saved.specs.len(),
        expected.len()
    );
    expected
        .iter()
        .zip(&saved.arrays)
        .take(count)
        .map(|(spec, bytes)| Ok(client.upload(bytes, spec.element_type()?, &spec.shape)?))
        .collect()
}

/// The parameters of a trained learner, from its checkpoint, for encode / act.
pub fn load_params(client: &Client, set: &ShapeSet, dir: &Path) -> Result<Vec<Buffer>> {
    let saved = checkpoint::load(dir, &set.shape.key())?;
    upload_state(client, set, dir, &saved, set.num_params)
}
