//! The plan that `idx run` and `idx sweep` print before their first step, and the refusals made
//! there: datasets the disk cannot hold, and, on a terminal without `--yes`, an estimate past a
//! day. A sweep on a GPU plans in a child process (`idx start-check`), so that its own process
//! never opens the GPUs its workers are given. On a terminal the rates it lacks are measured (and kept, as `idx plan` keeps them); off
//! one (a batch job, a sweep's log) it prints what was measured before and measures nothing.

use super::{configs_of, estimate, print_figures, print_header, size, Estimate, Rates};
use crate::artifacts::Artifacts;
use crate::config::Override;
use crate::runtime::Client;
use anyhow::{bail, Result};
use std::io::IsTerminal;
use std::path::Path;

/// Seconds past which a start on a terminal asks for `--yes`.
const DAY: f64 = 86_400.0;

/// Where and how a run or sweep is about to start.
pub struct Start<'a> {
    /// The run's or sweep's directory.
    pub out: &'a Path,
    /// A sweep's shared root, whose datasets are named by their plan hash; None for a run, whose
    /// datasets are `<out>/data/<name>`.
    pub shared: Option<&'a Path>,
    pub workers: usize,
    /// Start even where the estimate passes a day.
    pub yes: bool,
}

/// Prints the plan of the config or sweep at `path`, then refuses what cannot finish.
pub fn before_start(
    path: &Path,
    overrides: &[Override],
    artifacts_dir: &Path,
    client: &Client,
    start: &Start,
) -> Result<()> {
    let configs = configs_of(path, overrides)?;
    let artifacts = Artifacts::open(artifacts_dir)?;
    // A graph that is not exported is the run's own error to report, next.
    if configs
        .iter()
        .any(|c| c.check_exported(&artifacts).is_err())
    {
        return Ok(());
    }
    let interactive = std::io::stdin().is_terminal() && std::io::stderr().is_terminal();
    let mut rates = Rates::with_client(&artifacts, client.clone(), interactive)?;
    let estimate = estimate(&configs, &mut rates)?;
    if interactive {
        rates.save()?;
    }
    let mut err = std::io::stderr().lock();
    print_header(&mut err, path, &estimate, &rates)?;
    print_figures(&mut err, &estimate, client.device, start.workers, false)?;
    drop(err);
    check_disk(&estimate, start)?;
    let total = estimate.total();
    let (warn, refuse) = past_a_day(total, interactive, start.yes);
    if warn {
        eprintln!(
            "plan: {} passes a day on {}: `--device cuda` on a GPU node, or fewer steps and \
             episodes with `--set` (pretrain.steps, data.pretrain_episodes, eval.episodes)",
            super::hms(total),
            client.device.name()
        );
    }
    if refuse {
        bail!("not started: pass --yes to start it anyway");
    }
    Ok(())
}

/// Whether an estimate of `total` seconds is warned of, and whether the start is refused: only
/// on a terminal, and not with `--yes`. An unmeasured (NaN) estimate passes.
fn past_a_day(total: f64, interactive: bool, yes: bool) -> (bool, bool) {
    let long = total > DAY;
    (long, long && interactive && !yes)
}

/// Refuses datasets still to write that need more than the free disk under `out`.
fn check_disk(estimate: &Estimate, start: &Start) -> Result<()> {
    let pending: Vec<_> = estimate
        .datasets
        .iter()
        .filter(|d| {
            let dir = match start.shared {
                Some(root) => root.join("data").join(&d.shared),
                None => start.out.join("data").join(&d.name),
            };
            !dir.join("index.json").exists()
        })
        .collect();
    // Datasets whose compressed size is not measured yet count nothing: the sum is a lower bound.
    let stored: f64 = pending
        .iter()
        .map(|d| d.stored_bytes)
        .filter(|b| b.is_finite())
        .sum();
    let Ok(free) = crate::free_space::free_bytes(start.out).map(|b| b as f64) else {
        return Ok(());
    };
    if stored <= free {
        return Ok(());
    }
    bail!(
        "the datasets still to write take {} as stored, more than the {} free under {}: choose \
         another --out on a larger disk, or fewer episodes with --set (data.pretrain_episodes)",
        size(stored),
        size(free),
        start.out.display()
    )
}

#[cfg(test)]
mod tests {
    use super::past_a_day;

    #[test]
    fn only_a_terminal_start_past_a_day_without_yes_is_refused() {
        assert_eq!(past_a_day(3600.0, true, false), (false, false));
        assert_eq!(past_a_day(2.0 * 86_400.0, true, false), (true, true));
        assert_eq!(past_a_day(2.0 * 86_400.0, true, true), (true, false));
        assert_eq!(past_a_day(2.0 * 86_400.0, false, false), (true, false));
        assert_eq!(past_a_day(f64::NAN, true, false), (false, false));
    }
}
