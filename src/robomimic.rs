//! `idx import robomimic`: robomimic's HDF5 demonstrations into a new idx episode store, through
//! the `hdf5` crate (hdf5-metno, the maintained fork) on Debian's libhdf5.
//!
//! ```text
//! data/                     attrs: total, env_args (JSON: env_name, env_kwargs, ...)
//! data/demo_<i>/actions     (N, A)      obs/<camera>_image (N, H, W, 3) uint8
//! data/demo_<i>/states      (N, S)      the simulator state; or any obs/<key> as --state
//! mask/train, mask/valid    demo names (the file's own splits, recorded in import.json)
//! ```
//! A demo of N samples becomes N observations and the N − 1 actions between them (the last
//! sample's action leads nowhere and is dropped, as for LeRobot). Each file is one task: with
//! several `--from` files, file k's demos get context [k].

use crate::atomic_file::sha256_hex;
use crate::data::{DatasetInfo, Episode, Index, Store, FORMAT};
use anyhow::{bail, ensure, Context, Result};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Clone, Debug)]
pub struct ImportOptions {
    /// The camera: `agentview` reads `obs/agentview_image`.
    pub camera: String,
    pub image_size: usize,
    /// The States baseline's input, a dataset of each demo (`states`, `obs/robot0_eef_pos`, ...).
    pub state: String,
    /// The probes' target; absent: the state.
    pub target: Option<String>,
}

/// One file's record in `import.json`.
#[derive(Clone, Serialize)]
struct FileRecord {
    path: String,
    task: usize,
    env_name: Option<String>,
    demos: usize,
    /// Demo names per split of the file's `mask/` group.
    splits: BTreeMap<String, Vec<String>>,
}

#[derive(Serialize)]
struct Provenance<'a> {
    format: &'static str,
    camera: &'a str,
    state: &'a str,
    target: &'a str,
    files: Vec<FileRecord>,
    /// Task names by task index (the files' env names), as `idx export lerobot` reads them.
    tasks: BTreeMap<usize, String>,
}

fn open(path: &Path) -> Result<hdf5::File> {
    ensure!(path.is_file(), "{}: file not found", path.display());
    hdf5::File::open(path).with_context(|| format!("{}: not a readable HDF5 file", path.display()))
}

/// The demo names of `data/`, by their numbers (demo_2 before demo_10).
fn demo_names(data: &hdf5::Group, path: &Path) -> Result<Vec<(u64, String)>> {
    let mut demos: Vec<(u64, String)> = data
        .member_names()?
        .into_iter()
        .filter_map(|name| Some((name.strip_prefix("demo_")?.parse().ok()?, name)))
        .collect();
    demos.sort();
    ensure!(
        !demos.is_empty(),
        "{}: an empty dataset (no data/demo_<i> groups)",
        path.display()
    );
    Ok(demos)
}

/// The numeric dataset `key` as (N, width) f32 rows.
fn rows(
    demo: &hdf5::Group,
    key: &str,
    what: &str,
    path: &Path,
) -> Result<(usize, usize, Vec<f32>)> {
    let dataset = demo.dataset(key).with_context(|| {
        format!(
            "{}: {}/{key}: no dataset ({what})",
            path.display(),
            demo.name()
        )
    })?;
    let class = (dataset.dtype().and_then(|t| t.to_descriptor()))
        .with_context(|| format!("{}: {}/{key}: its type", path.display(), demo.name()))?;
    ensure!(
        matches!(
            class,
            hdf5::types::TypeDescriptor::Float(_)
                | hdf5::types::TypeDescriptor::Integer(_)
                | hdf5::types::TypeDescriptor::Unsigned(_)
        ),
        "{}: {}/{key} holds {class}, expected numbers ({what})",
        path.display(),
        demo.name()
    );
    let values = dataset.read_raw::<f32>().with_context(|| {
        format!(
            "{}: {}/{key}: reading it as float32 ({what})",
            path.display(),
            demo.name()
        )
    })?;
    let shape = dataset.shape();
    match shape.as_slice() {
        [n] => Ok((*n, 1, values)),
        [n, w] => Ok((*n, *w, values)),
        _ => bail!(
            "{}: {}/{key} has shape {shape:?}, expected (N, width) ({what})",
            path.display(),
            demo.name()
        ),
    }
}

/// One demo of file `path` as an idx episode.
fn read_demo(
    demo: &hdf5::Group,
    options: &ImportOptions,
    target: &str,
    path: &Path,
) -> Result<Episode> {
    let name = demo.name();
    let image_key = ["", "_image"]
        .iter()
        .map(|suffix| format!("obs/{}{suffix}", options.camera))
        .find(|key| demo.dataset(key).is_ok())
        .with_context(|| {
            let obs = demo
                .group("obs")
                .and_then(|g| g.member_names())
                .unwrap_or_default();
            let images: Vec<&String> = obs.iter().filter(|k| k.ends_with("_image")).collect();
            format!(
                "{}: {name}/obs has no camera `{camera}` (no obs/{camera}_image); its images are: \
                 {images:?}",
                path.display(),
                camera = options.camera
            )
        })?;
    let at = || format!("{}: {name}/{image_key}", path.display());
    let dataset = demo.dataset(&image_key).with_context(at)?;
    let dtype = dataset.dtype().with_context(at)?;
    ensure!(
        dtype.is::<u8>(),
        "{}: {name}/{image_key} holds {}, expected uint8 images",
        path.display(),
        dtype.to_descriptor().with_context(at)?
    );
    let shape = dataset.shape();
    let [n, height, width, 3] = shape[..] else {
        bail!(
            "{}: {name}/{image_key} has shape {shape:?}, expected (N, H, W, 3)",
            path.display()
        );
    };
    let frames = dataset.read_raw::<u8>().with_context(at)?;
    let (actions_n, action_dim, actions) = rows(demo, "actions", "the actions", path)?;
    let (states_n, state_dim, states) = rows(
        demo,
        &options.state,
        "the state; choose another with --state",
        path,
    )?;
    let (targets_n, target_dim, targets) = rows(
        demo,
        target,
        "the probes' target; choose another with --target",
        path,
    )?;
    for (key, count) in [
        ("actions", actions_n),
        (options.state.as_str(), states_n),
        (target, targets_n),
    ] {
        ensure!(
            count == n,
            "{}: {name}: {image_key} has {n} samples, {key} has {count} (mismatched episode lengths)",
            path.display()
        );
    }
    ensure!(
        n >= 2,
        "{}: {name} has {n} sample(s); a transition needs two",
        path.display()
    );
    let frames = crate::video_decode::square_frames(
        frames,
        (width, height),
        options.image_size,
        &format!("{}: {name}/{image_key}", path.display()),
    )?;
    let mut successes = vec![false; n];
    successes[n - 1] = true;
    Ok(Episode {
        image_size: options.image_size,
        action_dim,
        target_dim,
        state_dim,
        frames,
        actions: actions[..(n - 1) * action_dim].to_vec(),
        targets,
        states,
        successes,
    })
}

/// The file's `mask/` splits: demo names per split.
fn splits(file: &hdf5::File) -> Result<BTreeMap<String, Vec<String>>> {
    let mut out = BTreeMap::new();
    let Ok(mask) = file.group("mask") else {
        return Ok(out);
    };
    for name in mask.member_names()? {
        // h5py writes numpy's fixed-length bytes; other writers variable-length strings.
        let dataset = mask.dataset(&name)?;
        let names: Vec<String> = match dataset.read_raw::<hdf5::types::FixedAscii<256>>() {
            Ok(names) => names.iter().map(|n| n.as_str().to_string()).collect(),
            Err(_) => (dataset.read_raw::<hdf5::types::VarLenUnicode>())
                .with_context(|| format!("mask/{name}: not a list of demo names"))?
                .iter()
                .map(|n| n.as_str().to_string())
                .collect(),
        };
        out.insert(name, names);
    }
    Ok(out)
}

/// A file's demos and what import.json records of it, read before any frame is.
struct Source {
    path: PathBuf,
    file: hdf5::File,
    demos: Vec<(u64, String)>,
    record: FileRecord,
}

/// The sha256 of a file, read in pieces (robomimic files of images run to gigabytes).
fn file_sha256(path: &Path) -> Result<String> {
    use sha2::Digest;
    let mut file =
        std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let mut hasher = sha2::Sha256::new();
    std::io::copy(&mut file, &mut hasher).with_context(|| format!("reading {}", path.display()))?;
    Ok(crate::atomic_file::hex(&hasher.finalize()))
}

/// File `path` (task `task`) opened and listed.
fn source(task: usize, path: &Path) -> Result<Source> {
    let file = open(path)?;
    let data = file.group("data").with_context(|| {
        format!(
            "{}: no data/ group; not a robomimic dataset",
            path.display()
        )
    })?;
    let env_name = data
        .attr("env_args")
        .ok()
        .and_then(|a| a.read_scalar::<hdf5::types::VarLenUnicode>().ok())
        .and_then(|s| serde_json::from_str::<serde_json::Value>(s.as_str()).ok())
        .and_then(|v| v["env_name"].as_str().map(str::to_string));
    let demos = demo_names(&data, path)?;
    let splits = splits(&file).with_context(|| format!("{}: mask/", path.display()))?;
    Ok(Source {
        record: FileRecord {
            path: path.display().to_string(),
            task,
            env_name,
            demos: demos.len(),
            splits,
        },
        path: path.to_path_buf(),
        file,
        demos,
    })
}

/// Imports the robomimic files `from` (file k is task k) into a new store at `out`, one demo in
/// memory at a time.
pub fn import_robomimic(from: &[PathBuf], out: &Path, options: &ImportOptions) -> Result<Index> {
    ensure!(!from.is_empty(), "no --from file given");
    ensure!(
        !out.exists(),
        "{} already exists; choose another output directory or delete it",
        out.display()
    );
    let target = options
        .target
        .clone()
        .unwrap_or_else(|| options.state.clone());
    let mut hashed = format!(
        "{} {} {} {target}\n",
        options.camera, options.image_size, options.state
    );
    let mut sources = Vec::new();
    for (task, path) in from.iter().enumerate() {
        sources.push(source(task, path)?);
        hashed.push_str(&format!("{}:{}\n", path.display(), file_sha256(path)?));
    }
    // The widths come from the first demo; every other one must match them.
    let first_source = &sources[0];
    let first_name = format!("data/{}", first_source.demos[0].1);
    let first_demo = (first_source.file.group(&first_name))
        .with_context(|| format!("{}: {first_name}", first_source.path.display()))?;
    let first = read_demo(&first_demo, options, &target, &first_source.path)?;
    let widths = (first.action_dim, first.state_dim, first.target_dim);
    let info = DatasetInfo {
        format: FORMAT,
        env: "imported".into(),
        image_size: options.image_size,
        action_dim: widths.0,
        state_dim: widths.1,
        target_dim: widths.2,
        episodes: sources.iter().map(|s| s.demos.len()).sum(),
        plan_hash: sha256_hex(hashed.as_bytes()),
        rendered: None,
    };
    let tasks = (sources.iter())
        .map(|s| {
            let name = s.record.env_name.clone();
            (
                s.record.task,
                name.unwrap_or_else(|| format!("task {}", s.record.task)),
            )
        })
        .collect();
    let provenance = Provenance {
        format: "robomimic",
        camera: &options.camera,
        state: &options.state,
        target: &target,
        files: sources.iter().map(|s| s.record.clone()).collect(),
        tasks,
    };
    crate::data::build_in_place(out, |tmp| {
        crate::atomic_file::write_atomic(
            &tmp.join("import.json"),
            &serde_json::to_vec_pretty(&provenance)?,
        )?;
        let store = Store::create(tmp, info.clone())?;
        let bar = crate::progress::bar(info.episodes as u64, "import robomimic", "demos");
        let mut id = 0;
        for source in &sources {
            for (number, name) in &source.demos {
                let at = || format!("{}: data/{name}", source.path.display());
                let demo = source
                    .file
                    .group(&format!("data/{name}"))
                    .with_context(at)?;
                let episode = read_demo(&demo, options, &target, &source.path)?;
                let got = (episode.action_dim, episode.state_dim, episode.target_dim);
                ensure!(
                    got == widths,
                    "{}: action, state and target widths {got:?}, the first demo's {widths:?}; \
                     every demo of every file must have the same",
                    at()
                );
                let context = [source.record.task as f64];
                store.write(id, id as u64, &context, *number, &episode)?;
                id += 1;
                bar.inc(1);
            }
        }
        bar.finish_and_clear();
        store.finish()
    })
}
