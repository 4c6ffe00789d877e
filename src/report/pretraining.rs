//! The pretraining-loss figure: each encoder's validation action loss against its steps (ID's
//! `action_loss`, BC's `actor_loss`), beside the floors that `jax_export/state_floor.py` measured on
//! the same data when the sweep directory holds its `floor.json`.

use super::chart::{Line, Lines};
use crate::sweep::RunFacts;
use anyhow::{Context, Result};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// `floor.json`: the action variance and one floor per set of true-state inputs.
#[derive(Deserialize)]
struct FloorFile {
    action_variance: f64,
    floors: BTreeMap<String, Floor>,
}

#[derive(Deserialize)]
struct Floor {
    val_loss: f64,
}

/// Validation losses are one batch each: the curves show the mean of the last few logged values.
const SMOOTHING: usize = 5;

/// Each point's value replaced by the mean of it and the `window - 1` before it.
fn moving_mean(points: &[(f64, f64)], window: usize) -> Vec<(f64, f64)> {
    (0..points.len())
        .map(|i| {
            let from = (i + 1).saturating_sub(window);
            let tail = &points[from..=i];
            (
                points[i].0,
                tail.iter().map(|p| p.1).sum::<f64>() / tail.len() as f64,
            )
        })
        .collect()
}

/// The action-prediction column each objective logs.
fn action_column(objective: &str) -> Option<&'static str> {
    match objective {
        "id" => Some("action_loss"),
        "bc" => Some("actor_loss"),
        _ => None,
    }
}

/// How an encoder differs from its base's: its steps, lr and crop.
fn describe(objective: &str, facts: &RunFacts) -> String {
    let mut name = format!(
        "{objective} {} steps, lr {:e}",
        facts.pretrain_steps, facts.pretrain_lr
    );
    if !facts.crop.is_reference() {
        let _ = write!(name, ", {}", facts.crop.label());
    }
    name
}

pub fn loss_curves(sweep_dir: &Path, runs: &[RunFacts]) -> Result<Lines> {
    let mut lines: Vec<Line> = Vec::new();
    let mut seen = Vec::new();
    for facts in runs {
        let run = crate::sweep::run_dir(sweep_dir, &facts.id);
        let Ok(bytes) = std::fs::read(run.join(crate::run::PRETRAIN_STAGES)) else {
            continue;
        };
        let stages: BTreeMap<String, String> =
            serde_json::from_slice(&bytes).with_context(|| {
                format!(
                    "parsing {}",
                    run.join(crate::run::PRETRAIN_STAGES).display()
                )
            })?;
        for (encoder, relative) in stages {
            let objective = encoder.split("-n").next().unwrap_or_default();
            let Some(column) = action_column(objective) else {
                continue;
            };
            let dir = sweep_dir.join("shared").join(&relative);
            if seen.contains(&dir) {
                continue;
            }
            seen.push(dir.clone());
            let points = crate::run::column_by_step(&dir.join("val.csv"), column);
            if let Some(points) = points.filter(|p| !p.is_empty()) {
                lines.push(Line {
                    name: describe(objective, facts),
                    points,
                    dashed: false,
                });
            }
        }
    }
    let floor_path = sweep_dir.join("floor.json");
    if let Ok(bytes) = std::fs::read(&floor_path) {
        let floors: FloorFile = serde_json::from_slice(&bytes)
            .with_context(|| format!("parsing {}", floor_path.display()))?;
        let last = lines
            .iter()
            .flat_map(|l| l.points.iter().map(|p| p.0))
            .fold(1.0, f64::max);
        let flat = |name: String, y: f64| Line {
            name,
            points: vec![(0.0, y), (last, y)],
            dashed: true,
        };
        lines.push(flat("the action's variance".into(), floors.action_variance));
        for (inputs, floor) in floors.floors {
            lines.push(flat(format!("floor: MLP on {inputs}"), floor.val_loss));
        }
    }
    Ok(Lines {
        title: "Pretraining: validation action loss against steps".into(),
        x_label: "pretraining step".into(),
        y_label: "action MSE (validation)".into(),
        lines,
    })
}

/// The curves as drawn: each encoder's line a moving mean of its last logged values.
pub fn smoothed(curves: &Lines) -> Lines {
    Lines {
        title: format!("{} (mean of {SMOOTHING} batches)", curves.title),
        x_label: curves.x_label.clone(),
        y_label: curves.y_label.clone(),
        lines: curves
            .lines
            .iter()
            .map(|l| Line {
                name: l.name.clone(),
                points: match l.dashed {
                    true => l.points.clone(),
                    false => moving_mean(&l.points, SMOOTHING),
                },
                dashed: l.dashed,
            })
            .collect(),
    }
}

/// Each line's last logged value and the mean of its last fifth, as markdown.
pub fn table(curves: &Lines, stem: &str) -> String {
    let mut out = format!("\n## {} (`{stem}.png`)\n\n", curves.title);
    if curves.lines.is_empty() {
        out.push_str("No run of this sweep recorded its pretraining stages.\n");
        return out;
    }
    out.push_str("| line | last step | last value | mean of the last fifth |\n|---|---|---|---|\n");
    for line in &curves.lines {
        let tail = &line.points[line.points.len() - line.points.len().div_ceil(5)..];
        let mean = tail.iter().map(|p| p.1).sum::<f64>() / tail.len() as f64;
        let (step, value) = line.points[line.points.len() - 1];
        let _ = writeln!(out, "| {} | {step} | {value:.4} | {mean:.4} |", line.name);
    }
    out
}
