//! `results.csv`: one tidy row per run, representation and finetuning seed, with every sweep axis
//! as a column, so that pandas or seaborn can replot anything without reading run directories.

use super::*;

/// The columns before a grid's `set:` axes (one `set.<key>` column each) and the results.
const AXES: [&str; 14] = [
    "run",
    "base",
    "env",
    "inferrable",
    "context",
    "pretrain_episodes",
    "finetune_episodes",
    "nstep",
    "in_distribution",
    "pretrain_steps",
    "pretrain_lr",
    "crop_pad",
    "crop_shared",
    "representation",
];
const RESULTS: [&str; 7] = [
    "seed_index",
    "successes",
    "episodes",
    "success_rate",
    "train_actor_loss",
    "val_actor_loss",
    "offline_action_mse",
];

/// The CSV text of `records`.
pub(super) fn results_csv(records: &[Record]) -> Result<Vec<u8>> {
    let keys = set_keys(records);
    let mut writer = csv::Writer::from_writer(Vec::new());
    let set_columns = keys.iter().map(|k| format!("set.{k}"));
    let header: Vec<String> = (AXES.iter().map(|s| s.to_string()))
        .chain(set_columns)
        .chain(RESULTS.iter().map(|s| s.to_string()))
        .collect();
    writer.write_record(&header)?;
    let optional = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
    for r in records {
        let f = &r.facts;
        let axes = [
            f.id.clone(),
            f.base.clone(),
            f.env.clone(),
            f.inferrable.to_string(),
            f.context.to_string(),
            f.pretrain_episodes.to_string(),
            f.finetune_episodes.to_string(),
            f.nstep.to_string(),
            f.in_distribution.to_string(),
            f.pretrain_steps.to_string(),
            f.pretrain_lr.to_string(),
            f.crop.pad.to_string(),
            f.crop.shared.to_string(),
            r.representation.clone(),
        ];
        let set = keys.iter().map(|k| {
            (f.set.iter())
                .find(|(key, _)| key == k)
                .map_or(String::new(), |(_, v)| v.clone())
        });
        let results = [
            r.seed.seed_index.to_string(),
            r.seed.successes.to_string(),
            r.seed.episodes.to_string(),
            r.seed.rate().to_string(),
            optional(r.train_loss),
            optional(r.val_loss),
            optional(r.seed.offline.as_ref().map(|o| o.action_mse)),
        ];
        writer.write_record(axes.into_iter().chain(set).chain(results))?;
    }
    Ok(writer.into_inner()?)
}
