//! Reading a sweep directory: its plan (`sweep.json`), every finished run's per-policy results
//! and the probes its runs list.

use super::*;

/// One finetuned policy's success rate, its last logged BC losses, and the run it came from.
#[derive(Clone, Debug)]
pub struct Record {
    pub facts: RunFacts,
    pub representation: String,
    pub success: f64,
    /// The policy's evaluation (its seed, counts and videos).
    pub seed: crate::run::SeedResult,
    /// The last `actor_loss` of its train.csv (dropout on) and val.csv (the action-prediction
    /// probe, docs/reference.md §6).
    pub train_loss: Option<f64>,
    pub val_loss: Option<f64>,
}

/// Every finished run's per-policy results, and the ids of the unfinished runs.
pub(super) fn load(sweep_dir: &Path, runs: &[RunFacts]) -> Result<(Vec<Record>, Vec<String>)> {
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
                    seed: seed.clone(),
                    train_loss: crate::run::last_value(&dir.join("train.csv"), "actor_loss"),
                    val_loss: crate::run::last_value(&dir.join("val.csv"), "actor_loss"),
                });
            }
        }
    }
    Ok((records, unfinished))
}

/// The sweep's runs, from its `sweep.json`.
pub(super) fn load_plan(sweep_dir: &Path) -> Result<Vec<RunFacts>> {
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
pub(super) struct ProbeRecord {
    pub(super) base: String,
    pub(super) facts: RunFacts,
    pub(super) result: crate::run::ProbeResult,
}

pub(super) fn load_probes(sweep_dir: &Path, runs: &[RunFacts]) -> Vec<ProbeRecord> {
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
