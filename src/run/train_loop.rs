//! One training stage (pretraining an encoder, or finetuning a policy): the exported train step in a
//! loop, with train.csv at the first step and every 10, val.csv every 100, checkpoints, resume,
//! and a clean stop on SIGINT or a non-finite loss that leaves the last good checkpoint in place. A
//! vmapped learner of S heads logs each head's metrics to that head's own directory
//! (`Stage::head_dirs`).

use super::stage_log::StageLog;
use crate::checkpoint;
use crate::data::HostBatch;
use crate::runtime::Buffer;
use crate::train::Learner;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::mpsc::Receiver;
use std::time::Instant;

const TRAIN_LOG_EVERY: u64 = 10;
/// Batches sampled ahead on a background thread while the device runs the current step.
const PREFETCH: usize = 4;
const VAL_EVERY: u64 = 100;

/// What a finished stage records in its `done.json`.
#[derive(Debug, Serialize, Deserialize)]
pub struct Done {
    pub steps: u64,
    pub wall_seconds: f64,
    pub final_loss: f32,
}

pub struct Stage {
    pub dir: PathBuf,
    pub label: String,
    pub steps: u64,
    pub checkpoint_every: u64,
    pub resume: bool,
    /// Where a vmapped learner's heads log their train.csv and val.csv, one directory per head;
    /// empty for a plain learner, which logs to `dir`.
    pub head_dirs: Vec<PathBuf>,
    /// Mirror the logs as TensorBoard events (`log.tensorboard`).
    pub tensorboard: bool,
}

pub fn done_path(dir: &Path) -> PathBuf {
    dir.join("done.json")
}

/// A step's batch; it must depend on the step alone, so that a resumed stage sees exactly the
/// batches an uninterrupted one would (and so that it can be sampled ahead, on another thread).
pub type BatchFn<'a> = &'a (dyn Fn(u64) -> Result<HostBatch> + Sync);

/// How a sampled training batch reaches the device: copied whole, or, for device-resident
/// sampling, as row indices that an exported gather turns into the batch there.
pub type FeedFn<'a> = &'a dyn Fn(&HostBatch) -> Result<Vec<Buffer>>;

/// Trains `learner` to `stage.steps` on batches copied from the host, or restores it if the stage
/// already finished.
pub fn train(
    stage: &Stage,
    learner: &mut Learner,
    train_batch: BatchFn,
    val_batch: BatchFn,
) -> Result<()> {
    let client = learner.client().clone();
    train_fed(stage, learner, train_batch, val_batch, &|batch| {
        batch.upload(&client)
    })
}

/// Completes `stage` from the checkpoint in `source` instead of training (`pretrain.from_checkpoint`):
/// the state is copied into the stage's directory, and done.json records the checkpoint's step and
/// the loss of the first validation batch.
pub fn from_checkpoint(
    stage: &Stage,
    learner: &mut Learner,
    source: &Path,
    val_batch: BatchFn,
) -> Result<()> {
    std::fs::create_dir_all(&stage.dir)
        .with_context(|| format!("creating {}", stage.dir.display()))?;
    learner
        .restore(source)
        .with_context(|| format!("{}: starting from {}", stage.label, source.display()))?;
    learner.save(&stage.dir)?;
    let client = learner.client().clone();
    let loss = learner.evaluate(&val_batch(1)?.upload(&client)?)?.loss();
    let done = Done {
        steps: learner.steps_done,
        wall_seconds: 0.0,
        final_loss: loss,
    };
    crate::atomic_file::write_atomic(&done_path(&stage.dir), &serde_json::to_vec_pretty(&done)?)?;
    eprintln!(
        "{}: from {} ({} steps), validation loss {loss:.4}",
        stage.label,
        source.display(),
        done.steps
    );
    Ok(())
}

/// As [`train`], with `train_batch`'s output brought to the device by `feed`.
pub fn train_fed(
    stage: &Stage,
    learner: &mut Learner,
    train_batch: BatchFn,
    val_batch: BatchFn,
    feed: FeedFn,
) -> Result<()> {
    std::fs::create_dir_all(&stage.dir)
        .with_context(|| format!("creating {}", stage.dir.display()))?;
    if done_path(&stage.dir).exists() {
        learner.restore(&stage.dir)?;
        eprintln!(
            "{}: done, skipped ({} steps)",
            stage.label, learner.steps_done
        );
        return Ok(());
    }
    let mut resume_from = None;
    if checkpoint::exists(&stage.dir) {
        if !stage.resume {
            bail!(
                "{}: an earlier run stopped part-way ({} holds a checkpoint); pass --resume to \
                 continue from it, or delete the directory to start the stage again",
                stage.label,
                stage.dir.display()
            );
        }
        learner.restore(&stage.dir)?;
        resume_from = Some(learner.steps_done);
        eprintln!(
            "{}: resuming from the checkpoint at step {}",
            stage.label, learner.steps_done
        );
    }
    let train_names = learner.set.graph("train_step")?.metrics.clone();
    let val_names = learner.set.graph("eval_step")?.metrics.clone();
    let mut train_columns = train_names.clone();
    train_columns.push("steps_per_second".into());
    let log_dirs = match stage.head_dirs.is_empty() {
        true => std::slice::from_ref(&stage.dir),
        false => stage.head_dirs.as_slice(),
    };
    let mut logs = Vec::new();
    for dir in log_dirs {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        logs.push(StageLog::open(
            dir,
            &train_columns,
            &val_names,
            resume_from,
            stage.tensorboard,
        )?);
    }

    let bar = crate::progress::bar(stage.steps, &stage.label, "steps");
    bar.set_position(learner.steps_done);
    let start = Instant::now();
    let first = learner.steps_done + 1;
    let loss = std::thread::scope(|scope| {
        let (sender, batches) = std::sync::mpsc::sync_channel(PREFETCH);
        scope.spawn(move || {
            for step in first..=stage.steps {
                // A closed channel means the loop stopped, so sampling stops too.
                if sender.send(train_batch(step)).is_err() {
                    return;
                }
            }
        });
        let result = run_steps(stage, learner, &batches, val_batch, feed, &mut logs, &bar);
        // Dropping the receiver unblocks the sampling thread, so the scope can join it.
        drop(batches);
        result
    })?;
    bar.finish_and_clear();
    let done = Done {
        steps: learner.steps_done,
        wall_seconds: start.elapsed().as_secs_f64(),
        final_loss: loss,
    };
    crate::atomic_file::write_atomic(&done_path(&stage.dir), &serde_json::to_vec_pretty(&done)?)?;
    eprintln!(
        "{}: {} steps in {:.1} s, final loss {:.4}",
        stage.label, done.steps, done.wall_seconds, loss
    );
    Ok(())
}

/// The steps themselves, on batches from the sampling thread; returns the last loss.
fn run_steps(
    stage: &Stage,
    learner: &mut Learner,
    batches: &Receiver<Result<HostBatch>>,
    val_batch: BatchFn,
    feed: FeedFn,
    logs: &mut [StageLog],
    bar: &indicatif::ProgressBar,
) -> Result<f32> {
    let client = learner.client().clone();
    let (mut window_start, mut window_steps) = (Instant::now(), 0u64);
    let mut loss = f32::NAN;
    while learner.steps_done < stage.steps {
        let step = learner.steps_done + 1;
        let sampled = batches.recv().context("the batch sampler stopped")??;
        let batch: Vec<Buffer> = feed(&sampled)?;
        let metrics = learner.step(&batch).map_err(|e| {
            let last = checkpoint::load(&stage.dir, &learner.set.shape.key())
                .map(|c| format!("the last good checkpoint (step {}) is kept", c.layout.step))
                .unwrap_or_else(|_| "no checkpoint was written yet".into());
            e.context(format!("{}: stopped at step {step}; {last}", stage.label))
        })?;
        let heads = metrics.per_head();
        // The mean over heads: a plain learner's loss, a vmapped one's average.
        loss = heads.iter().map(|m| m.loss()).sum::<f32>() / heads.len() as f32;
        window_steps += 1;
        // The first step's row records the loss at initialization.
        if step == 1 || step.is_multiple_of(TRAIN_LOG_EVERY) || step == stage.steps {
            let rate = window_steps as f64 / window_start.elapsed().as_secs_f64();
            for (log, head) in logs.iter_mut().zip(&heads) {
                let mut row: Vec<f64> = head.values.iter().map(|&v| v as f64).collect();
                row.push(rate);
                log.train(step, &row)?;
            }
            (window_start, window_steps) = (Instant::now(), 0);
            bar.set_message(format!("loss {loss:.4}"));
        }
        if step.is_multiple_of(VAL_EVERY) || step == stage.steps {
            let val = learner.evaluate(&val_batch(step)?.upload(&client)?)?;
            for (log, head) in logs.iter_mut().zip(val.per_head()) {
                let row: Vec<f64> = head.values.iter().map(|&v| v as f64).collect();
                log.val(step, &row)?;
            }
        }
        bar.inc(1);
        let interrupted = crate::interrupt::requested();
        if step.is_multiple_of(stage.checkpoint_every) || step == stage.steps || interrupted {
            learner.save(&stage.dir)?;
        }
        if interrupted {
            bar.abandon();
            bail!(
                "{}: interrupted at step {step}; the checkpoint is saved, continue with --resume",
                stage.label
            );
        }
    }
    Ok(loss)
}
