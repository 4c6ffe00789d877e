//! `summary.json` and the printed table: success per representation, with the mean and standard
//! error over finetuning seeds (the paper's mean ± standard error over seeds and contexts).

use super::finetune_dir;
use crate::config::Config;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One finetuned policy's evaluation (`eval.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SeedResult {
    pub seed_index: usize,
    pub episodes: usize,
    pub successes: usize,
    /// The rollout videos, relative to the policy's directory (`eval.videos`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub videos: Vec<String>,
}

impl SeedResult {
    pub fn rate(&self) -> f64 {
        self.successes as f64 / self.episodes.max(1) as f64
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RepresentationSummary {
    pub representation: String,
    /// Mean over seeds of each seed's success rate.
    pub success_mean: f64,
    /// Standard error of that mean over seeds (0 with one seed).
    pub success_stderr: f64,
    pub episodes: usize,
    pub seeds: Vec<SeedResult>,
}

/// Reads every evaluation of the run and writes `summary.json`.
pub fn summarize(run_dir: &Path, config: &Config) -> Result<Vec<RepresentationSummary>> {
    let mut out = Vec::new();
    let representations = config.finetune.iter().flat_map(|f| &f.representations);
    for &representation in representations {
        let mut seeds = Vec::new();
        for seed_index in config.finetune_seed_indices() {
            let path = finetune_dir(run_dir, representation, seed_index).join("eval.json");
            let text =
                std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
            seeds.push(serde_json::from_slice::<SeedResult>(&text)?);
        }
        let rates: Vec<f64> = seeds.iter().map(SeedResult::rate).collect();
        let (mean, stderr) = mean_and_stderr(&rates);
        out.push(RepresentationSummary {
            representation: representation.name().into(),
            success_mean: mean,
            success_stderr: stderr,
            episodes: seeds.iter().map(|s| s.episodes).sum(),
            seeds,
        });
    }
    crate::atomic_file::write_atomic(
        &run_dir.join("summary.json"),
        &serde_json::to_vec_pretty(&out)?,
    )?;
    Ok(out)
}

/// The mean of `values` and its standard error, from the sample standard deviation (n − 1);
/// 0 for a single value. NaN for no values.
pub fn mean_and_stderr(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let stderr = match values.len() {
        0 | 1 => 0.0,
        _ => (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() / n.sqrt(),
    };
    (mean, stderr)
}

pub fn print_table(summary: &[RepresentationSummary]) {
    println!(
        "{:<12} {:>8} {:>8} {:>6} {:>9}",
        "repr", "success", "stderr", "seeds", "episodes"
    );
    for row in summary {
        println!(
            "{:<12} {:>8.3} {:>8.3} {:>6} {:>9}",
            row.representation,
            row.success_mean,
            row.success_stderr,
            row.seeds.len(),
            row.episodes
        );
    }
}
