//! The field's datasets in and out. LeRobotDatasets and robomimic files written the way their own
//! tools write them (pyarrow tables and ffmpeg video, h5py; tests/python/write_datasets.py) import,
//! pretrain, finetune and evaluate offline end to end; an idx store exported as a LeRobotDataset and
//! imported again comes back exactly (frames within the codec's loss); bad datasets are refused
//! with errors that name the file and the key.

mod common;

use common::{idx, root, succeeded};
use idx::data::{Episode, Store};
use std::path::{Path, PathBuf};

const CAMERA: &str = "observation.images.top";

fn python() -> PathBuf {
    root().join(".venv/bin/python")
}

/// tests/python/write_datasets.py lerobot `out` with `args`.
fn write_lerobot(out: &Path, args: &[&str]) {
    succeeded(
        std::process::Command::new(python())
            .arg(root().join("tests/python/write_datasets.py"))
            .arg("lerobot")
            .arg(out)
            .args(args),
    );
}

fn import(from: &Path, out: &Path, more: &[&str]) -> std::process::Output {
    let mut args = vec!["import", "lerobot", "--from", from.to_str().unwrap()];
    args.extend(["--out", out.to_str().unwrap(), "--image-size", "48"]);
    if !more.contains(&"--camera") {
        args.extend(["--camera", CAMERA]);
    }
    args.extend(more);
    idx(&args).output().unwrap()
}

/// An import that succeeded and printed `summary`.
fn assert_imported(output: &std::process::Output, summary: &str) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    let text = String::from_utf8_lossy(&output.stdout);
    assert!(text.contains(summary), "{text}");
}

fn episodes(dir: &Path) -> Vec<Episode> {
    let (store, index) = Store::open(dir).unwrap();
    store.load_all(&index.episodes).unwrap()
}

/// `idx run configs/smoke_imported.yaml` on `store`, ID alone, finetuning ID and States.
fn run_imported(store: &Path, run: &Path) {
    let store_arg = format!("data.import={}", store.display());
    succeeded(&mut idx(&[
        "run",
        "configs/smoke_imported.yaml",
        "--out",
        run.to_str().unwrap(),
        "--set",
        &store_arg,
        "--set",
        "pretrain.objectives=[id]",
        "--set",
        "finetune.representations=[id, states]",
    ]));
}

/// ID's policy beats predicting the finetuning set's mean action on the validation split.
fn assert_id_learns(run: &Path) {
    let (id, baseline) = (summary_mse(run, "id"), mean_predictor_mse(run));
    eprintln!("validation action MSE: ID {id:.4}, the mean action {baseline:.4}");
    assert!(
        id < 0.6 * baseline,
        "ID's policy (MSE {id}) should beat predicting the mean action ({baseline})"
    );
}

fn summary_mse(run: &Path, representation: &str) -> f64 {
    let text = std::fs::read_to_string(run.join("summary.json")).unwrap();
    let summary: Vec<serde_json::Value> = serde_json::from_str(&text).unwrap();
    let row = summary
        .iter()
        .find(|r| r["representation"] == representation)
        .unwrap();
    row["action_mse_mean"].as_f64().unwrap()
}

/// The MSE of always predicting the finetuning set's mean action, on the validation split.
fn mean_predictor_mse(run: &Path) -> f64 {
    let train = episodes(&run.join("data/finetune-0"));
    let val = episodes(&run.join("data/finetune-0-eval"));
    let dim = train[0].action_dim;
    let mut mean = vec![0.0f64; dim];
    let rows: Vec<&[f32]> = train.iter().flat_map(|e| e.actions.chunks(dim)).collect();
    for row in &rows {
        for (m, &a) in mean.iter_mut().zip(*row) {
            *m += a as f64 / rows.len() as f64;
        }
    }
    let val_rows: Vec<&[f32]> = val.iter().flat_map(|e| e.actions.chunks(dim)).collect();
    let squares: f64 = (val_rows.iter())
        .flat_map(|row| row.iter().zip(&mean).map(|(&a, m)| (a as f64 - m).powi(2)))
        .sum();
    squares / (val_rows.len() * dim) as f64
}

#[test]
fn a_lerobot_dataset_imports_pretrains_finetunes_and_evaluates_offline() {
    let tmp = tempfile::tempdir().unwrap();
    let (v3, v2) = (tmp.path().join("v3"), tmp.path().join("v2"));
    write_lerobot(&v3, &[]);
    write_lerobot(&v2, &["--version", "v2.1"]);
    let store = tmp.path().join("store");
    let output = import(&v3, &store, &[]);
    assert_imported(&output, "imported 15 episodes (345 transitions, 3 tasks)");

    // v2.1 (one file per episode, JSON-lines metadata) reads to the same rows.
    let store_v2 = tmp.path().join("store-v2");
    succeeded(&mut idx(&[
        "import",
        "lerobot",
        "--from",
        v2.to_str().unwrap(),
        "--camera",
        CAMERA,
        "--out",
        store_v2.to_str().unwrap(),
        "--image-size",
        "48",
    ]));
    let (a, b) = (episodes(&store), episodes(&store_v2));
    assert_eq!(a.len(), 15);
    for (a, b) in a.iter().zip(&b) {
        assert_eq!(
            (a.len(), &a.actions, &a.states),
            (b.len(), &b.actions, &b.states)
        );
        // L = 24 frames: 24 observations, 23 actions.
        assert_eq!((a.len(), a.frames.len()), (23, 24 * 48 * 48 * 3));
    }
    let provenance = std::fs::read_to_string(store.join("import.json")).unwrap();
    assert!(provenance.contains("\"reach left\""), "{provenance}");

    let run = tmp.path().join("run");
    run_imported(&store, &run);
    // Task 0 finetunes (2 of its 5 episodes per seed; the other 3 validate); tasks 1 and 2 pretrain.
    let val = episodes(&run.join("data/finetune-0-eval"));
    assert_eq!(val.len(), 3);
    let context = |dir: &str| {
        let (_, index) = Store::open(&run.join("data").join(dir)).unwrap();
        index
            .episodes
            .iter()
            .map(|e| e.context[0] as u32)
            .collect::<Vec<_>>()
    };
    assert!(context("finetune-0").iter().all(|&t| t == 0));
    assert!(context("pretrain").iter().all(|&t| t != 0));
    assert_id_learns(&run);
    let eval = std::fs::read_to_string(run.join("finetune/id/seed-0/eval.json")).unwrap();
    assert!(eval.contains("\"transitions\": 69"), "{eval}");
}

/// Mean PSNR (dB) of `b`'s frames against `a`'s; infinite where they are equal.
fn psnr(a: &[Episode], b: &[Episode]) -> f64 {
    let (mut squares, mut count) = (0.0f64, 0usize);
    for (a, b) in a.iter().zip(b) {
        assert_eq!(a.frames.len(), b.frames.len());
        for (&x, &y) in a.frames.iter().zip(&b.frames) {
            squares += (x as f64 - y as f64).powi(2);
        }
        count += a.frames.len();
    }
    10.0 * (255.0f64.powi(2) / (squares / count as f64)).log10()
}

#[test]
fn an_exported_store_imports_back_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    succeeded(&mut idx(&[
        "generate",
        "configs/smoke.yaml",
        "--out",
        data.to_str().unwrap(),
        "--set",
        "data.finetune_seeds=1",
    ]));
    let generated = episodes(&data.join("pretrain"));
    for (codec, floor) in [
        ("h264-lossless", f64::INFINITY),
        ("h264", 35.0),
        ("av1", 28.0),
    ] {
        let exported = tmp.path().join(format!("lerobot-{codec}"));
        succeeded(&mut idx(&[
            "export",
            "lerobot",
            data.join("pretrain").to_str().unwrap(),
            "--out",
            exported.to_str().unwrap(),
            "--codec",
            codec,
        ]));
        // Field by field against LeRobot's schema, read with pyarrow and pandas.
        succeeded(
            std::process::Command::new(python())
                .arg(root().join("tests/python/check_lerobot.py"))
                .arg(&exported),
        );
        let back = tmp.path().join(format!("back-{codec}"));
        let output = import(&exported, &back, &["--camera", "observation.image"]);
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        let imported = episodes(&back);
        assert_eq!(imported.len(), generated.len());
        for (a, b) in generated.iter().zip(&imported) {
            assert_eq!(a.actions, b.actions, "{codec}: actions");
            assert_eq!(a.states, b.states, "{codec}: states");
            assert_eq!(a.targets, b.targets, "{codec}: targets");
            assert_eq!(a.successes, b.successes, "{codec}: successes");
        }
        let psnr = psnr(&generated, &imported);
        eprintln!("{codec}: frames back at {psnr:.1} dB PSNR");
        assert!(
            psnr >= floor,
            "{codec}: {psnr} dB, expected at least {floor}"
        );
    }
}

/// Runs `import` on a copy of a good dataset broken by `mutate`, expecting an error with `needles`.
fn refused(good: &Path, name: &str, mutate: &dyn Fn(&Path), more: &[&str], needles: &[&str]) {
    let broken = good.with_file_name(name);
    copy_dir(good, &broken);
    mutate(&broken);
    let out = broken.with_extension("store");
    let output = import(&broken, &out, more);
    let text = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "{name}: imported");
    for needle in needles {
        assert!(text.contains(needle), "{name}: {needle:?} not in\n{text}");
    }
    assert!(
        !out.exists(),
        "{name}: a failed import left {}",
        out.display()
    );
    let hidden = out.with_file_name(format!(
        ".{}.importing",
        out.file_name().unwrap().to_string_lossy()
    ));
    assert!(
        !hidden.exists(),
        "{name}: a failed import left its temporary directory"
    );
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let path = entry.unwrap().path();
        let target = to.join(path.file_name().unwrap());
        if path.is_dir() {
            copy_dir(&path, &target);
        } else {
            std::fs::copy(&path, &target).unwrap();
        }
    }
}

/// Rewrites a parquet file through pyarrow with a Python expression on its table `t` (`pa`, `pc`
/// in scope).
fn rewrite_parquet(path: &Path, expression: &str) {
    let script = format!(
        "import pyarrow as pa, pyarrow.compute as pc, pyarrow.parquet as pq, sys\n\
         t = pq.read_table(sys.argv[1])\nt = {expression}\npq.write_table(t, sys.argv[1])\n"
    );
    succeeded(
        std::process::Command::new(python())
            .args(["-c", &script])
            .arg(path),
    );
}

#[test]
fn bad_lerobot_datasets_are_refused_with_the_file_and_key() {
    let tmp = tempfile::tempdir().unwrap();
    let good = tmp.path().join("good");
    write_lerobot(&good, &[]);
    let video = format!("videos/{CAMERA}/chunk-000/file-000.mp4");
    let data = "data/chunk-000/file-000.parquet";
    let episodes = "meta/episodes/chunk-000/file-000.parquet";
    let nothing = |_: &Path| {};
    refused(
        &good,
        "no-camera",
        &nothing,
        &["--camera", "observation.images.wrist"],
        &[
            "meta/info.json",
            "no feature `observation.images.wrist`",
            CAMERA,
        ],
    );
    refused(
        &good,
        "lengths",
        &|d| {
            rewrite_parquet(&d.join(episodes),
        "t.set_column(t.schema.get_field_index('length'), 'length', pc.add(t['length'], 1))")
        },
        &[],
        &[
            data,
            "episode 0 has 24 rows",
            "length is 25",
            "mismatched episode lengths",
        ],
    );
    let corrupt = video.clone();
    refused(
        &good,
        "corrupt-mp4",
        &move |d| {
            let path = d.join(&corrupt);
            let mut bytes = std::fs::read(&path).unwrap();
            bytes.truncate(bytes.len() / 3);
            bytes[..64].fill(0);
            std::fs::write(&path, bytes).unwrap();
        },
        &[],
        &[&video, "not a readable video"],
    );
    refused(
        &good,
        "codec",
        &|d| {
            std::fs::remove_dir_all(d).unwrap();
            write_lerobot(d, &["--codec", "mjpeg"]);
        },
        &[],
        &[&video, "unsupported video codec mjpeg"],
    );
    refused(
        &good,
        "truncated-parquet",
        &|d| {
            let path = d.join(data);
            let bytes = std::fs::read(&path).unwrap();
            std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        },
        &[],
        &[data, "not a readable parquet file"],
    );
    refused(
        &good,
        "dtype",
        &|d| {
            rewrite_parquet(&d.join(data),
        "t.set_column(t.schema.get_field_index('action'), 'action', pa.array([str(v) for v in t['action'].to_pylist()]))")
        },
        &[],
        &[
            data,
            "column `action` is Utf8",
            "expected a list of 2 floats",
        ],
    );
    refused(
        &good,
        "empty",
        &|d| {
            std::fs::remove_dir_all(d.join("data")).unwrap();
            std::fs::create_dir_all(d.join("data")).unwrap();
        },
        &[],
        &["an empty dataset"],
    );
    refused(
        &good,
        "state-key",
        &nothing,
        &["--state", "observation.joints"],
        &[
            "meta/info.json",
            "no feature `observation.joints`",
            "--state",
        ],
    );
    refused(
        &good,
        "version",
        &|d| {
            let path = d.join("meta/info.json");
            let text = std::fs::read_to_string(&path)
                .unwrap()
                .replace("\"v3.0\"", "\"v1.6\"");
            std::fs::write(path, text).unwrap();
        },
        &[],
        &["codebase_version v1.6", "v3.0 and v2.1"],
    );
    refused(
        &good,
        "fps",
        &|d| {
            let path = d.join("meta/info.json");
            let text = std::fs::read_to_string(&path).unwrap();
            std::fs::write(path, text.replace("\"fps\": 10,", "\"fps\": 30,")).unwrap();
        },
        &[],
        &[&video, "10 frames per second, but meta/info.json says 30"],
    );
}

/// tests/python/write_datasets.py robomimic: one file per task, `tasks` of them, in `dir`.
fn write_robomimic(dir: &Path, tasks: usize) -> Vec<PathBuf> {
    (0..tasks)
        .map(|task| {
            let path = dir.join(format!("task{task}.hdf5"));
            succeeded(
                std::process::Command::new(python())
                    .arg(root().join("tests/python/write_datasets.py"))
                    .args([
                        "robomimic",
                        path.to_str().unwrap(),
                        "--task",
                        &task.to_string(),
                    ]),
            );
            path
        })
        .collect()
}

fn import_robomimic(files: &[PathBuf], out: &Path, more: &[&str]) -> std::process::Output {
    let mut args = vec!["import", "robomimic"];
    for file in files {
        args.extend(["--from", file.to_str().unwrap()]);
    }
    args.extend(["--out", out.to_str().unwrap(), "--image-size", "48"]);
    if !more.contains(&"--camera") {
        args.extend(["--camera", "agentview"]);
    }
    args.extend(["--state", "obs/robot0_eef_pos"]);
    args.extend(more);
    idx(&args).output().unwrap()
}

#[test]
fn robomimic_files_import_pretrain_finetune_and_evaluate_on_their_validation_mask() {
    let tmp = tempfile::tempdir().unwrap();
    let files = write_robomimic(tmp.path(), 3);
    let store = tmp.path().join("store");
    let output = import_robomimic(&files, &store, &[]);
    assert_imported(&output, "imported 15 episodes (345 transitions, 3 tasks)");
    let provenance = std::fs::read_to_string(store.join("import.json")).unwrap();
    assert!(provenance.contains("\"reach right\""), "{provenance}");

    // The same demonstrations as the LeRobot writer's (frames apart: raw here, video there).
    let lerobot = tmp.path().join("lerobot");
    write_lerobot(&lerobot, &[]);
    let from_lerobot = tmp.path().join("from-lerobot");
    assert!(import(&lerobot, &from_lerobot, &[]).status.success());
    let twins = episodes(&from_lerobot);
    for episode in &episodes(&store) {
        let twin = twins
            .iter()
            .find(|e| e.states == episode.states)
            .expect("the same demo");
        assert_eq!(twin.actions, episode.actions);
    }

    let run = tmp.path().join("run");
    run_imported(&store, &run);
    // Task 0's file sets demo_3 and demo_4 aside (mask/valid): they validate every finetuning
    // set, which draws from its other three.
    for seed in 0..2 {
        let (_, index) = Store::open(&run.join(format!("data/finetune-{seed}-eval"))).unwrap();
        let demos: Vec<u64> = index.episodes.iter().map(|e| e.seed).collect();
        assert_eq!(demos, [3, 4]);
        let (_, index) = Store::open(&run.join(format!("data/finetune-{seed}"))).unwrap();
        assert!(index
            .episodes
            .iter()
            .all(|e| e.seed < 3 && e.context == [0.0]));
    }
    assert_id_learns(&run);
}

/// A Python statement run with h5py on `path` (bound to `f`, opened for appending).
fn edit_hdf5(path: &Path, code: &str) {
    let script = format!(
        "import h5py, numpy as np, sys\nwith h5py.File(sys.argv[1], 'a') as f:\n    {code}\n"
    );
    succeeded(
        std::process::Command::new(python())
            .args(["-c", &script])
            .arg(path),
    );
}

/// A broken input: its name, how a good file is broken, the import's extra arguments, and what
/// the error must say.
type Case<'a> = (&'a str, &'a dyn Fn(&Path), &'a [&'a str], &'a [&'a str]);

#[test]
fn bad_robomimic_files_are_refused_with_the_file_and_key() {
    let tmp = tempfile::tempdir().unwrap();
    let good = write_robomimic(tmp.path(), 1).remove(0);
    let image = "data/demo_0/obs/agentview_image";
    let retype =
        format!("i = f['{image}'][:]; del f['{image}']; f['{image}'] = i.astype(np.float32)");
    let lengthen = "a = f['data/demo_0/actions'][:]; del f['data/demo_0/actions']; \
                    f['data/demo_0/actions'] = np.concatenate([a, a[:1]])";
    let cases: [Case; 6] = [
        (
            "no-data",
            &|p| edit_hdf5(p, "f.move('data', 'demos')"),
            &[],
            &["no data/ group"],
        ),
        (
            "not-hdf5",
            &|p| std::fs::write(p, "not hdf5").unwrap(),
            &[],
            &["not a readable HDF5 file"],
        ),
        (
            "camera",
            &|_| {},
            &["--camera", "wrist"],
            &["demo_0/obs has no camera `wrist`", "agentview_image"],
        ),
        (
            "lengths",
            &|p| edit_hdf5(p, lengthen),
            &[],
            &["demo_0", "actions has 25", "mismatched episode lengths"],
        ),
        (
            "dtype",
            &|p| edit_hdf5(p, &retype),
            &[],
            &["demo_0/obs/agentview_image holds", "expected uint8 images"],
        ),
        (
            "empty",
            &|p| edit_hdf5(p, "[f['data'].pop(k) for k in list(f['data'])]"),
            &[],
            &["an empty dataset"],
        ),
    ];
    for (name, mutate, more, needles) in cases {
        let broken = tmp.path().join(format!("{name}.hdf5"));
        std::fs::copy(&good, &broken).unwrap();
        mutate(&broken);
        let out = tmp.path().join(format!("{name}-store"));
        let output = import_robomimic(std::slice::from_ref(&broken), &out, more);
        let text = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "{name}: imported");
        assert!(
            text.contains(broken.to_str().unwrap()),
            "{name}: no file name in\n{text}"
        );
        for needle in needles {
            assert!(text.contains(needle), "{name}: {needle:?} not in\n{text}");
        }
        assert!(
            !out.exists(),
            "{name}: a failed import left {}",
            out.display()
        );
    }
}
