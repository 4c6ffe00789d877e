//! The probe figures: representation → state (against steps too), the cross-representation
//! matrix, and the action-prediction probe from the finetuning heads' losses.

use super::*;

/// Representation → state: each source's train and validation loss, divided by ID's train loss of
/// the same base (docs/reference.md §6) when the sweep has it.
pub(super) fn state_probe(probes: &[ProbeRecord]) -> Chart {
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
pub(super) fn state_probe_against_steps(probes: &[ProbeRecord]) -> Chart {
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
            let categories = steps.iter().map(u64::to_string).collect();
            let state_probe = series.iter().filter(|s| *s == "state").cloned().collect();
            Panel {
                x_values: Some(steps.iter().map(|&n| n as f64).collect()),
                baselines: state_probe,
                ..Panel::bars(base, categories, series, bars)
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
pub(super) fn cross_probe(probes: &[ProbeRecord]) -> chart::Heatmap {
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

/// The action-prediction probe: each base's BC train and validation losses at its default point,
/// divided by the mean Pixels+Aug validation loss of that base when the sweep has it.
pub(super) fn action_probe(records: &[Record]) -> Chart {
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
pub(super) fn positive_mean(values: &[f64]) -> Option<f64> {
    mean_stderr(values).map(|b| b.mean).filter(|&m| m > 0.0)
}

/// A category (representation or probe source) with one policy's train and validation loss.
pub(super) type Losses = (String, Option<f64>, Option<f64>);

/// Train and validation bars per category, in the paper's order, each loss divided by `scale`.
pub(super) fn loss_panel(title: String, losses: &[Losses], scale: f64) -> Panel {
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
    let series = vec!["train".into(), "validation".into()];
    Panel::bars(title, categories, series, bars)
}
