//! `idx import kitchen`: the relay-policy-learning demonstrations, as play-to-policy preprocessed
//! them (docs/reference.md §1.3), into an idx episode store with re-rendered images.
//!
//! Everything is read and checked before anything is written, and the store is built in a
//! temporary directory that is renamed into place at the end, so bad input leaves no dataset.

use super::{DatasetInfo, Episode, Index, Store, FORMAT};
use crate::atomic_file::sha256_hex;
use crate::config::RenderConfig;
use crate::envs::kitchen::{subtasks, Kitchen, KitchenOptions, Progress, STATE_DIM};
use crate::envs::RenderSettings;
use crate::npy::{self, Array};
use anyhow::{bail, ensure, Context, Result};
use std::path::Path;

const OBSERVATIONS: &str = "observations_seq.npy";
const ACTIONS: &str = "actions_seq.npy";
const MASK: &str = "existence_mask.npy";
const COMPLETED: &str = "completed_task_ids.npy";
/// play-to-policy's observation width: 30 state dims, then 30 D4RL goal dims (dropped).
const OBSERVATION_DIM: usize = 60;
const ACTION_DIM: usize = 9;
/// Episodes the reference drops as mislabelled (docs/reference.md §1.3).
pub const MISLABELLED: [usize; 13] = [
    77, 106, 133, 158, 322, 364, 365, 391, 414, 493, 511, 540, 546,
];

/// One relay episode, checked: its states (L × 30), actions (L × 9) and ordered subtasks.
struct RelayEpisode {
    index: usize,
    states: Vec<f64>,
    actions: Vec<f32>,
    order: [usize; subtasks::PER_CONTEXT],
}

/// What an import read and kept.
#[derive(Debug)]
pub struct ImportSummary {
    pub episodes_in_files: usize,
    pub dropped_mislabelled: Vec<usize>,
    /// Episodes whose states reach fewer than four subtasks (only when the order is derived).
    pub dropped_incomplete: Vec<usize>,
    pub derived_orders: bool,
    pub index: Index,
}

fn read(dir: &Path, file: &str) -> Result<Array> {
    let path = dir.join(file);
    let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
    npy::decode(&bytes, &path.display().to_string())
}

fn expect_shape(
    dir: &Path,
    file: &str,
    array: &Array,
    want: &[Option<usize>],
    what: &str,
) -> Result<()> {
    let fits = array.shape.len() == want.len()
        && array
            .shape
            .iter()
            .zip(want)
            .all(|(d, w)| w.is_none_or(|w| *d == w));
    ensure!(
        fits,
        "{}: shape {:?}, expected {what}",
        dir.join(file).display(),
        array.shape
    );
    Ok(())
}

/// Reads and checks the play-to-policy arrays in `from`, keeping nothing (the fuzz target).
pub(crate) fn check_relay(from: &Path) -> Result<()> {
    read_relay(from).map(drop)
}

/// Reads and checks the play-to-policy arrays in `from`, returning the episodes to keep.
fn read_relay(from: &Path) -> Result<(Vec<RelayEpisode>, ImportSummary)> {
    ensure!(
        from.is_dir(),
        "kitchen data directory {} not found",
        from.display()
    );
    let observations = read(from, OBSERVATIONS)?;
    expect_shape(
        from,
        OBSERVATIONS,
        &observations,
        &[None, None, Some(OBSERVATION_DIM)],
        "(T, N, 60), time-major",
    )?;
    let (t_max, n) = (observations.shape[0], observations.shape[1]);
    let actions = read(from, ACTIONS)?;
    expect_shape(
        from,
        ACTIONS,
        &actions,
        &[Some(t_max), Some(n), Some(ACTION_DIM)],
        &format!("({t_max}, {n}, 9) to match {OBSERVATIONS}"),
    )?;
    let mask = read(from, MASK)?;
    expect_shape(
        from,
        MASK,
        &mask,
        &[Some(t_max), Some(n)],
        &format!("({t_max}, {n}) to match {OBSERVATIONS}"),
    )?;
    let completed = if from.join(COMPLETED).exists() {
        let array = read(from, COMPLETED)?;
        expect_shape(
            from,
            COMPLETED,
            &array,
            &[Some(n), Some(subtasks::PER_CONTEXT)],
            &format!("({n}, 4) subtask indices"),
        )?;
        Some(array.to_f64())
    } else {
        None
    };
    let (observations, actions, mask) = (observations.to_f64(), actions.to_f64(), mask.to_f64());
    let mut summary = ImportSummary {
        episodes_in_files: n,
        dropped_mislabelled: Vec::new(),
        dropped_incomplete: Vec::new(),
        derived_orders: completed.is_none(),
        index: Index {
            info: empty_info(),
            episodes: Vec::new(),
        },
    };
    let mut kept = Vec::new();
    for e in 0..n {
        let length = mask_length(&mask, t_max, n, e)
            .with_context(|| format!("{}: episode {e}", from.join(MASK).display()))?;
        if MISLABELLED.contains(&e) {
            summary.dropped_mislabelled.push(e);
            continue;
        }
        let mut states = Vec::with_capacity(length * STATE_DIM);
        let mut episode_actions = Vec::with_capacity(length * ACTION_DIM);
        for t in 0..length {
            let at = (t * n + e) * OBSERVATION_DIM;
            states.extend_from_slice(&observations[at..at + STATE_DIM]);
            let at = (t * n + e) * ACTION_DIM;
            episode_actions.extend(actions[at..at + ACTION_DIM].iter().map(|&a| a as f32));
        }
        if let Some(bad) = states.iter().position(|v| !v.is_finite()) {
            bail!(
                "{}: episode {e} has a non-finite state at step {} within its mask",
                from.join(OBSERVATIONS).display(),
                bad / STATE_DIM
            );
        }
        if episode_actions.iter().any(|a| !a.is_finite()) {
            bail!(
                "{}: episode {e} has a non-finite action within its mask",
                from.join(ACTIONS).display()
            );
        }
        let order = match &completed {
            Some(ids) => {
                let row = &ids[e * subtasks::PER_CONTEXT..(e + 1) * subtasks::PER_CONTEXT];
                subtasks::context_order(row)
                    .with_context(|| format!("{}: episode {e}", from.join(COMPLETED).display()))?
            }
            None => match first_reached(&states) {
                Some(order) => order,
                None => {
                    summary.dropped_incomplete.push(e);
                    continue;
                }
            },
        };
        kept.push(RelayEpisode {
            index: e,
            states,
            actions: episode_actions,
            order,
        });
    }
    ensure!(
        !kept.is_empty(),
        "{}: no episode left to import",
        from.display()
    );
    Ok((kept, summary))
}

/// An episode's length: its mask is ones, then zeros (the reference takes the last one's index
/// plus one, which only agrees with the data when the ones are contiguous).
fn mask_length(mask: &[f64], t_max: usize, n: usize, e: usize) -> Result<usize> {
    let column: Vec<f64> = (0..t_max).map(|t| mask[t * n + e]).collect();
    ensure!(
        column.iter().all(|&m| m == 0.0 || m == 1.0),
        "the mask holds values other than 0 and 1"
    );
    let length = column
        .iter()
        .rposition(|&m| m == 1.0)
        .map_or(0, |last| last + 1);
    ensure!(
        length >= 2,
        "the mask gives {length} steps; an episode needs at least 2"
    );
    ensure!(
        column[..length].iter().all(|&m| m == 1.0),
        "the mask has a gap before its last 1 at step {}",
        length - 1
    );
    Ok(length)
}

/// The order in which subtasks first come within the threshold of their goals, when four do.
fn first_reached(states: &[f64]) -> Option<[usize; subtasks::PER_CONTEXT]> {
    let mut order = Vec::new();
    for state in states.chunks_exact(STATE_DIM) {
        for task in 0..subtasks::SUBTASKS.len() {
            if !order.contains(&task) && subtasks::reached(task, state) {
                order.push(task);
            }
        }
    }
    (order.len() >= subtasks::PER_CONTEXT).then(|| [order[0], order[1], order[2], order[3]])
}

fn empty_info() -> DatasetInfo {
    DatasetInfo {
        format: FORMAT,
        env: "Kitchen".into(),
        image_size: 0,
        action_dim: ACTION_DIM,
        state_dim: STATE_DIM,
        target_dim: STATE_DIM,
        episodes: 0,
        plan_hash: String::new(),
        rendered: None,
    }
}

/// An imported episode in idx's layout: observation t is state t (rendered), action t is the
/// relay action taken there; the last action is unused (docs/reference.md §1.3), so L states give
/// L − 1 transitions. Success is the reference's: all four subtasks done by step t.
fn to_episode(env: &mut Kitchen, relay: &RelayEpisode, image_size: usize) -> Result<Episode> {
    let length = relay.states.len() / STATE_DIM;
    let mut frames = Vec::with_capacity(length * image_size * image_size * 3);
    let mut progress = Progress::new(relay.order, false);
    let mut successes = Vec::with_capacity(length);
    for state in relay.states.chunks_exact(STATE_DIM) {
        frames.extend(env.render_state(state)?);
        progress.update(state);
        successes.push(progress.all_done());
    }
    let states: Vec<f32> = relay.states.iter().map(|&v| v as f32).collect();
    Ok(Episode {
        image_size,
        action_dim: ACTION_DIM,
        target_dim: STATE_DIM,
        state_dim: STATE_DIM,
        frames,
        actions: relay.actions[..(length - 1) * ACTION_DIM].to_vec(),
        targets: states.clone(),
        states,
        successes,
    })
}

/// Imports the relay data in `from` into a new store at `out` (which must not exist).
pub fn import_kitchen(
    from: &Path,
    out: &Path,
    image_size: usize,
    render: RenderConfig,
) -> Result<ImportSummary> {
    let settings = RenderSettings::from(&render);
    ensure!(
        !out.exists(),
        "{} already exists; choose another output directory or delete it",
        out.display()
    );
    let (episodes, mut summary) = read_relay(from)?;
    let mut provenance = String::new();
    for file in [OBSERVATIONS, ACTIONS, MASK, COMPLETED] {
        if let Ok(bytes) = std::fs::read(from.join(file)) {
            provenance.push_str(&format!("{file}:{}\n", sha256_hex(&bytes)));
        }
    }
    let info = DatasetInfo {
        image_size,
        episodes: episodes.len(),
        plan_hash: sha256_hex(provenance.as_bytes()),
        rendered: Some(render.label().into()),
        ..empty_info()
    };
    let index = super::build_in_place(out, |tmp| {
        write_store(tmp, info, &episodes, image_size, settings)
    })?;
    summary.index = index;
    Ok(summary)
}

fn write_store(
    dir: &Path,
    info: DatasetInfo,
    episodes: &[RelayEpisode],
    image_size: usize,
    settings: RenderSettings,
) -> Result<Index> {
    let store = Store::create(dir, info)?;
    let mut env = Kitchen::new(Some((settings, image_size)), KitchenOptions::default())?;
    let bar = crate::progress::bar(episodes.len() as u64, "import kitchen", "episodes");
    for (id, relay) in episodes.iter().enumerate() {
        let episode = to_episode(&mut env, relay, image_size)?;
        let context = subtasks::as_context(&relay.order);
        // The context id is the episode's index in the relay files, as the reference's task_id.
        store.write(id, relay.index as u64, &context, 0, &episode)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    store.finish()
}
