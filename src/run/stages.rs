//! The stages a run trains: every pretraining stage (on the host or from device-resident data),
//! its probe encodings, and heads trained on rows of frozen features, pixels or states.

use super::*;

/// Trains a head on (observation, target) rows, batches drawn from `seed`'s streams per step.
pub(super) fn train_on_rows(
    stage: &Stage,
    learner: &mut Learner,
    seed: u64,
    train_rows: &Rows,
    val_rows: &Rows,
) -> Result<()> {
    let specs = learner.set.batch.clone();
    train(
        stage,
        learner,
        &|step| {
            let mut rng = SplitMix64::new(step_seed(seed, 0, step));
            train_rows.sample(&specs, &mut rng)
        },
        &|step| {
            let mut rng = SplitMix64::new(step_seed(seed, 1, step));
            val_rows.sample(&specs, &mut rng)
        },
    )
}

/// Every finetuned representation needs its encoder pretrained.
pub(super) fn check_stages(config: &Config) -> Result<()> {
    let Some(finetune) = &config.finetune else {
        return Ok(());
    };
    for representation in &finetune.representations {
        if let Some(objective) = representation.encoder() {
            let pretrained = config
                .pretrain
                .as_ref()
                .is_some_and(|p| p.objectives.contains(&objective));
            ensure!(
                pretrained,
                "{}: finetune.representations has {} but pretrain.objectives does not",
                config.path.display(),
                objective.name()
            );
        }
    }
    Ok(())
}

impl Run {
    pub(super) fn pretrain_keys(&self) -> Vec<ShapeKey> {
        let objectives: Vec<&str> = self
            .config
            .pretrain
            .iter()
            .flat_map(|p| p.objectives.iter().map(|o| o.name()))
            .collect();
        self.config
            .shape_keys()
            .into_iter()
            .filter(|k| objectives.contains(&k.objective.as_str()))
            .collect()
    }

    pub(super) fn pretrain_all(&self) -> Result<()> {
        let Some(pretrain) = &self.config.pretrain else {
            return Ok(());
        };
        let keys = self.pretrain_keys();
        self.record_stages(&keys)?;
        if keys
            .iter()
            .all(|k| train_loop::done_path(&self.pretrain_dir(k)).exists())
        {
            eprintln!("pretraining: every stage done, skipped");
            return Ok(());
        }
        let mut train_episodes = self.source("pretrain")?;
        let val_episodes = self.source("pretrain-eval")?;
        let device_dataset = self.device_dataset(&keys, train_episodes.as_mut())?;
        let train_sampler = TransitionSampler::new(train_episodes.as_ref())?;
        let val_sampler = TransitionSampler::new(val_episodes.as_ref())?;
        for key in &keys {
            let set = self.artifacts.shape_set(key)?;
            let dir = self.pretrain_dir(key);
            // Another run of a sweep may be training this very stage; wait for it.
            let _lock = StageLock::acquire(&dir)?;
            if train_loop::done_path(&dir).exists() {
                eprintln!("{}: done, skipped", dir.display());
                continue;
            }
            let schedule = Schedule {
                lr: pretrain.lr,
                total_steps: pretrain.steps,
            };
            let seed = self.config.seed;
            let mut learner = Learner::new(&self.artifacts, &self.client, set, seed, schedule)?;
            let stage = Stage {
                dir: dir.clone(),
                label: format!("pretrain {}-n{}", key.objective, key.nstep),
                steps: pretrain.steps,
                checkpoint_every: pretrain.checkpoint_every,
                resume: self.resume,
                head_dirs: Vec::new(),
                tensorboard: self.config.log.tensorboard,
            };
            let stream = pretrain_stream(key);
            let train_rng = |step| SplitMix64::new(training_batch_seed(seed, stream, step));
            let val_batch = |step| {
                let mut rng = SplitMix64::new(validation_batch_seed(seed, stream, step));
                val_sampler.sample(&set.batch, &mut rng)
            };
            let objective = Objective::from_name(&key.objective).expect("a pretraining key");
            if let Some(source) = pretrain.from_checkpoint.get(&objective) {
                train_loop::from_checkpoint(&stage, &mut learner, source, &val_batch)?;
                self.write_probe(set, &dir, &learner, val_episodes.as_ref())?;
                continue;
            }
            match (&device_dataset, self.config.gather_key(key)) {
                (Some(dataset), Some(gather_key)) => {
                    let gather_set = self.artifacts.shape_set(&gather_key)?;
                    let gather = Gather::new(
                        &self.artifacts,
                        &self.client,
                        gather_set,
                        dataset,
                        &set.batch,
                    )?;
                    // Only the row index goes to the sampling thread; the arrays stay here.
                    let rows = &dataset.rows;
                    train_fed(
                        &stage,
                        &mut learner,
                        &|step| gather.sample(rows, &train_sampler, &mut train_rng(step)),
                        &val_batch,
                        &|indices| gather.batch(&self.client, dataset, indices),
                    )?;
                }
                _ => train(
                    &stage,
                    &mut learner,
                    &|step| train_sampler.sample(&set.batch, &mut train_rng(step)),
                    &val_batch,
                )?,
            }
            self.write_probe(set, &dir, &learner, val_episodes.as_ref())?;
        }
        Ok(())
    }

    /// The pretraining set uploaded to the device, when `pretrain.device_frames` asks for it.
    /// Where every stage gathers its batches there, `episodes` keep no frames afterwards: the
    /// host does not hold them twice.
    pub(super) fn device_dataset(
        &self,
        keys: &[ShapeKey],
        episodes: &mut dyn EpisodeSource,
    ) -> Result<Option<DeviceDataset>> {
        let Some(gather_key) = keys.first().and_then(|k| self.config.gather_key(k)) else {
            return Ok(None);
        };
        let set = self.artifacts.shape_set(&gather_key)?;
        let origin = format!("pretrain.device_frames of {}", self.config.path.display());
        let dataset = match keys.iter().all(|k| self.config.gather_key(k).is_some()) {
            true => DeviceDataset::upload_moving(&self.client, set, episodes, &origin)?,
            false => DeviceDataset::upload(&self.client, set, episodes, &origin)?,
        };
        eprintln!(
            "pretrain: {} observations on the device ({} rows allocated); batches are gathered there",
            dataset.rows.rows(),
            gather_key.frames
        );
        Ok(Some(dataset))
    }

    /// Encodings of a fixed batch of validation frames by the trained encoder, so that anyone can
    /// check a reloaded checkpoint against them.
    pub(super) fn write_probe(
        &self,
        set: &ShapeSet,
        dir: &Path,
        learner: &Learner,
        episodes: &dyn EpisodeSource,
    ) -> Result<()> {
        let encode = Inference::new(&self.artifacts, &self.client, set, "encode")?;
        // The first frames of the first validation episode.
        let mut frames = Vec::new();
        for t in 0..encode.batch() {
            episodes.frame_into(0, t.min(episodes.len(0)), &mut frames)?;
        }
        let features = encode_frames(&encode, learner.params(), &frames)?;
        let pixels_spec = crate::artifacts::TensorSpec {
            name: "pixels".into(),
            shape: encode.input.shape.clone(),
            dtype: "uint8".into(),
        };
        let mut encodings = encode.output.clone();
        encodings.name = "encodings".into();
        let features = crate::runtime::bytes_of(&features).to_vec();
        for (file, spec, bytes) in [
            ("probe_pixels.npy", &pixels_spec, frames),
            ("probe_encodings.npy", &encodings, features),
        ] {
            crate::atomic_file::write_atomic(&dir.join(file), &crate::npy::encode(spec, &bytes)?)?;
        }
        Ok(())
    }

    /// The plain (one-head) policy shape set of `representation`.
    pub(super) fn head_set(&self, representation: Representation) -> Result<&ShapeSet> {
        let objective = match representation {
            Representation::PixelsAug => "pixels_aug",
            Representation::States => "states",
            _ => "finetune_bc",
        };
        let finetune = self
            .config
            .finetune
            .as_ref()
            .context("no finetune section")?;
        let key = self
            .config
            .shape_keys()
            .into_iter()
            .find(|k| {
                // Not a probe's head (other widths and batch) nor a vmapped one.
                k.objective == objective
                    && k.heads == 1
                    && k.action_dim == self.config.env.action_dim
                    && k.batch == finetune.batch_size
                    && representation
                        .feature_width()
                        .is_none_or(|width| k.state_dim == width)
            })
            .context("the config's finetuning shapes")?;
        self.artifacts.shape_set(&key)
    }
}
