//! Every figure's numbers as markdown tables for `report.md`.

use super::*;

pub(super) fn heatmap_table(heatmap: &chart::Heatmap, stem: &str) -> String {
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

/// The paper's values of a series, as table cells, if the panel has any.
fn paper_row(panel: &Panel, name: &str) -> Option<String> {
    let value = |category: &String| {
        (panel.paper.iter())
            .find(|(s, c, _)| s == name && c == category)
            .map(|p| p.2)
    };
    let values: Vec<Option<f64>> = panel.categories.iter().map(value).collect();
    values.iter().any(Option::is_some).then(|| {
        let cells: Vec<String> = (values.iter())
            .map(|v| v.map_or("–".into(), |v| format!("{v:.3}")))
            .collect();
        cells.join(" | ")
    })
}

/// Three decimals, or three significant digits for small losses.
pub(super) fn number(value: f64) -> String {
    match value.abs() {
        v if v > 0.0 && v < 0.01 => format!("{value:.2e}"),
        _ => format!("{value:.3}"),
    }
}

/// A figure's numbers as markdown: a table per panel, series as rows.
pub(super) fn table(chart: &Chart, stem: &str) -> String {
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
            if let Some(row) = paper_row(panel, name) {
                let _ = writeln!(out, "| {name} (the paper) | {row} |");
            }
        }
    }
    out
}

/// Runs on imported data (no simulator) are evaluated offline: each representation's validation
/// action MSE per base config, mean ± standard error (policies). Empty without such runs.
pub(super) fn offline_table(records: &[Record]) -> String {
    let offline: Vec<(&Record, f64)> = (records.iter())
        .filter_map(|r| Some((r, r.seed.offline.as_ref()?.action_mse)))
        .collect();
    if offline.is_empty() {
        return String::new();
    }
    let mut bases: Vec<&str> = offline.iter().map(|(r, _)| r.facts.base.as_str()).collect();
    bases.dedup();
    let mut representations: Vec<&str> = Vec::new();
    for (r, _) in &offline {
        if !representations.contains(&r.representation.as_str()) {
            representations.push(&r.representation);
        }
    }
    let mut out = String::from(
        "\n## Offline evaluation: validation action MSE\n\nRuns on imported data have no \
         simulator: each policy's action MSE over its finetuning set's validation split, mean ± \
         standard error (policies); lower is better.\n\n",
    );
    let _ = writeln!(out, "| | {} |", bases.join(" | "));
    let _ = writeln!(out, "|---|{}", "---|".repeat(bases.len()));
    for representation in representations {
        let cells: Vec<String> = (bases.iter())
            .map(|base| {
                let values: Vec<f64> = (offline.iter())
                    .filter(|(r, _)| r.representation == representation && r.facts.base == *base)
                    .map(|(_, v)| *v)
                    .collect();
                match values.is_empty() {
                    true => "–".into(),
                    false => {
                        let (mean, stderr) = crate::run::mean_and_stderr(&values);
                        format!("{} ± {} ({})", number(mean), number(stderr), values.len())
                    }
                }
            })
            .collect();
        let _ = writeln!(out, "| {representation} | {} |", cells.join(" | "));
    }
    out
}
