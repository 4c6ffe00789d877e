//! The success figures: which records each figure holds at the base's default point, and the
//! bars (mean ± standard error over finetuned policies) of each axis it varies.

use super::*;

/// The distinct names, representations in the paper's order (others, such as `state`, first).
pub(super) fn in_paper_order(names: impl IntoIterator<Item = String>) -> Vec<String> {
    let mut names: Vec<String> = names.into_iter().collect();
    let order = Representation::paper_order();
    names.sort_by_key(|n| (order.iter().position(|r| r.name() == n), n.clone()));
    names.dedup();
    names
}

pub(super) fn sorted_representations(records: &[&Record]) -> Vec<String> {
    in_paper_order(records.iter().map(|r| r.representation.clone()))
}

/// The distinct values, in the order they first occur.
pub(super) fn first_seen(values: impl IntoIterator<Item = String>) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for value in values {
        if !out.contains(&value) {
            out.push(value);
        }
    }
    out
}

/// `bars[series][x]`: a bar over the values `of(series, x)` picks, `None` where there are none.
pub(super) fn bar_grid<S, X>(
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
pub(super) fn mean_stderr(values: &[f64]) -> Option<Bar> {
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
pub(super) enum Axis {
    PretrainSize,
    FinetuneSize,
    Nstep,
    InDistribution,
    PretrainSteps,
    PretrainLr,
    Crop,
}

pub(super) fn value(facts: &RunFacts, axis: Axis) -> f64 {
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
pub(super) fn label(axis: Axis, x: f64) -> String {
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

pub(super) const AXES: [Axis; 7] = [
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
pub(super) fn pretraining_only(axis: Axis) -> bool {
    matches!(axis, Axis::PretrainSteps | Axis::PretrainLr | Axis::Crop)
}

pub(super) fn is_scratch(record: &Record) -> bool {
    record.facts.pretrain_steps == 0
}

/// Whether a record sits at its base's default point on every axis but `free`: the largest
/// sizes and step count, the smallest horizon, out-of-distribution evaluation, the reference's
/// crop and the base config's learning rate. Where the sweep varied `free` only at another value
/// of an axis (crops at 4000 steps, learning rates at 1000), the figure is drawn there instead:
/// at the value with the most values of `free`.
pub(super) fn at_default(records: &[Record], record: &Record, free: Option<Axis>) -> bool {
    at_set_defaults(records, record, None) && at_axis_defaults(records, record, free)
}

/// The keys of the grid's `set:` axes, in the order the sweep lists them.
pub(super) fn set_keys(records: &[Record]) -> Vec<String> {
    first_seen(
        records
            .iter()
            .flat_map(|r| r.facts.set.iter().map(|(k, _)| k.clone())),
    )
}

fn set_value<'a>(record: &'a Record, key: &str) -> Option<&'a str> {
    (record.facts.set.iter())
        .find(|(k, _)| k == key)
        .map(|(_, v)| v.as_str())
}

/// Whether a record sits, on every `set:` axis but `free`, at the value its base's runs list
/// first (the grid's first value: a `set:` axis has no default of its own).
fn at_set_defaults(records: &[Record], record: &Record, free: Option<&str>) -> bool {
    record.facts.set.iter().all(|(key, value)| {
        Some(key.as_str()) == free
            || (records.iter())
                .filter(|r| r.facts.base == record.facts.base)
                .find_map(|r| set_value(r, key))
                == Some(value.as_str())
    })
}

/// A panel per base: the representations' success at each value of the `set:` axis `key`, the
/// named axes and the other `set:` axes held at their defaults.
pub(super) fn against_set(records: &[Record], key: &str) -> Chart {
    let panels = bases(records)
        .into_iter()
        .map(|base| {
            let rows: Vec<&Record> = (records.iter())
                .filter(|r| r.facts.base == base && at_axis_defaults(records, r, None))
                .filter(|r| at_set_defaults(records, r, Some(key)))
                .collect();
            let xs = first_seen(
                rows.iter()
                    .filter_map(|r| set_value(r, key).map(String::from)),
            );
            let series = sorted_representations(&rows);
            let bars = bar_grid(&series, &xs, |name, x| {
                (rows.iter())
                    .filter(|r| &r.representation == name && set_value(r, key) == Some(x))
                    .map(|r| r.success)
                    .collect()
            });
            Panel::bars(base, xs, series, bars)
        })
        .collect();
    Chart {
        title: format!("Success against {key}"),
        x_label: key.into(),
        y_label: "success rate".into(),
        panels,
    }
}

/// [`at_default`] over the named axes only.
fn at_axis_defaults(records: &[Record], record: &Record, free: Option<Axis>) -> bool {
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
pub(super) fn most_common(values: &[f64]) -> Option<f64> {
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

pub(super) fn bases(records: &[Record]) -> Vec<String> {
    first_seen(records.iter().map(|r| r.facts.base.clone()))
}

/// Whether `axis` is a size or a step count: drawn as lines on a log axis.
fn numeric(axis: Axis) -> bool {
    matches!(
        axis,
        Axis::PretrainSize | Axis::FinetuneSize | Axis::PretrainSteps
    )
}

/// A panel per base: the representations' success at each value of `axis`.
pub(super) fn against(records: &[Record], axis: Axis, title: &str, x_label: &str) -> Chart {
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
            let baselines = (series.iter())
                .filter(|name| {
                    let own = rows.iter().filter(|r| &r.representation == *name);
                    own.clone().count() > 0 && own.clone().all(|r| everywhere(r))
                })
                .cloned()
                .collect();
            let categories = xs.iter().map(|&x| label(axis, x)).collect();
            Panel {
                x_values: numeric(axis).then(|| xs.clone()),
                baselines,
                ..Panel::bars(base, categories, series, bars)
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
pub(super) fn grouped(
    records: &[&Record],
    groups: &[(String, Vec<&Record>)],
    title: &str,
) -> Panel {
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
    let series = groups.iter().map(|(name, _)| name.clone()).collect();
    Panel::bars(title.into(), categories, series, bars)
}

pub(super) fn charts(records: &[Record]) -> Vec<Chart> {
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
            seed: crate::run::SeedResult {
                seed_index: 0,
                episodes: 2,
                successes: 1,
                videos: Vec::new(),
                offline: None,
            },
            train_loss: None,
            val_loss: None,
        }
    }

    #[test]
    fn offline_evaluations_are_tabled_per_representation_and_base() {
        assert_eq!(
            offline_table(&[id_run(1000, 8)]),
            "",
            "no offline runs, no table"
        );
        let offline = |representation: &str, mse: f64| {
            let mut record = id_run(1000, 8);
            record.representation = representation.into();
            record.seed.offline = Some(crate::run::OfflineResult {
                transitions: 69,
                action_mse: mse,
            });
            record
        };
        let records = [
            offline("id", 0.02),
            offline("id", 0.04),
            offline("states", 0.5),
        ];
        let table = offline_table(&records);
        assert!(table.contains("| id | 0.030 ± 0.010 (2) |"), "{table}");
        assert!(table.contains("| states | 0.500 ± 0.000 (1) |"), "{table}");
        let csv = String::from_utf8(super::super::results::results_csv(&records).unwrap()).unwrap();
        assert!(csv.lines().next().unwrap().ends_with(",offline_action_mse"));
        assert!(csv.lines().nth(1).unwrap().ends_with(",0.02"), "{csv}");
    }

    #[test]
    fn runs_that_differ_in_a_set_axis_are_drawn_apart() {
        let with_lr = |lr: &str, success: f64| {
            let mut record = id_run(16000, 8);
            record.facts.id = format!("id-lr{lr}");
            record.facts.set = vec![("finetune.lr".into(), lr.into())];
            record.success = success;
            record
        };
        let records = vec![with_lr("0.001", 0.25), with_lr("0.003", 0.75)];
        assert_eq!(set_keys(&records), ["finetune.lr"]);
        // The other figures hold the grid's first value; this one shows both, apart.
        let held: Vec<&str> = (records.iter())
            .filter(|r| at_default(&records, r, None))
            .map(|r| r.facts.id.as_str())
            .collect();
        assert_eq!(held, ["id-lr0.001"]);
        let chart = against_set(&records, "finetune.lr");
        assert_eq!(chart.panels[0].categories, ["0.001", "0.003"]);
        let means: Vec<f64> = chart.panels[0].bars[0]
            .iter()
            .map(|b| b.as_ref().unwrap().mean)
            .collect();
        assert_eq!(means, [0.25, 0.75]);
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
