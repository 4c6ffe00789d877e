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
    /// Where there is no simulator (an imported dataset): the offline evaluation, and no rollouts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offline: Option<OfflineResult>,
}

/// A policy evaluated without a simulator: its action error on the held-out validation split.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct OfflineResult {
    /// Transitions of the finetuning dataset's validation split (`finetune-<i>-eval`).
    pub transitions: usize,
    /// Mean squared error of the policy's actions against the demonstrated ones, per dimension.
    pub action_mse: f64,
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
    /// Offline evaluations (no simulator): the mean over seeds of each policy's validation
    /// action MSE, and its standard error; success is then not measured (0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_mse_mean: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_mse_stderr: Option<f64>,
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
        let errors: Option<Vec<f64>> = (seeds.iter())
            .map(|s| s.offline.as_ref().map(|o| o.action_mse))
            .collect();
        let offline = errors
            .filter(|e| !e.is_empty())
            .map(|e| mean_and_stderr(&e));
        out.push(RepresentationSummary {
            representation: representation.name().into(),
            success_mean: mean,
            success_stderr: stderr,
            episodes: seeds.iter().map(|s| s.episodes).sum(),
            action_mse_mean: offline.map(|o| o.0),
            action_mse_stderr: offline.map(|o| o.1),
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
    if summary.iter().any(|row| row.action_mse_mean.is_some()) {
        return print_offline_table(summary);
    }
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

/// The table of offline evaluations: validation action MSE, not success.
fn print_offline_table(summary: &[RepresentationSummary]) {
    println!(
        "{:<12} {:>10} {:>10} {:>6}   (offline: validation action MSE; no simulator)",
        "repr", "mse", "stderr", "seeds"
    );
    for row in summary {
        println!(
            "{:<12} {:>10.5} {:>10.5} {:>6}",
            row.representation,
            row.action_mse_mean.unwrap_or(f64::NAN),
            row.action_mse_stderr.unwrap_or(f64::NAN),
            row.seeds.len()
        );
    }
}
