//! CSV logs with a step column (train.csv, val.csv, eval.csv), appended row by row and flushed, and
//! cut back to a checkpoint's step on resume so that no row is duplicated or lost. Reading and
//! writing go through the `csv` crate.

use anyhow::{ensure, Context, Result};
use std::path::{Path, PathBuf};

pub struct CsvLog {
    path: PathBuf,
    writer: csv::Writer<std::fs::File>,
    columns: usize,
    /// The rows an opened log kept from before (on resume), as (step, values).
    kept: Vec<(u64, Vec<f64>)>,
}

impl CsvLog {
    /// A log with header `step,<columns>`. With `resume_from = Some(step)`, an existing log keeps
    /// its rows up to that step; otherwise it starts empty.
    pub fn open(path: &Path, columns: &[String], resume_from: Option<u64>) -> Result<CsvLog> {
        let header: Vec<&str> = std::iter::once("step")
            .chain(columns.iter().map(String::as_str))
            .collect();
        let mut text = csv::Writer::from_writer(Vec::new());
        text.write_record(&header)?;
        let mut kept = Vec::new();
        if let (Some(step), Ok(file)) = (resume_from, std::fs::File::open(path)) {
            // Flexible: a row cut short by a kill lies past the checkpoint and is dropped below.
            let mut old = csv::ReaderBuilder::new().flexible(true).from_reader(file);
            let old_header = old
                .headers()
                .with_context(|| format!("reading {}", path.display()))?;
            ensure!(
                old_header.iter().eq(header.iter().copied()),
                "{}: the columns changed since the checkpoint; delete the stage to rerun it",
                path.display()
            );
            for record in old.records() {
                let record = record.with_context(|| format!("reading {}", path.display()))?;
                let row_step: u64 = record
                    .get(0)
                    .and_then(|s| s.parse().ok())
                    .with_context(|| format!("{}: bad row {record:?}", path.display()))?;
                if row_step <= step {
                    ensure!(
                        record.len() == header.len(),
                        "{}: row {record:?} has {} of {} columns",
                        path.display(),
                        record.len(),
                        header.len()
                    );
                    text.write_record(&record)?;
                    let values = record.iter().skip(1).map(|v| v.parse().unwrap_or(f64::NAN));
                    kept.push((row_step, values.collect()));
                }
            }
        }
        crate::atomic_file::write_atomic(path, &text.into_inner()?)?;
        let file = crate::atomic_file::open_append(path)?;
        Ok(CsvLog {
            path: path.to_path_buf(),
            writer: csv::WriterBuilder::new()
                .has_headers(false)
                .from_writer(file),
            columns: columns.len(),
            kept,
        })
    }

    /// The rows kept from before, as (step, values).
    pub fn kept(&self) -> &[(u64, Vec<f64>)] {
        &self.kept
    }

    pub fn row(&mut self, step: u64, values: &[f64]) -> Result<()> {
        ensure!(
            values.len() == self.columns,
            "a row of {} values",
            self.columns
        );
        let cells = std::iter::once(step.to_string()).chain(values.iter().map(|v| format!("{v}")));
        self.writer
            .write_record(cells)
            .and_then(|_| Ok(self.writer.flush()?))
            .with_context(|| format!("writing {}", self.path.display()))
    }
}

/// A reader of a log that a kill may have left with a short last row; `None` without the file.
fn flexible_reader(path: &Path) -> Option<csv::Reader<std::fs::File>> {
    csv::ReaderBuilder::new()
        .flexible(true)
        .from_path(path)
        .ok()
}

/// Every row's (step, value) of one column of a log with a `step` column; `None` if the file or
/// either column is missing. Rows without a number in both are skipped.
pub fn column_by_step(path: &Path, column: &str) -> Option<Vec<(f64, f64)>> {
    let mut reader = flexible_reader(path)?;
    let header = reader.headers().ok()?;
    let step = header.iter().position(|c| c == "step")?;
    let index = header.iter().position(|c| c == column)?;
    let rows = reader.records().filter_map(|record| {
        let record = record.ok()?;
        Some((
            record.get(step)?.parse().ok()?,
            record.get(index)?.parse().ok()?,
        ))
    });
    Some(rows.collect())
}

/// The last row's value of `column` in a CSV log, if the log has it.
pub fn last_value(path: &Path, column: &str) -> Option<f64> {
    let mut reader = flexible_reader(path)?;
    let index = reader.headers().ok()?.iter().position(|c| c == column)?;
    let last = reader.records().filter_map(Result::ok).last()?;
    last.get(index)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resume_keeps_rows_up_to_the_checkpoint_and_drops_a_cut_row() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("train.csv");
        let columns = ["loss".to_string(), "lr".to_string()];
        let mut log = CsvLog::open(&path, &columns, None).unwrap();
        for step in 1..=4 {
            log.row(step, &[step as f64 / 2.0, 0.1]).unwrap();
        }
        drop(log);
        // A kill in the middle of writing step 5's row.
        let mut text = std::fs::read_to_string(&path).unwrap();
        text.push_str("5,2.");
        std::fs::write(&path, text).unwrap();
        let mut log = CsvLog::open(&path, &columns, Some(2)).unwrap();
        log.row(3, &[7.0, 0.1]).unwrap();
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "step,loss,lr\n1,0.5,0.1\n2,1,0.1\n3,7,0.1\n"
        );
        assert_eq!(last_value(&path, "loss"), Some(7.0));
        assert_eq!(
            column_by_step(&path, "loss").unwrap(),
            [(1.0, 0.5), (2.0, 1.0), (3.0, 7.0)]
        );
        assert_eq!(column_by_step(&path, "missing"), None);
        let other = ["loss".to_string()];
        let err = CsvLog::open(&path, &other, Some(2))
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("the columns changed"), "{err}");
    }
}
