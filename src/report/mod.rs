//! `idx report SWEEP_DIR`: the paper's figures (PNG and SVG) and markdown tables from a sweep's
//! finished runs, and the action-prediction probe from their finetuning logs; `results.csv`, one
//! row per finetuned policy; and `index.html`, a page of all of it with every run's videos. Every number is a
//! mean ± standard error over finetuned policies: one per finetuning seed and context
//! (`env.finetune_task`), as in the paper.
//!
//! Each figure varies one axis and holds the others at the base's default point: the largest
//! pretraining and finetuning sizes, the smallest n-step horizon and out-of-distribution
//! evaluation, whichever of those the sweep has. A grid's `set:` axes each get a figure of their
//! own (`success_vs_set_<key>`); the other figures hold them at the value the grid lists first.

mod chart;
mod figures;
mod load;
mod page;
mod paper;
mod pretraining;
mod probes;
mod results;
mod tables;

use crate::config::Representation;
use crate::run::RepresentationSummary;
use crate::sweep::RunFacts;
use anyhow::{Context, Result};
use chart::{Bar, Chart, Panel};
use figures::*;
pub use load::Record;
use load::*;
use probes::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use tables::*;

/// The figure files and the tables `report` writes, by stem.
pub const FIGURES: [&str; 14] = [
    "fig1_success",
    "success_vs_finetune_size",
    "success_vs_pretrain_size",
    "success_vs_nstep",
    "in_distribution",
    "latent_vs_inferrable",
    "probe_action_prediction",
    "success_vs_pretrain_steps",
    "success_vs_pretrain_lr",
    "success_by_crop",
    "probe_state_prediction",
    "probe_state_vs_pretrain_steps",
    "probe_cross_representation",
    "pretrain_loss",
];

/// The figure of a grid's `set:` axis: `success_vs_set_finetune_lr` for `finetune.lr`.
pub fn set_figure_stem(key: &str) -> String {
    format!("success_vs_set_{}", key.replace('.', "_"))
}

/// Reads the sweep's records, writes every figure and `report.md` under `out`, and returns the
/// paths written.
pub fn report(sweep_dir: &Path, out: &Path) -> Result<Vec<PathBuf>> {
    let runs = load_plan(sweep_dir)?;
    let (records, unfinished) = load(sweep_dir, &runs)?;
    anyhow::ensure!(
        !records.is_empty(),
        "{}: no finished runs to report; run `idx sweep` first",
        sweep_dir.display()
    );
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut markdown = format!(
        "# Sweep report: {}\n\nEach cell: mean ± standard error (number of finetuned policies) \
         over finetuning seeds and contexts; success rates, except the probe's losses.\n",
        sweep_dir.file_name().unwrap_or_default().to_string_lossy()
    );
    if !unfinished.is_empty() {
        let _ = writeln!(
            markdown,
            "\nNot finished, left out: {}.",
            unfinished.join(", ")
        );
    }
    markdown.push_str(&offline_table(&records));
    let mut written = Vec::new();
    let probes = load_probes(sweep_dir, &runs);
    let mut bars = charts(&records);
    bars.push(state_probe(&probes));
    bars.push(state_probe_against_steps(&probes));
    let [.., cross_stem, curves_stem] = FIGURES;
    for (stem, chart) in FIGURES.iter().zip(&mut bars) {
        paper::annotate(chart, stem, &records);
        chart::write(chart, &out.join(stem))?;
        markdown.push_str(&table(chart, stem));
    }
    let heatmap = cross_probe(&probes);
    chart::write(&heatmap, &out.join(cross_stem))?;
    markdown.push_str(&heatmap_table(&heatmap, cross_stem));
    let curves = pretraining::loss_curves(sweep_dir, &runs)?;
    chart::write(&pretraining::smoothed(&curves), &out.join(curves_stem))?;
    markdown.push_str(&pretraining::table(&curves, curves_stem));
    let mut stems: Vec<String> = FIGURES.iter().map(|s| s.to_string()).collect();
    for key in set_keys(&records) {
        let (stem, chart) = (set_figure_stem(&key), against_set(&records, &key));
        chart::write(&chart, &out.join(&stem))?;
        markdown.push_str(&table(&chart, &stem));
        stems.push(stem);
    }
    for stem in stems {
        written.push(out.join(&stem).with_extension("png"));
        written.push(out.join(&stem).with_extension("svg"));
    }
    let md = out.join("report.md");
    crate::atomic_file::write_atomic(&md, markdown.as_bytes())?;
    written.push(md);
    let csv = out.join("results.csv");
    crate::atomic_file::write_atomic(&csv, &results::results_csv(&records)?)?;
    written.push(csv);
    let html = out.join("index.html");
    let page = page::index_html(out, sweep_dir, &runs, &records, &markdown);
    crate::atomic_file::write_atomic(&html, page.as_bytes())?;
    written.push(html);
    Ok(written)
}
