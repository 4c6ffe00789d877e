//! `idx report SWEEP_DIR`: the paper's figures (PNG and SVG) and markdown tables from a sweep's
//! finished runs, and the action-prediction probe from their finetuning logs. Every number is a
//! mean ± standard error over finetuned policies: one per finetuning seed and context
//! (`env.finetune_task`), as in the paper.
//!
//! Each figure varies one axis and holds the others at the base's default point: the largest
//! pretraining and finetuning sizes, the smallest n-step horizon and out-of-distribution
//! evaluation, whichever of those the sweep has.

mod chart;
mod pretraining;

use crate::config::Representation;
use crate::run::RepresentationSummary;
use crate::sweep::RunFacts;
use anyhow::{Context, Result};
use chart::{Bar, Chart, Panel};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One finetuned policy's success rate, its last logged BC losses, and the run it came from.
#[derive(Clone, Debug)]
pub struct Record {
    pub facts: RunFacts,
    pub representation: String,
    pub success: f64,
    /// The last `actor_loss` of its train.csv (dropout on) and val.csv (the action-prediction
    /// probe, docs/reference.md §6).
    pub train_loss: Option<f64>,
    pub val_loss: Option<f64>,
}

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
    let mut written = Vec::new();
    let probes = load_probes(sweep_dir, &runs);
    let mut bars = charts(&records);
    bars.push(state_probe(&probes));
    bars.push(state_probe_against_steps(&probes));
    let [.., cross_stem, curves_stem] = FIGURES;
    for (stem, chart) in FIGURES.iter().zip(&bars) {
        chart::write(chart, &out.join(stem))?;
        markdown.push_str(&table(chart, stem));
    }
    let heatmap = cross_probe(&probes);
    chart::write_heatmap(&heatmap, &out.join(cross_stem))?;
    markdown.push_str(&heatmap_table(&heatmap, cross_stem));
    let curves = pretraining::loss_curves(sweep_dir, &runs)?;
    chart::write_lines(&pretraining::smoothed(&curves), &out.join(curves_stem))?;
    markdown.push_str(&pretraining::table(&curves, curves_stem));
    for stem in FIGURES {
        written.push(out.join(stem).with_extension("png"));
        written.push(out.join(stem).with_extension("svg"));
    }
    let md = out.join("report.md");
    crate::atomic_file::write_atomic(&md, markdown.as_bytes())?;
    written.push(md);
    Ok(written)
}

/// Every finished run's per-policy results, and the ids of the unfinished runs.
fn load(sweep_dir: &Path, runs: &[RunFacts]) -> Result<(Vec<Record>, Vec<String>)> {
    let mut records = Vec::new();
    let mut unfinished = Vec::new();
    for facts in runs {
        let path = crate::sweep::run_dir(sweep_dir, &facts.id).join("summary.json");
        let Ok(bytes) = std::fs::read(&path) else {
            unfinished.push(facts.id.clone());
            continue;
        };
        let summary: Vec<RepresentationSummary> = serde_json::from_slice(&bytes)
            .with_context(|| format!("parsing {}", path.display()))?;
        let run = crate::sweep::run_dir(sweep_dir, &facts.id);
        for row in summary {
            for seed in &row.seeds {
                let dir = run
                    .join("finetune")
                    .join(&row.representation)
                    .join(format!("seed-{}", seed.seed_index));
                records.push(Record {
                    facts: facts.clone(),
                    representation: row.representation.clone(),
                    success: seed.rate(),
                    train_loss: crate::run::last_value(&dir.join("train.csv"), "actor_loss"),
                    val_loss: crate::run::last_value(&dir.join("val.csv"), "actor_loss"),
                });
            }
        }
    }
    Ok((records, unfinished))
}

/// The sweep's runs, from its `sweep.json`.
fn load_plan(sweep_dir: &Path) -> Result<Vec<RunFacts>> {
    let plan = sweep_dir.join("sweep.json");
    let bytes = std::fs::read(&plan).with_context(|| {
        format!(
            "reading {}: is {} a sweep directory (`idx sweep --out`)?",
            plan.display(),
            sweep_dir.display()
        )
    })?;
    let runs: Vec<RunFacts> =
        serde_json::from_slice(&bytes).with_context(|| format!("parsing {}", plan.display()))?;
    Ok(runs)
}

/// One probe of a finished run (its `probes.json`), with the run's base and facts.
struct ProbeRecord {
    base: String,
    facts: RunFacts,
    result: crate::run::ProbeResult,
}

fn load_probes(sweep_dir: &Path, runs: &[RunFacts]) -> Vec<ProbeRecord> {
    let mut out = Vec::new();
    for facts in runs {
        let run = crate::sweep::run_dir(sweep_dir, &facts.id);
        for result in crate::run::read_probes(&run).unwrap_or_default() {
            // Runs that share a probe stage list the same result; count it once.
            let seen = out.iter().any(|p: &ProbeRecord| {
                p.base == facts.base
                    && p.facts.pretrain_steps == facts.pretrain_steps
                    && p.result.source == result.source
                    && p.result.target == result.target
                    && p.result.val_loss.to_bits() == result.val_loss.to_bits()
                    && p.result.train_loss.to_bits() == result.train_loss.to_bits()
            });
            if !seen {
                out.push(ProbeRecord {
                    base: facts.base.clone(),
                    facts: facts.clone(),
                    result,
                });
            }
        }
    }
    out
}

/// Representation → state: each source's train and validation loss, divided by ID's train loss of
/// the same base (docs/reference.md §6) when the sweep has it.
fn state_probe(probes: &[ProbeRecord]) -> Chart {
    let mut normalized = true;
    let panels = first_seen(probes.iter().map(|p| p.base.clone()))
        .into_iter()
        .map(|base| {
            let rows: Vec<&crate::run::ProbeResult> = probes
                .iter()
                .filter(|p| p.base == base && p.result.target == "state")
                .map(|p| &p.result)
                .collect();
            let id_train: Vec<f64> = rows
                .iter()
                .filter(|r| r.source == "id")
                .map(|r| r.train_loss)
                .collect();
            let scale = positive_mean(&id_train).unwrap_or_else(|| {
                normalized = false;
                1.0
            });
            let losses: Vec<Losses> = rows
                .iter()
                .map(|r| (r.source.clone(), Some(r.train_loss), Some(r.val_loss)))
                .collect();
            loss_panel(base, &losses, scale)
        })
        .collect();
    Chart {
        title: "State prediction probe (representation → state)".into(),
        x_label: "source".into(),
        y_label: match normalized {
            true => "loss / ID's train loss".into(),
            false => "loss (no ID probe to normalize by)".into(),
        },
        panels,
    }
}

/// Representation → state validation loss against the encoders' pretraining steps, one series
/// per pretrained representation, beside the state → state probe (the head's own floor).
fn state_probe_against_steps(probes: &[ProbeRecord]) -> Chart {
    let panels = first_seen(probes.iter().map(|p| p.base.clone()))
        .into_iter()
        .map(|base| {
            let of_base: Vec<&ProbeRecord> = probes.iter().filter(|p| p.base == base).collect();
            let lrs: Vec<f64> = of_base.iter().map(|p| p.facts.pretrain_lr as f64).collect();
            let lr = match of_base.first().map(|p| p.facts.base_pretrain_lr) {
                Some(lr) if lr > 0.0 => Some(lr as f64),
                _ => most_common(&lrs),
            };
            // The curve's encoders: the reference crop, at the base config's lr.
            let rows: Vec<&ProbeRecord> = of_base
                .into_iter()
                .filter(|p| p.result.target == "state" && p.facts.crop.is_reference())
                .filter(|p| Some(p.facts.pretrain_lr as f64) == lr)
                .collect();
            let mut steps: Vec<u64> = rows.iter().map(|p| p.facts.pretrain_steps).collect();
            steps.sort_unstable();
            steps.dedup();
            let series = in_paper_order(rows.iter().map(|p| p.result.source.clone()));
            let bars = bar_grid(&series, &steps, |source, &n| {
                rows.iter()
                    .filter(|p| &p.result.source == source)
                    // The state → state probe needs no encoder: the same at every step.
                    .filter(|p| source == "state" || p.facts.pretrain_steps == n)
                    .map(|p| p.result.val_loss)
                    .collect()
            });
            Panel {
                title: base,
                categories: steps.iter().map(u64::to_string).collect(),
                series,
                bars,
            }
        })
        .collect();
    Chart {
        title: "State probe (source → state) against pretraining steps".into(),
        x_label: "pretraining steps".into(),
        y_label: "validation loss".into(),
        panels,
    }
}

/// Every source → target validation loss, divided by the mean of its base's matrix.
fn cross_probe(probes: &[ProbeRecord]) -> chart::Heatmap {
    let panels = first_seen(probes.iter().map(|p| p.base.clone()))
        .into_iter()
        .map(|base| {
            let mine: Vec<&crate::run::ProbeResult> = probes
                .iter()
                .filter(|p| p.base == base)
                .map(|p| &p.result)
                .collect();
            let sides = in_paper_order(mine.iter().map(|r| r.source.clone()));
            let cell = |s: &String, t: &String| {
                let values: Vec<f64> = mine
                    .iter()
                    .filter(|r| &r.source == s && &r.target == t)
                    .map(|r| r.val_loss)
                    .collect();
                mean_stderr(&values).map(|b| b.mean)
            };
            let raw: Vec<Vec<Option<f64>>> = sides
                .iter()
                .map(|s| sides.iter().map(|t| cell(s, t)).collect())
                .collect();
            let all: Vec<f64> = raw.iter().flatten().flatten().copied().collect();
            let mean = mean_stderr(&all).map_or(1.0, |b| b.mean.max(1e-12));
            let values = raw
                .into_iter()
                .map(|row| row.into_iter().map(|v| v.map(|v| v / mean)).collect())
                .collect();
            chart::Matrix {
                title: base,
                rows: sides.clone(),
                columns: sides,
                values,
            }
        })
        .collect();
    chart::Heatmap {
        title: "Cross-representation probe: validation loss / matrix mean".into(),
        panels,
    }
}

fn heatmap_table(heatmap: &chart::Heatmap, stem: &str) -> String {
    let mut out = format!("\n## {} (`{stem}.png`)\n", heatmap.title);
    if heatmap.panels.is_empty() {
        out.push_str("\nNo run of this sweep has a `probe` section.\n");
    }
    for chart::Matrix {
        title,
        rows,
        columns,
        values,
    } in &heatmap.panels
    {
        let _ = writeln!(out, "\n{title} — rows: source, columns: target\n");
        let _ = writeln!(out, "| | {} |", columns.join(" | "));
        let _ = writeln!(out, "|---|{}", "---|".repeat(columns.len()));
        for (name, row) in rows.iter().zip(values) {
            let cells: Vec<String> = row
                .iter()
                .map(|v| v.map_or("–".into(), |v| format!("{v:.3}")))
                .collect();
            let _ = writeln!(out, "| {name} | {} |", cells.join(" | "));
        }
    }
    out
}

/// The distinct names, representations in the paper's order (others, such as `state`, first).
fn in_paper_order(names: impl IntoIterator<Item = String>) -> Vec<String> {
    let mut names: Vec<String> = names.into_iter().collect();
    let order = Representation::paper_order();
    names.sort_by_key(|n| (order.iter().position(|r| r.name() == n), n.clone()));
    names.dedup();
    names
}

fn sorted_representations(records: &[&Record]) -> Vec<String> {
    in_paper_order(records.iter().map(|r| r.representation.clone()))
}

/// The distinct values, in the order they first occur.
fn first_seen(values: impl IntoIterator<Item = String>) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for value in values {
        if !out.contains(&value) {
            out.push(value);
        }
    }
    out
}

/// `bars[series][x]`: a bar over the values `of(series, x)` picks, `None` where there are none.
fn bar_grid<S, X>(
    series: &[S],
    xs: &[X],
    of: impl Fn(&S, &X) -> Vec<f64>,
) -> Vec<Vec<Option<Bar>>> {
    series
        .iter()
        .map(|s| xs.iter().map(|x| mean_stderr(&of(s, x))).collect())
        .collect()
}

/// A bar over `values`, with the same mean and standard error as a run's `summary.json`.
fn mean_stderr(values: &[f64]) -> Option<Bar> {
    if values.is_empty() {
        return None;
    }
    let (mean, stderr) = crate::run::mean_and_stderr(values);
    Some(Bar {
        mean,
        stderr,
        count: values.len(),
    })
}

/// The axes a figure can vary, each read from a run's facts.
#[derive(Clone, Copy, PartialEq)]
enum Axis {
    PretrainSize,
    FinetuneSize,
    Nstep,
    InDistribution,
    PretrainSteps,
    PretrainLr,
    Crop,
}

fn value(facts: &RunFacts, axis: Axis) -> f64 {
    match axis {
        Axis::PretrainSize => facts.pretrain_episodes as f64,
        Axis::FinetuneSize => facts.finetune_episodes as f64,
        Axis::Nstep => facts.nstep as f64,
        Axis::InDistribution => facts.in_distribution as u8 as f64,
        Axis::PretrainSteps => facts.pretrain_steps as f64,
        Axis::PretrainLr => facts.pretrain_lr as f64,
        // The reference's crop (pad 8, independent) is 16, shared crops are odd, none is 0.
        Axis::Crop => (2 * facts.crop.pad + facts.crop.shared as u32) as f64,
    }
}

/// An axis value as a figure's category.
fn label(axis: Axis, x: f64) -> String {
    match axis {
        Axis::InDistribution => ["out of distribution", "in distribution"][x as usize].into(),
        // Learning rates are f32 in configs: print them as written there.
        Axis::PretrainLr => format!("{:e}", x as f32),
        Axis::Crop => {
            let (pad, shared) = ((x as u32) / 2, (x as u32) % 2 == 1);
            match (pad, shared) {
                (0, _) => "no crop".into(),
                (pad, false) => format!("pad {pad}"),
                (pad, true) => format!("pad {pad}, shared"),
            }
        }
        _ => x.to_string(),
    }
}

const AXES: [Axis; 7] = [
    Axis::PretrainSize,
    Axis::FinetuneSize,
    Axis::Nstep,
    Axis::InDistribution,
    Axis::PretrainSteps,
    Axis::PretrainLr,
    Axis::Crop,
];

/// Axes that only an encoder's pretraining has: a scratch baseline (Pixels+Aug, States) is the
/// same at every value, so a figure over them shows it at each.
fn pretraining_only(axis: Axis) -> bool {
    matches!(axis, Axis::PretrainSteps | Axis::PretrainLr | Axis::Crop)
}

fn is_scratch(record: &Record) -> bool {
    record.facts.pretrain_steps == 0
}

/// Whether a record sits at its base's default point on every axis but `free`: the largest
/// sizes and step count, the smallest horizon, out-of-distribution evaluation, the reference's
/// crop and the base config's learning rate. Where the sweep varied `free` only at another value
/// of an axis (crops at 4000 steps, learning rates at 1000), the figure is drawn there instead:
/// at the value with the most values of `free`.
fn at_default(records: &[Record], record: &Record, free: Option<Axis>) -> bool {
    AXES.iter().filter(|&&a| Some(a) != free).all(|&axis| {
        if pretraining_only(axis) && is_scratch(record) {
            return true;
        }
        let of_base: Vec<&Record> = records
            .iter()
            .filter(|r| r.facts.base == record.facts.base)
            .filter(|r| !(pretraining_only(axis) && is_scratch(r)))
            .collect();
        let values: Vec<f64> = of_base.iter().map(|r| value(&r.facts, axis)).collect();
        let largest = |values: &[f64]| values.iter().copied().reduce(f64::max);
        let preferred = |values: &[f64]| match axis {
            Axis::PretrainSize | Axis::FinetuneSize | Axis::PretrainSteps => largest(values),
            Axis::Nstep | Axis::InDistribution => values.iter().copied().reduce(f64::min),
            Axis::Crop => Some((2 * crate::artifacts::DEFAULT_CROP_PAD) as f64),
            // The base config's lr; a sweep.json without it falls back to the commonest.
            Axis::PretrainLr => match record.facts.base_pretrain_lr {
                lr if lr > 0.0 => Some(lr as f64),
                _ => most_common(values),
            },
        };
        let mut default = preferred(&values);
        if let Some(free) = free {
            // How many values of `free` the sweep ran at each value of this axis.
            let spread = |x: f64| {
                let mut seen: Vec<f64> = (of_base.iter())
                    .filter(|r| value(&r.facts, axis) == x)
                    .map(|r| value(&r.facts, free))
                    .collect();
                seen.sort_by(f64::total_cmp);
                seen.dedup();
                seen.len()
            };
            let most = values.iter().map(|&x| spread(x)).max().unwrap_or(0);
            if default.is_none_or(|d| spread(d) < most) {
                let widest: Vec<f64> = values
                    .iter()
                    .copied()
                    .filter(|&x| spread(x) == most)
                    .collect();
                default = preferred(&widest)
                    .filter(|d| widest.contains(d))
                    .or(largest(&widest));
            }
        }
        Some(value(&record.facts, axis)) == default
    })
}

/// The value that occurs most often (the smallest among ties).
fn most_common(values: &[f64]) -> Option<f64> {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let mut best: Option<(f64, usize)> = None;
    for run in sorted.chunk_by(|a, b| a == b) {
        if best.is_none_or(|(_, n)| run.len() > n) {
            best = Some((run[0], run.len()));
        }
    }
    best.map(|(v, _)| v)
}

fn bases(records: &[Record]) -> Vec<String> {
    first_seen(records.iter().map(|r| r.facts.base.clone()))
}

/// A panel per base: the representations' success at each value of `axis`.
fn against(records: &[Record], axis: Axis, title: &str, x_label: &str) -> Chart {
    let panels = bases(records)
        .into_iter()
        .map(|base| {
            let rows: Vec<&Record> = records
                .iter()
                .filter(|r| r.facts.base == base && at_default(records, r, Some(axis)))
                .collect();
            // A scratch baseline sits at every value of a pretraining axis.
            let everywhere = |r: &Record| pretraining_only(axis) && is_scratch(r);
            let mut xs: Vec<f64> = rows
                .iter()
                .filter(|r| !everywhere(r))
                .map(|r| value(&r.facts, axis))
                .collect();
            xs.sort_by(f64::total_cmp);
            xs.dedup();
            let series = sorted_representations(&rows);
            let bars = bar_grid(&series, &xs, |name, &x| {
                rows.iter()
                    .filter(|r| &r.representation == name)
                    .filter(|r| everywhere(r) || value(&r.facts, axis) == x)
                    .map(|r| r.success)
                    .collect()
            });
            Panel {
                title: base,
                categories: xs.iter().map(|&x| label(axis, x)).collect(),
                series,
                bars,
            }
        })
        .collect();
    Chart {
        title: title.into(),
        x_label: x_label.into(),
        y_label: "success rate".into(),
        panels,
    }
}

/// One panel: representations on x, one bar per group of records.
fn grouped(records: &[&Record], groups: &[(String, Vec<&Record>)], title: &str) -> Panel {
    let categories = sorted_representations(records);
    let bars = groups
        .iter()
        .map(|(_, members)| {
            categories
                .iter()
                .map(|name| {
                    let values: Vec<f64> = members
                        .iter()
                        .filter(|r| &r.representation == name)
                        .map(|r| r.success)
                        .collect();
                    mean_stderr(&values)
                })
                .collect()
        })
        .collect();
    Panel {
        title: title.into(),
        categories,
        series: groups.iter().map(|(name, _)| name.clone()).collect(),
        bars,
    }
}

fn charts(records: &[Record]) -> Vec<Chart> {
    let defaults: Vec<&Record> = records
        .iter()
        .filter(|r| at_default(records, r, None))
        .collect();
    let by_base: Vec<(String, Vec<&Record>)> = bases(records)
        .into_iter()
        .map(|b| {
            let members = defaults
                .iter()
                .copied()
                .filter(|r| r.facts.base == b)
                .collect();
            (b, members)
        })
        .collect();
    let figure1 = Chart {
        title: "Success by representation (Figure 1)".into(),
        x_label: "representation".into(),
        y_label: "success rate".into(),
        panels: vec![grouped(
            &defaults,
            &by_base,
            "each dataset at its default sizes",
        )],
    };
    let in_distribution = against(
        records,
        Axis::InDistribution,
        "In-distribution ablation",
        "evaluation context",
    );
    let latent: Vec<(String, Vec<&Record>)> = [("latent", false), ("inferrable", true)]
        .into_iter()
        .map(|(name, inferrable)| {
            let members = defaults
                .iter()
                .copied()
                .filter(|r| r.facts.inferrable == inferrable)
                .collect();
            (name.to_string(), members)
        })
        .collect();
    let latent_chart = Chart {
        title: "Latent against inferrable contexts".into(),
        x_label: "representation".into(),
        y_label: "success rate".into(),
        panels: vec![grouped(&defaults, &latent, "datasets grouped by context")],
    };
    vec![
        figure1,
        against(
            records,
            Axis::FinetuneSize,
            "Success against finetuning size",
            "finetuning episodes",
        ),
        against(
            records,
            Axis::PretrainSize,
            "Success against pretraining size",
            "pretraining episodes",
        ),
        against(records, Axis::Nstep, "Success against n-step horizon", "n"),
        in_distribution,
        latent_chart,
        action_probe(records),
        against(
            records,
            Axis::PretrainSteps,
            "Success against pretraining steps",
            "pretraining steps",
        ),
        against(
            records,
            Axis::PretrainLr,
            "Success against the pretraining learning rate",
            "peak lr (before batch scaling)",
        ),
        against(records, Axis::Crop, "Success by pretraining crop", "crop"),
    ]
}

/// The action-prediction probe: each base's BC train and validation losses at its default point,
/// divided by the mean Pixels+Aug validation loss of that base when the sweep has it.
fn action_probe(records: &[Record]) -> Chart {
    let mut normalized = true;
    let panels = bases(records)
        .into_iter()
        .map(|base| {
            let rows: Vec<&Record> = records
                .iter()
                .filter(|r| r.facts.base == base && at_default(records, r, None))
                .collect();
            let scratch: Vec<f64> = rows
                .iter()
                .filter(|r| r.representation == "pixels_aug")
                .filter_map(|r| r.val_loss)
                .collect();
            let scale = positive_mean(&scratch).unwrap_or_else(|| {
                normalized = false;
                1.0
            });
            let losses: Vec<Losses> = rows
                .iter()
                .map(|r| (r.representation.clone(), r.train_loss, r.val_loss))
                .collect();
            loss_panel(base, &losses, scale)
        })
        .collect();
    Chart {
        title: "Action prediction probe (BC loss of the finetuned head)".into(),
        x_label: "representation".into(),
        y_label: match normalized {
            true => "loss / Pixels+Aug validation loss".into(),
            false => "loss (no Pixels+Aug run to normalize by)".into(),
        },
        panels,
    }
}

/// The mean of `values`, if there are any and it is positive (a loss to normalize by).
fn positive_mean(values: &[f64]) -> Option<f64> {
    mean_stderr(values).map(|b| b.mean).filter(|&m| m > 0.0)
}

/// A category (representation or probe source) with one policy's train and validation loss.
type Losses = (String, Option<f64>, Option<f64>);

/// Train and validation bars per category, in the paper's order, each loss divided by `scale`.
fn loss_panel(title: String, losses: &[Losses], scale: f64) -> Panel {
    let categories = in_paper_order(losses.iter().map(|l| l.0.clone()));
    let bars = [|l: &Losses| l.1, |l: &Losses| l.2]
        .iter()
        .map(|loss| {
            categories
                .iter()
                .map(|name| {
                    let values: Vec<f64> = losses
                        .iter()
                        .filter(|l| &l.0 == name)
                        .filter_map(loss)
                        .map(|v| v / scale)
                        .collect();
                    mean_stderr(&values)
                })
                .collect()
        })
        .collect();
    Panel {
        title,
        categories,
        series: vec!["train".into(), "validation".into()],
        bars,
    }
}

/// Three decimals, or three significant digits for small losses.
fn number(value: f64) -> String {
    match value.abs() {
        v if v > 0.0 && v < 0.01 => format!("{value:.2e}"),
        _ => format!("{value:.3}"),
    }
}

/// A figure's numbers as markdown: a table per panel, series as rows.
fn table(chart: &Chart, stem: &str) -> String {
    let mut out = format!("\n## {} (`{stem}.png`)\n", chart.title);
    for panel in &chart.panels {
        let _ = writeln!(
            out,
            "\n{} — rows: series, columns: {}\n",
            panel.title, chart.x_label
        );
        let _ = writeln!(out, "| | {} |", panel.categories.join(" | "));
        let _ = writeln!(out, "|---|{}", "---|".repeat(panel.categories.len()));
        for (name, bars) in panel.series.iter().zip(&panel.bars) {
            let cells: Vec<String> = bars
                .iter()
                .map(|b| match b {
                    Some(b) => format!("{} ± {} ({})", number(b.mean), number(b.stderr), b.count),
                    None => "–".into(),
                })
                .collect();
            let _ = writeln!(out, "| {name} | {} |", cells.join(" | "));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standard_error_over_policies() {
        let bar = mean_stderr(&[0.0, 1.0, 0.5, 0.5]).unwrap();
        assert!((bar.mean - 0.5).abs() < 1e-12);
        // sample sd = sqrt(0.5/3); se = sd / 2
        assert!((bar.stderr - (0.5f64 / 3.0).sqrt() / 2.0).abs() < 1e-12);
        assert_eq!(mean_stderr(&[0.25]).unwrap().stderr, 0.0);
        assert!(mean_stderr(&[]).is_none());
    }

    fn id_run(steps: u64, pad: u32) -> Record {
        let facts = serde_json::json!({
            "id": format!("id-{steps}-{pad}"), "base": "b", "env": "point_mass",
            "inferrable": false, "representations": ["id"], "pretrain_episodes": 1000,
            "finetune_episodes": 2, "context": 0, "seeds": [0], "nstep": 1,
            "in_distribution": false, "pretrain_steps": steps, "pretrain_lr": 4e-3,
            "crop": {"pad": pad, "shared": false}, "base_pretrain_lr": 4e-3,
        });
        Record {
            facts: serde_json::from_value(facts).unwrap(),
            representation: "id".into(),
            success: 0.5,
            train_loss: None,
            val_loss: None,
        }
    }

    #[test]
    fn a_figure_is_drawn_where_its_axis_was_varied() {
        // Steps 1k, 4k and 16k with the reference's crop; the crops varied only at 4k.
        let records: Vec<Record> = [(1000, 8), (4000, 8), (16000, 8), (4000, 0), (4000, 4)]
            .into_iter()
            .map(|(steps, pad)| id_run(steps, pad))
            .collect();
        let shown = |free: Option<Axis>| -> Vec<String> {
            (records.iter())
                .filter(|r| at_default(&records, r, free))
                .map(|r| r.facts.id.clone())
                .collect()
        };
        // Figure 1 holds the longest pretraining and the reference's crop.
        assert_eq!(shown(None), ["id-16000-8"]);
        assert_eq!(
            shown(Some(Axis::Crop)),
            ["id-4000-8", "id-4000-0", "id-4000-4"]
        );
        assert_eq!(
            shown(Some(Axis::PretrainSteps)),
            ["id-1000-8", "id-4000-8", "id-16000-8"]
        );
    }
}
