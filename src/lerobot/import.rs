//! `idx import lerobot`: a LeRobotDataset (v3.0 or v2.1) into a new idx episode store.
//!
//! An episode of L frames becomes L observations and the L − 1 actions between them (idx's
//! o_0..o_T with a_0..a_{T-1}; the last frame's action leads nowhere and is dropped). Its context
//! is its first frame's task index. Frames are center-cropped to a square and scaled to the
//! store's size. The store is built in a temporary directory and renamed into place at the end, so
//! bad input leaves no dataset.

use super::{fill, table, Info, Version};
use crate::atomic_file::sha256_hex;
use crate::data::{DatasetInfo, Episode, Index, Store, FORMAT};
use anyhow::{bail, ensure, Context, Result};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What to import, and how.
#[derive(Clone, Debug)]
pub struct ImportOptions {
    /// The video feature whose frames become the observations' pixels.
    pub camera: String,
    pub image_size: usize,
    pub action: String,
    /// The States baseline's input.
    pub state: String,
    /// The probes' target; absent: `observation.environment_state` where the dataset has it,
    /// else the state.
    pub target: Option<String>,
}

/// Where the dataset came from, kept beside the store as `import.json` (and read back by
/// `idx export lerobot` for the task names).
#[derive(Serialize)]
struct Provenance<'a> {
    format: &'static str,
    codebase_version: &'a str,
    source: String,
    camera: &'a str,
    action: &'a str,
    state: &'a str,
    target: &'a str,
    fps: f64,
    /// Task strings by task index, where the dataset names them.
    tasks: BTreeMap<i64, String>,
}

/// One episode as the metadata places it: its rows, and its frames in a video file.
struct Span {
    episode: i64,
    length: usize,
    video: PathBuf,
    /// The episode's first frame, counted from the start of `video`.
    first_frame: usize,
}

/// One episode's rows from the data files, in frame order once sorted.
#[derive(Default)]
struct Rows {
    frames: Vec<i64>,
    tasks: Vec<i64>,
    actions: Vec<f32>,
    states: Vec<f32>,
    targets: Vec<f32>,
    /// `next.success`, where the dataset records it.
    next_success: Option<Vec<bool>>,
    file: PathBuf,
}

/// Imports the LeRobotDataset in `from` into a new store at `out` (which must not exist).
pub fn import_lerobot(from: &Path, out: &Path, options: &ImportOptions) -> Result<Index> {
    ensure!(
        !out.exists(),
        "{} already exists; choose another output directory or delete it",
        out.display()
    );
    let info_path = from.join("meta/info.json");
    let info = Info::read(from)?;
    let version = info.version(&info_path)?;
    if info
        .features
        .get(&options.camera)
        .is_some_and(|f| f.dtype == "image")
    {
        bail!(
            "{}: camera `{}` is stored as images inside the parquet files; idx imports video \
             cameras (dtype video)",
            info_path.display(),
            options.camera
        );
    }
    info.feature(
        &options.camera,
        &["video"],
        "the camera to import",
        &info_path,
    )?;
    let vector = |key: &str, what: &str| -> Result<usize> {
        let feature = info.feature(key, &["float32", "float64"], what, &info_path)?;
        match feature.shape.as_slice() {
            [n] if *n > 0 => Ok(*n),
            shape => bail!(
                "{}: feature `{key}` has shape {shape:?}, expected one dimension ({what})",
                info_path.display()
            ),
        }
    };
    let action_dim = vector(&options.action, "the actions")?;
    let state_dim = vector(&options.state, "the state; choose another with --state")?;
    let target = match &options.target {
        Some(key) => key.clone(),
        None if info.features.contains_key("observation.environment_state") => {
            "observation.environment_state".into()
        }
        None => options.state.clone(),
    };
    let target_dim = vector(&target, "the probes' target; choose another with --target")?;

    let spans = episode_spans(from, &info, version, &options.camera)?;
    ensure!(
        !spans.is_empty(),
        "{}: an empty dataset (no episodes)",
        from.display()
    );
    let keys = [options.action.as_str(), &options.state, &target];
    let mut rows = read_rows(from, &keys, [action_dim, state_dim, target_dim])?;
    for span in &spans {
        let found = rows.get_mut(&span.episode).with_context(|| {
            format!(
                "{}: episode {} is in the episodes metadata but has no rows in data/",
                from.display(),
                span.episode
            )
        })?;
        check_rows(found, span)?;
    }
    if let Some(extra) = rows
        .keys()
        .find(|e| !spans.iter().any(|s| s.episode == **e))
    {
        bail!(
            "{}: data/ holds rows of episode {extra}, which the episodes metadata does not list",
            from.display()
        );
    }

    let provenance = Provenance {
        format: "lerobot",
        codebase_version: &info.codebase_version,
        source: from.display().to_string(),
        camera: &options.camera,
        action: &options.action,
        state: &options.state,
        target: &target,
        fps: info.fps,
        tasks: read_tasks(from, version)?,
    };
    // What the store's frames and rows come from: the options, every table and metadata file's
    // bytes, and each video's name and size (their bytes are most of a dataset).
    let mut hashed = format!(
        "{} {} {} {} {}\n",
        options.camera, options.image_size, options.action, options.state, provenance.target
    );
    let mut files = vec![info_path.clone()];
    files.extend(parquet_files(&from.join("data"))?);
    match version {
        Version::V3 => files.extend(parquet_files(&from.join("meta/episodes"))?),
        Version::V2 => files.push(from.join("meta/episodes.jsonl")),
    }
    for file in files {
        let bytes = std::fs::read(&file).with_context(|| format!("reading {}", file.display()))?;
        let name = file.strip_prefix(from).unwrap_or(&file);
        hashed.push_str(&format!("{}:{}\n", name.display(), sha256_hex(&bytes)));
    }
    let mut videos: Vec<&Path> = spans.iter().map(|s| s.video.as_path()).collect();
    videos.dedup();
    for video in videos {
        let size = std::fs::metadata(video).map_or(0, |m| m.len());
        let name = video.strip_prefix(from).unwrap_or(video);
        hashed.push_str(&format!("{}:{size} bytes\n", name.display()));
    }
    let store_info = DatasetInfo {
        format: FORMAT,
        env: "imported".into(),
        image_size: options.image_size,
        action_dim,
        state_dim,
        target_dim,
        episodes: spans.len(),
        plan_hash: sha256_hex(hashed.as_bytes()),
        rendered: None,
    };
    crate::data::build_in_place(out, |tmp| {
        crate::atomic_file::write_atomic(
            &tmp.join("import.json"),
            &serde_json::to_vec_pretty(&provenance)?,
        )?;
        write_store(tmp, store_info, &spans, &rows, info.fps)
    })
}

/// Every episode's span, in episode order: v3.0's episodes parquet, or v2.1's episodes.jsonl and
/// one video per episode.
fn episode_spans(from: &Path, info: &Info, version: Version, camera: &str) -> Result<Vec<Span>> {
    let template = info.video_path.clone().with_context(|| {
        format!(
            "{}: no video_path, though `{camera}` is a video",
            from.join("meta/info.json").display()
        )
    })?;
    let mut spans = Vec::new();
    match version {
        Version::V3 => {
            let files = parquet_files(&from.join("meta/episodes"))?;
            for path in files {
                for batch in table::read(&path)? {
                    let episodes = table::integers(&batch, "episode_index", &path)?;
                    let lengths = table::integers(&batch, "length", &path)?;
                    let prefix = format!("videos/{camera}/");
                    let chunks = table::integers(&batch, &format!("{prefix}chunk_index"), &path)?;
                    let files = table::integers(&batch, &format!("{prefix}file_index"), &path)?;
                    let starts = table::floats(&batch, &format!("{prefix}from_timestamp"), &path)?;
                    for i in 0..episodes.len() {
                        let video = fill(
                            &template,
                            &[
                                ("video_key", camera.to_string()),
                                ("chunk_index", chunks[i].to_string()),
                                ("file_index", files[i].to_string()),
                            ],
                        )?;
                        spans.push(Span {
                            episode: episodes[i],
                            length: usize::try_from(lengths[i]).unwrap_or(0),
                            video: from.join(video),
                            // Frame numbers at the dataset's rate, which `write_store` checks
                            // is the file's.
                            first_frame: (starts[i] * info.fps).round().max(0.0) as usize,
                        });
                    }
                }
            }
        }
        Version::V2 => {
            let path = from.join("meta/episodes.jsonl");
            let text = std::fs::read_to_string(&path)
                .with_context(|| format!("reading {}", path.display()))?;
            for (line, item) in text
                .lines()
                .enumerate()
                .filter(|(_, l)| !l.trim().is_empty())
            {
                let value: serde_json::Value = serde_json::from_str(item)
                    .with_context(|| format!("{}:{}: not JSON", path.display(), line + 1))?;
                let field = |key: &str| {
                    value.get(key).and_then(|v| v.as_i64()).with_context(|| {
                        format!("{}:{}: no integer `{key}`", path.display(), line + 1)
                    })
                };
                let episode = field("episode_index")?;
                let video = fill(
                    &template,
                    &[
                        ("video_key", camera.to_string()),
                        (
                            "episode_chunk",
                            (episode / info.chunks_size.max(1) as i64).to_string(),
                        ),
                        ("episode_index", episode.to_string()),
                    ],
                )?;
                spans.push(Span {
                    episode,
                    length: usize::try_from(field("length")?).unwrap_or(0),
                    video: from.join(video),
                    first_frame: 0,
                });
            }
        }
    }
    spans.sort_by_key(|s| s.episode);
    if let Some(pair) = spans.windows(2).find(|w| w[0].episode == w[1].episode) {
        bail!(
            "{}: episode {} is listed twice in the episodes metadata",
            from.display(),
            pair[0].episode
        );
    }
    if info.total_episodes != 0 && info.total_episodes != spans.len() {
        bail!(
            "{}: info.json says {} episodes, the episodes metadata lists {}",
            from.display(),
            info.total_episodes,
            spans.len()
        );
    }
    Ok(spans)
}

/// Every `.parquet` file under `dir`, sorted by path (LeRobot's own order).
fn parquet_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(dir) = pending.pop() {
        let entries =
            std::fs::read_dir(&dir).with_context(|| format!("reading {}", dir.display()))?;
        for entry in entries {
            let path = entry?.path();
            if path.is_dir() {
                pending.push(path);
            } else if path.extension().is_some_and(|e| e == "parquet") {
                out.push(path);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Every frame row of the data files, grouped by episode.
fn read_rows(from: &Path, keys: &[&str; 3], widths: [usize; 3]) -> Result<BTreeMap<i64, Rows>> {
    let files = parquet_files(&from.join("data"))?;
    ensure!(
        !files.is_empty(),
        "{}: an empty dataset (no parquet files under data/)",
        from.display()
    );
    let mut episodes: BTreeMap<i64, Rows> = BTreeMap::new();
    for path in files {
        for batch in table::read(&path)? {
            let index = table::integers(&batch, "episode_index", &path)?;
            let frames = table::integers(&batch, "frame_index", &path)?;
            let tasks = table::integers(&batch, "task_index", &path)?;
            let [actions, states, targets] =
                [0, 1, 2].map(|i| table::vectors(&batch, keys[i], widths[i], &path));
            let (actions, states, targets) = (actions?, states?, targets?);
            let success = match batch.column_by_name("next.success") {
                Some(_) => Some(table::booleans(&batch, "next.success", &path)?),
                None => None,
            };
            for row in 0..index.len() {
                let rows = episodes.entry(index[row]).or_insert_with(|| Rows {
                    file: path.clone(),
                    ..Rows::default()
                });
                rows.frames.push(frames[row]);
                rows.tasks.push(tasks[row]);
                let slice = |v: &[f32], w: usize| v[row * w..(row + 1) * w].to_vec();
                rows.actions.extend(slice(&actions, widths[0]));
                rows.states.extend(slice(&states, widths[1]));
                rows.targets.extend(slice(&targets, widths[2]));
                if let Some(success) = &success {
                    rows.next_success.get_or_insert_default().push(success[row]);
                }
            }
        }
    }
    Ok(episodes)
}

/// An episode's rows sorted by frame index, which must run 0..L − 1 for the metadata's L.
fn check_rows(rows: &mut Rows, span: &Span) -> Result<()> {
    let file = rows.file.display().to_string();
    ensure!(
        rows.frames.len() == span.length,
        "{file}: episode {} has {} rows, but the episodes metadata says its length is {} \
         (mismatched episode lengths)",
        span.episode,
        rows.frames.len(),
        span.length
    );
    ensure!(
        span.length >= 2,
        "{file}: episode {} has {} frame(s); a transition needs two",
        span.episode,
        span.length
    );
    let mut order: Vec<usize> = (0..rows.frames.len()).collect();
    order.sort_by_key(|&i| rows.frames[i]);
    if let Some(bad) = order
        .iter()
        .enumerate()
        .find(|(k, &i)| rows.frames[i] != *k as i64)
    {
        bail!(
            "{file}: episode {}'s frame indices do not run 0..{}: frame {} is missing or repeated",
            span.episode,
            span.length - 1,
            bad.0
        );
    }
    let permute = |v: &[f32], width: usize| -> Vec<f32> {
        order
            .iter()
            .flat_map(|&i| v[i * width..(i + 1) * width].iter().copied())
            .collect()
    };
    let width = |v: &[f32]| v.len() / span.length;
    rows.actions = permute(&rows.actions, width(&rows.actions));
    rows.states = permute(&rows.states, width(&rows.states));
    rows.targets = permute(&rows.targets, width(&rows.targets));
    rows.tasks = order.iter().map(|&i| rows.tasks[i]).collect();
    if let Some(success) = &rows.next_success {
        ensure!(
            success.len() == span.length,
            "{file}: episode {}: `next.success` is missing in some of its files",
            span.episode
        );
        rows.next_success = Some(order.iter().map(|&i| success[i]).collect());
    }
    Ok(())
}

/// Task strings by index: v3.0's tasks.parquet (the task string is its pandas index, kept as a
/// column) or v2.1's tasks.jsonl; none where the file is absent.
fn read_tasks(from: &Path, version: Version) -> Result<BTreeMap<i64, String>> {
    let mut tasks = BTreeMap::new();
    match version {
        Version::V3 => {
            let path = from.join("meta/tasks.parquet");
            if !path.exists() {
                return Ok(tasks);
            }
            for batch in table::read(&path)? {
                let indices = table::integers(&batch, "task_index", &path)?;
                let column = ["task", "__index_level_0__"]
                    .into_iter()
                    .find(|n| batch.column_by_name(n).is_some());
                if let Some(column) = column {
                    let names = table::strings(&batch, column, &path)?;
                    tasks.extend(indices.into_iter().zip(names));
                }
            }
        }
        Version::V2 => {
            let path = from.join("meta/tasks.jsonl");
            let Ok(text) = std::fs::read_to_string(&path) else {
                return Ok(tasks);
            };
            for line in text.lines().filter(|l| !l.trim().is_empty()) {
                let value: serde_json::Value = serde_json::from_str(line)
                    .with_context(|| format!("{}: not JSON lines", path.display()))?;
                if let (Some(i), Some(t)) = (value["task_index"].as_i64(), value["task"].as_str()) {
                    tasks.insert(i, t.to_string());
                }
            }
        }
    }
    Ok(tasks)
}

/// The idx episode of `rows` and its frames.
fn to_episode(rows: &Rows, frames: Vec<u8>, image_size: usize) -> Episode {
    let length = rows.frames.len();
    let action_dim = rows.actions.len() / length;
    // `next.success` of row t is the success of observation t + 1; without it, a demonstration
    // counts as successful at its last frame.
    let mut successes = vec![false; length];
    match &rows.next_success {
        Some(next) => {
            successes[1..].copy_from_slice(&next[..length - 1]);
            successes[length - 1] |= next[length - 1];
        }
        None => successes[length - 1] = true,
    }
    Episode {
        image_size,
        action_dim,
        target_dim: rows.targets.len() / length,
        state_dim: rows.states.len() / length,
        frames,
        actions: rows.actions[..(length - 1) * action_dim].to_vec(),
        targets: rows.targets.clone(),
        states: rows.states.clone(),
        successes,
    }
}

/// Decodes each video file once, handing every episode its frames, and writes the episodes.
fn write_store(
    dir: &Path,
    info: DatasetInfo,
    spans: &[Span],
    rows: &BTreeMap<i64, Rows>,
    fps: f64,
) -> Result<Index> {
    let image_size = info.image_size;
    let store = Store::create(dir, info)?;
    let mut by_video: BTreeMap<&Path, Vec<usize>> = BTreeMap::new();
    for (id, span) in spans.iter().enumerate() {
        by_video.entry(&span.video).or_default().push(id);
    }
    let frame_bytes = image_size * image_size * 3;
    let bar = crate::progress::bar(spans.len() as u64, "import lerobot", "episodes");
    for (video, mut ids) in by_video {
        let stream = crate::video_decode::probe(video)?;
        // Episodes are placed by frame numbers at the dataset's rate, which must be the file's.
        ensure!(
            (stream.fps - fps).abs() <= 1e-3 * fps,
            "{}: {} frames per second, but meta/info.json says {fps}; its episodes' timestamps \
             would not match its frames",
            video.display(),
            stream.fps
        );
        ids.sort_by_key(|&id| spans[id].first_frame);
        if let Some(pair) = ids.windows(2).find(|w| {
            let (a, b) = (&spans[w[0]], &spans[w[1]]);
            a.first_frame + a.length > b.first_frame
        }) {
            bail!(
                "{}: episodes {} and {} overlap in it (frames from {} and {})",
                video.display(),
                spans[pair[0]].episode,
                spans[pair[1]].episode,
                spans[pair[0]].first_frame,
                spans[pair[1]].first_frame
            );
        }
        let mut frames: Vec<Vec<u8>> = vec![Vec::new(); ids.len()];
        let mut done = 0;
        let mut first_pending = 0;
        let decoded = crate::video_decode::decode(video, image_size, |n, frame| {
            for (k, &id) in ids.iter().enumerate().skip(first_pending) {
                let span = &spans[id];
                if span.first_frame > n {
                    break;
                }
                if n < span.first_frame + span.length {
                    frames[k].extend_from_slice(frame);
                    if frames[k].len() == span.length * frame_bytes {
                        let rows = &rows[&span.episode];
                        let episode = to_episode(rows, std::mem::take(&mut frames[k]), image_size);
                        store.write(
                            id,
                            span.episode as u64,
                            &[rows.tasks[0] as f64],
                            0,
                            &episode,
                        )?;
                        done += 1;
                        bar.inc(1);
                    }
                }
            }
            while first_pending < ids.len()
                && n + 1 >= spans[ids[first_pending]].first_frame + spans[ids[first_pending]].length
            {
                first_pending += 1;
            }
            Ok(done < ids.len())
        })?;
        if done < ids.len() {
            let short = ids
                .iter()
                .map(|&id| &spans[id])
                .find(|s| s.first_frame + s.length > decoded)
                .expect("an unfinished episode");
            bail!(
                "{}: {decoded} frames, but episode {} needs frames {}..{} (a truncated video, or \
                 mismatched episode lengths)",
                video.display(),
                short.episode,
                short.first_frame,
                short.first_frame + short.length
            );
        }
    }
    bar.finish_and_clear();
    store.finish()
}
