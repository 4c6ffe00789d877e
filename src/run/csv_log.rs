//! CSV logs with a step column (train.csv, val.csv, eval.csv), appended row by row and flushed, and
//! cut back to a checkpoint's step on resume so that no row is duplicated or lost.

use anyhow::{ensure, Context, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

pub struct CsvLog {
    path: PathBuf,
    file: std::fs::File,
    columns: usize,
}

impl CsvLog {
    /// A log with header `step,<columns>`. With `resume_from = Some(step)`, an existing log keeps
    /// its rows up to that step; otherwise it starts empty.
    pub fn open(path: &Path, columns: &[String], resume_from: Option<u64>) -> Result<CsvLog> {
        let header = format!("step,{}\n", columns.join(","));
        let mut text = header.clone();
        if let (Some(step), Ok(old)) = (resume_from, std::fs::read_to_string(path)) {
            ensure!(
                old.starts_with(&header),
                "{}: the columns changed since the checkpoint; delete the stage to rerun it",
                path.display()
            );
            for line in old.lines().skip(1) {
                let row_step: u64 = line
                    .split(',')
                    .next()
                    .and_then(|s| s.parse().ok())
                    .with_context(|| format!("{}: bad row {line:?}", path.display()))?;
                if row_step <= step {
                    text.push_str(line);
                    text.push('\n');
                }
            }
        }
        crate::atomic_file::write_atomic(path, text.as_bytes())?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .with_context(|| format!("opening {}", path.display()))?;
        Ok(CsvLog {
            path: path.to_path_buf(),
            file,
            columns: columns.len(),
        })
    }

    pub fn row(&mut self, step: u64, values: &[f64]) -> Result<()> {
        ensure!(
            values.len() == self.columns,
            "a row of {} values",
            self.columns
        );
        let mut line = step.to_string();
        for v in values {
            line.push(',');
            line.push_str(&format!("{v}"));
        }
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .and_then(|_| self.file.flush())
            .with_context(|| format!("writing {}", self.path.display()))
    }
}

/// The last row's value of `column` in a CSV log, if the log has it.
/// Every row's (step, value) of one column of a log with a `step` column; `None` if the file or
/// either column is missing.
pub fn column_by_step(path: &Path, column: &str) -> Option<Vec<(f64, f64)>> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next()?.split(',').collect();
    let step = header.iter().position(|&c| c == "step")?;
    let index = header.iter().position(|&c| c == column)?;
    let rows = lines.filter_map(|line| {
        let cells: Vec<&str> = line.split(',').collect();
        Some((
            cells.get(step)?.parse().ok()?,
            cells.get(index)?.parse().ok()?,
        ))
    });
    Some(rows.collect())
}

pub fn last_value(path: &Path, column: &str) -> Option<f64> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut lines = text.lines();
    let index = lines.next()?.split(',').position(|c| c == column)?;
    lines.last()?.split(',').nth(index)?.parse().ok()
}
