//! The logs of one stage or vmapped head, in its directory: train.csv and val.csv, and their
//! scalars mirrored as TensorBoard events (`train/<metric>`, `val/<metric>`; src/tensorboard.rs).

use super::csv_log::CsvLog;
use crate::tensorboard::EventLog;
use anyhow::Result;
use std::path::Path;

pub struct StageLog {
    train: CsvLog,
    val: CsvLog,
    train_tags: Vec<String>,
    val_tags: Vec<String>,
    events: Option<EventLog>,
}

fn tags(prefix: &str, columns: &[String]) -> Vec<String> {
    columns.iter().map(|c| format!("{prefix}/{c}")).collect()
}

/// (tag, step, value) of every kept row of a log.
fn kept_scalars(log: &CsvLog, tags: &[String]) -> Vec<(String, u64, f32)> {
    let rows = log.kept().iter();
    rows.flat_map(|(step, values)| {
        (tags.iter().zip(values)).map(|(tag, &v)| (tag.clone(), *step, v as f32))
    })
    .collect()
}

impl StageLog {
    /// Opens `dir`'s logs; with `resume_from = Some(step)` they keep their rows up to that step.
    pub fn open(
        dir: &Path,
        train_columns: &[String],
        val_columns: &[String],
        resume_from: Option<u64>,
        tensorboard: bool,
    ) -> Result<StageLog> {
        let train = CsvLog::open(&dir.join("train.csv"), train_columns, resume_from)?;
        let val = CsvLog::open(&dir.join("val.csv"), val_columns, resume_from)?;
        let (train_tags, val_tags) = (tags("train", train_columns), tags("val", val_columns));
        let events = match tensorboard {
            true => {
                let mut kept = kept_scalars(&train, &train_tags);
                kept.extend(kept_scalars(&val, &val_tags));
                Some(EventLog::open(dir, &kept)?)
            }
            false => None,
        };
        Ok(StageLog {
            train,
            val,
            train_tags,
            val_tags,
            events,
        })
    }

    pub fn train(&mut self, step: u64, values: &[f64]) -> Result<()> {
        self.train.row(step, values)?;
        mirror(&mut self.events, &self.train_tags, step, values)
    }

    pub fn val(&mut self, step: u64, values: &[f64]) -> Result<()> {
        self.val.row(step, values)?;
        mirror(&mut self.events, &self.val_tags, step, values)
    }
}

fn mirror(events: &mut Option<EventLog>, tags: &[String], step: u64, values: &[f64]) -> Result<()> {
    let Some(events) = events else {
        return Ok(());
    };
    let scalars: Vec<(String, f32)> = (tags.iter().zip(values))
        .map(|(tag, &v)| (tag.clone(), v as f32))
        .collect();
    events.scalars(step, &scalars)
}
