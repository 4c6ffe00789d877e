//! The paper's values beside idx's: success rates read off the figures in the reference
//! repository's notebook (`notebooks/paper figures.ipynb`; davidbrandfonbrener/imitation_pretraining,
//! commit 4fe003e). The notebook holds the figures only as images, so the values are measurements
//! of those images, to about ±0.005 (`paper_values.csv`, each row naming its cell; docs/report.md
//! says how).
//! Where a panel's env and a (series, category) have a value, the figure marks it and the table
//! adds a row.

use super::*;

const CSV: &str = include_str!("paper_values.csv");

struct PaperValue {
    figure: String,
    env: String,
    representation: String,
    axis_value: String,
    mean: f64,
}

fn paper_values() -> Vec<PaperValue> {
    let mut reader = csv::Reader::from_reader(CSV.as_bytes());
    let rows = reader
        .records()
        .map(|r| r.expect("paper_values.csv is idx's own"));
    rows.map(|r| PaperValue {
        figure: r[0].to_string(),
        env: r[1].to_string(),
        representation: r[2].to_string(),
        axis_value: r[4].to_string(),
        mean: r[5].parse().expect("paper_values.csv is idx's own"),
    })
    .collect()
}

/// The paper's name of an env, from a run's facts (`EnvName`'s debug form).
fn paper_env(env: &str) -> Option<&'static str> {
    Some(match env {
        "PointMass" => "point_mass",
        "PickPlace" => "pick_place",
        "Door" => "door",
        "MetaworldMl45" => "metaworld_ml45",
        "MetaworldR3m" => "metaworld_r3m",
        "Kitchen" => "kitchen",
        _ => return None,
    })
}

/// Adds the paper's values to the panels of `chart` (figure `stem`) whose base is one of the
/// paper's envs, at the default settings. A baseline band (the same at every x) gets none.
pub(super) fn annotate(chart: &mut Chart, stem: &str, records: &[Record]) {
    let values: Vec<PaperValue> = paper_values()
        .into_iter()
        .filter(|v| v.figure == stem)
        .collect();
    if values.is_empty() {
        return;
    }
    for panel in &mut chart.panels {
        let Some(record) = records.iter().find(|r| r.facts.base == panel.title) else {
            continue;
        };
        let Some(env) = paper_env(&record.facts.env) else {
            continue;
        };
        for series in panel.series.iter().filter(|s| !panel.baselines.contains(s)) {
            for category in &panel.categories {
                let found = values.iter().find(|v| {
                    v.env == env && &v.representation == series && &v.axis_value == category
                });
                if let Some(v) = found {
                    panel.paper.push((series.clone(), category.clone(), v.mean));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_values_parse_and_name_their_source() {
        let values = paper_values();
        assert!(values.len() > 300, "{}", values.len());
        assert!(values.iter().all(|v| (0.0..=1.0).contains(&v.mean)));
        assert!(CSV
            .lines()
            .skip(1)
            .all(|l| l.contains("paper figures.ipynb, cell")));
        // Point mass, ID at 10 finetuning demos: one value.
        let found: Vec<&PaperValue> = (values.iter())
            .filter(|v| v.figure == "success_vs_finetune_size" && v.env == "point_mass")
            .filter(|v| v.representation == "id" && v.axis_value == "10")
            .collect();
        assert_eq!(found.len(), 1);
    }
}
