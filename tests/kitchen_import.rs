//! `idx import kitchen` on small arrays in exactly the play-to-policy layout: lengths from the
//! mask, the 13 mislabelled episodes dropped, contexts from completed_task_ids.npy or derived from
//! the states, re-rendered images equal to rendering the state directly, and bad input that is
//! named and leaves nothing behind.

use idx::config::RenderConfig;
use idx::data::{import_kitchen, Store};
use idx::envs::kitchen::{parse_ordering, Kitchen, KitchenOptions, INIT_QPOS, SUBTASKS};
use idx::envs::RenderSettings;
use std::path::{Path, PathBuf};

const EPISODES: usize = 80;
const T_MAX: usize = 8;
const IMAGE: usize = 32;
/// Imports draw the fast way here (the frames are compared with `RenderSettings::fast()` renders).
const FAST: RenderConfig = RenderConfig {
    fast: true,
    crop_viewport: false,
};
const ORDERS: [&str; 4] = ["m-k-s-sl", "b-t-sl-h", "k-b-t-s", "m-k-b-h"];

fn length(e: usize) -> usize {
    5 + e % 3
}

fn order(e: usize) -> [usize; 4] {
    parse_ordering(ORDERS[e % ORDERS.len()]).unwrap()
}

/// State t of episode e: the initial state with the first min(t, 4) subtasks of its order at goal.
fn state(e: usize, t: usize) -> [f64; 30] {
    let mut state = INIT_QPOS;
    for &task in order(e).iter().take(t.min(4)) {
        for (&i, &g) in SUBTASKS[task].elements.iter().zip(SUBTASKS[task].goal) {
            state[i] = g;
        }
    }
    state
}

fn action(e: usize, t: usize, j: usize) -> f64 {
    0.01 * e as f64 + 0.001 * t as f64 - 0.1 * j as f64
}

/// A .npy file as numpy writes it: format 1.0, C order, the header padded to 64 bytes.
fn npy(descr: &str, shape: &[usize], data: &[u8]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    out.extend(data);
    out
}

fn f64s(values: &[f64]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// Writes the four arrays (observations float64, actions float32, mask float64, ids int64).
fn write_relay(dir: &Path, with_completed: bool) {
    std::fs::create_dir_all(dir).unwrap();
    let mut observations = vec![0.0; T_MAX * EPISODES * 60];
    let mut actions = vec![0.0f32; T_MAX * EPISODES * 9];
    let mut mask = vec![0.0; T_MAX * EPISODES];
    for e in 0..EPISODES {
        for t in 0..T_MAX {
            let at = (t * EPISODES + e) * 60;
            if t < length(e) {
                observations[at..at + 30].copy_from_slice(&state(e, t));
                observations[at + 30..at + 60].fill(7.0); // D4RL goal dims, dropped
                mask[t * EPISODES + e] = 1.0;
                for j in 0..9 {
                    actions[(t * EPISODES + e) * 9 + j] = action(e, t, j) as f32;
                }
            } else if e == 1 {
                observations[at] = f64::NAN; // padding outside the mask is never read
            }
        }
    }
    std::fs::write(
        dir.join("observations_seq.npy"),
        npy("<f8", &[T_MAX, EPISODES, 60], &f64s(&observations)),
    )
    .unwrap();
    let bytes: Vec<u8> = actions.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(
        dir.join("actions_seq.npy"),
        npy("<f4", &[T_MAX, EPISODES, 9], &bytes),
    )
    .unwrap();
    std::fs::write(
        dir.join("existence_mask.npy"),
        npy("<f8", &[T_MAX, EPISODES], &f64s(&mask)),
    )
    .unwrap();
    if with_completed {
        let mut ids: Vec<i64> = (0..EPISODES)
            .flat_map(|e| order(e).map(|t| t as i64))
            .collect();
        // The file is authoritative: episode 0 is labelled another order than its states show.
        ids[..4].copy_from_slice(&[3, 2, 1, 0]);
        let bytes: Vec<u8> = ids.iter().flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(
            dir.join("completed_task_ids.npy"),
            npy("<i8", &[EPISODES, 4], &bytes),
        )
        .unwrap();
    }
}

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("idx-kitchen-import-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn imports_lengths_contexts_and_rerendered_images() {
    let mut direct = Kitchen::new(
        Some((RenderSettings::fast(), IMAGE)),
        KitchenOptions::default(),
    )
    .unwrap();
    for with_completed in [true, false] {
        let dir = scratch(&format!("ok-{with_completed}"));
        write_relay(&dir.join("relay"), with_completed);
        let out = dir.join("store");
        let summary = import_kitchen(&dir.join("relay"), &out, IMAGE, FAST).unwrap();
        assert_eq!(summary.dropped_mislabelled, [77]);
        assert_eq!(summary.derived_orders, !with_completed);
        let (store, index) = Store::open(&out).unwrap();
        assert_eq!(index.episodes.len(), EPISODES - 1);
        for entry in &index.episodes {
            let e = entry.context_id as usize;
            assert_ne!(e, 77);
            assert_eq!(
                entry.length,
                length(e) - 1,
                "episode {e}: L states, L - 1 transitions"
            );
            let want = if with_completed && e == 0 {
                [3, 2, 1, 0]
            } else {
                order(e)
            };
            let context: Vec<usize> = entry.context.iter().map(|&c| c as usize).collect();
            assert_eq!(context, want, "episode {e}");
        }
        for entry in index.episodes.iter().step_by(17) {
            let e = entry.context_id as usize;
            let episode = store.load(entry).unwrap();
            for t in 0..=entry.length {
                assert_eq!(
                    episode.frame(t),
                    direct.render_state(&state(e, t)).unwrap().as_slice(),
                    "episode {e} frame {t}"
                );
                let stored: Vec<f64> = episode.state(t).iter().map(|&v| v as f64).collect();
                let want: Vec<f64> = state(e, t).iter().map(|&v| v as f32 as f64).collect();
                assert_eq!(stored, want);
            }
            for t in 0..entry.length {
                let want: Vec<f32> = (0..9).map(|j| action(e, t, j) as f32).collect();
                assert_eq!(episode.action(t), want.as_slice());
            }
            // Success once all four subtasks of the context are done: from step 4 on (never for
            // episode 0 under its file label, whose subtasks its states do not all reach).
            let first = episode.successes.iter().position(|&s| s);
            let relabelled = with_completed && e == 0;
            assert_eq!(
                first,
                if relabelled { None } else { Some(4) },
                "episode {e}"
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

/// Each case breaks one file; the error names it and no store appears.
#[test]
fn bad_input_is_named_and_leaves_nothing() {
    type Break = fn(&Path);
    let cases: [(&str, Break, &str); 5] = [
        (
            "truncated",
            |d| {
                let path = d.join("observations_seq.npy");
                let bytes = std::fs::read(&path).unwrap();
                std::fs::write(&path, &bytes[..bytes.len() - 100]).unwrap();
            },
            "observations_seq.npy: ",
        ),
        (
            "shape",
            |d| {
                std::fs::write(
                    d.join("actions_seq.npy"),
                    npy(
                        "<f4",
                        &[T_MAX, EPISODES, 7],
                        &vec![0; T_MAX * EPISODES * 7 * 4],
                    ),
                )
                .unwrap();
            },
            "actions_seq.npy: shape [8, 80, 7], expected (8, 80, 9)",
        ),
        (
            "gap",
            |d| {
                let mut mask: Vec<f64> = (0..T_MAX * EPISODES)
                    .map(|i| ((i / EPISODES) < length(i % EPISODES)) as u8 as f64)
                    .collect();
                mask[2 * EPISODES + 5] = 0.0;
                std::fs::write(
                    d.join("existence_mask.npy"),
                    npy("<f8", &[T_MAX, EPISODES], &f64s(&mask)),
                )
                .unwrap();
            },
            "existence_mask.npy: episode 5",
        ),
        (
            "ids",
            |d| {
                let ids = vec![9i64; EPISODES * 4];
                let bytes: Vec<u8> = ids.iter().flat_map(|v| v.to_le_bytes()).collect();
                std::fs::write(
                    d.join("completed_task_ids.npy"),
                    npy("<i8", &[EPISODES, 4], &bytes),
                )
                .unwrap();
            },
            "completed_task_ids.npy: episode 0",
        ),
        (
            "missing",
            |d| std::fs::remove_dir_all(d).unwrap(),
            "not found",
        ),
    ];
    for (name, corrupt, expected) in cases {
        let dir = scratch(name);
        write_relay(&dir.join("relay"), true);
        corrupt(&dir.join("relay"));
        let out = dir.join("store");
        let err = import_kitchen(&dir.join("relay"), &out, IMAGE, FAST).unwrap_err();
        let text = format!("{err:#}");
        assert!(text.contains(expected), "{name}: {text}");
        assert!(!out.exists(), "{name}: a partial store was left");
        let leftovers: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert!(
            leftovers.iter().all(|n| n == "relay"),
            "{name}: {leftovers:?}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

/// `data.import`: pretraining draws only contexts that are not evaluation orderings, finetuning
/// only the split's ordering; validation splits are the rest; the stores link the import's files
/// and a second build finds them finished.
#[test]
fn runs_select_datasets_from_an_import_by_the_reference_protocol() {
    use idx::data::{materialize, relay_selections};
    use idx::envs::kitchen::subtasks::eval_contexts;
    let dir = scratch("select");
    write_relay(&dir.join("relay"), false);
    import_kitchen(&dir.join("relay"), &dir.join("store"), IMAGE, FAST).unwrap();
    let (source, index) = Store::open(&dir.join("store")).unwrap();
    let data: idx::config::DataConfig =
        serde_yaml::from_str("pretrain_episodes: 10\nfinetune_episodes: 5\nfinetune_seeds: 2")
            .unwrap();
    let evals = eval_contexts();
    let selections = relay_selections(&index, &data, 0, &evals[0], &evals, &[]).unwrap();
    let names: Vec<&str> = selections.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "pretrain",
            "pretrain-eval",
            "finetune-0",
            "finetune-0-eval",
            "finetune-1",
            "finetune-1-eval"
        ]
    );
    let contexts = |i: usize| -> Vec<Vec<f64>> {
        selections[i]
            .positions
            .iter()
            .map(|&p| index.episodes[p].context.clone())
            .collect()
    };
    assert_eq!(selections[0].positions.len(), 10);
    assert_eq!(
        selections[1].positions.len(),
        10,
        "the other 10 of the 20 m-k-b-h episodes"
    );
    assert!(contexts(0)
        .iter()
        .chain(&contexts(1))
        .all(|c| !evals.contains(c)));
    assert!(selections[0]
        .positions
        .iter()
        .all(|p| !selections[1].positions.contains(p)));
    for i in [2, 3, 4, 5] {
        assert!(contexts(i).iter().all(|c| *c == evals[0]));
    }
    assert_eq!(
        (selections[2].positions.len(), selections[3].positions.len()),
        (5, 15)
    );
    assert_ne!(
        selections[2].positions, selections[4].positions,
        "each finetuning seed draws anew"
    );

    let out = dir.join("run").join(&selections[2].name);
    let built = materialize(&source, &index, &selections[2], &out).unwrap();
    assert_eq!(built.episodes.len(), 5);
    let (store, again) = Store::open(&out).unwrap();
    for (entry, &p) in again.episodes.iter().zip(&selections[2].positions) {
        let original = source.load(&index.episodes[p]).unwrap();
        assert_eq!(store.load(entry).unwrap().frames, original.frames);
    }
    assert_eq!(
        materialize(&source, &index, &selections[2], &out).unwrap(),
        built
    );
    let err = relay_selections(
        &index,
        &serde_yaml::from_str("pretrain_episodes: 20\nfinetune_episodes: 5\nfinetune_seeds: 1")
            .unwrap(),
        0,
        &evals[0],
        &evals,
        &[],
    );
    assert!(err
        .err()
        .unwrap()
        .to_string()
        .contains("validation split needs at least one more"));
    std::fs::remove_dir_all(&dir).unwrap();
}
