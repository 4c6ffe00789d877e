//! `idx export lerobot`: any idx episode store as a LeRobotDataset v3.0, so that LeRobot's own
//! policies can train on idx's multitask demonstrations.
//!
//! An idx episode of T transitions becomes T + 1 frames: frame t holds o_t and a_t, and the last
//! frame, which has no action of its own, repeats a_{T-1} (`idx import lerobot` drops it again).
//! `observation.state` is the States baseline's input, `observation.environment_state` the probes'
//! target, `next.success` whether the next observation solves the task. Each distinct context is a
//! task, indexed in order of first appearance.

use super::{table, FRAME_COLUMNS};
use crate::data::Store;
use anyhow::{ensure, Result};
use arrow::array::{
    ArrayRef, BooleanArray, FixedSizeListArray, Float32Array, Float64Array, Int64Array, ListArray,
    RecordBatch, StringArray,
};
use arrow::datatypes::{DataType, Field, Schema};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

/// The camera feature idx's frames are exported as.
pub const CAMERA: &str = "observation.image";
/// Episodes per data and video file (LeRobot packs many episodes in one file).
const EPISODES_PER_FILE: usize = 500;
const CHUNKS_SIZE: usize = 1000;

/// How the frames are encoded.
#[derive(Clone, Copy, Debug, PartialEq, clap::ValueEnum)]
pub enum VideoCodec {
    /// H.264 in yuv420p at CRF 18: plays everywhere; lossy (chroma subsampling).
    H264,
    /// H.264 in RGB at QP 0 (libx264rgb): every pixel comes back exactly.
    H264Lossless,
    /// AV1 (SVT-AV1, yuv420p, CRF 30), LeRobot's own default: the smallest files; lossy.
    Av1,
}

impl VideoCodec {
    /// ffmpeg's arguments for `size`-pixel frames, with a GOP of 2 as LeRobot encodes (its loader
    /// seeks to every frame). SVT-AV1 takes frames of 64 pixels and more; smaller ones go through
    /// libaom's AV1 encoder at the same quality setting.
    fn arguments(self, size: usize) -> Vec<&'static str> {
        let mut args = match self {
            VideoCodec::H264 => vec!["-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "18"],
            VideoCodec::H264Lossless => vec!["-c:v", "libx264rgb", "-pix_fmt", "rgb24", "-qp", "0"],
            VideoCodec::Av1 if size >= 64 => vec!["-c:v", "libsvtav1", "-preset", "12"],
            VideoCodec::Av1 => vec!["-c:v", "libaom-av1", "-cpu-used", "8", "-row-mt", "1"],
        };
        match self {
            VideoCodec::Av1 => args.extend(["-pix_fmt", "yuv420p", "-crf", "30"]),
            _ => args.extend(["-preset", "veryfast"]),
        }
        args.extend(["-g", "2", "-threads", "2"]);
        args
    }

    /// The codec and pixel format `info.json` names.
    fn names(self) -> (&'static str, &'static str) {
        match self {
            VideoCodec::H264 => ("h264", "yuv420p"),
            VideoCodec::H264Lossless => ("h264", "rgb24"),
            VideoCodec::Av1 => ("av1", "yuv420p"),
        }
    }
}

#[derive(Clone, Debug)]
pub struct ExportOptions {
    pub codec: VideoCodec,
    /// Frames per second the dataset declares (idx's stores have no clock of their own).
    pub fps: u32,
}

/// What an export wrote.
#[derive(Debug)]
pub struct ExportSummary {
    pub episodes: usize,
    pub frames: usize,
    pub tasks: usize,
    pub video_bytes: u64,
}

/// Per-dimension running statistics of one vector feature (LeRobot's `stats.json`).
#[derive(Default)]
struct Stats {
    values: Vec<Vec<f64>>,
}

impl Stats {
    fn add(&mut self, row: &[f32]) {
        if self.values.is_empty() {
            self.values = vec![Vec::new(); row.len()];
        }
        for (column, &v) in self.values.iter_mut().zip(row) {
            column.push(v as f64);
        }
    }

    fn json(&self) -> Value {
        let per = |f: &dyn Fn(&[f64]) -> f64| -> Vec<f64> {
            self.values.iter().map(|column| f(column)).collect()
        };
        let mean = |c: &[f64]| c.iter().sum::<f64>() / c.len() as f64;
        let std = |c: &[f64]| {
            let m = mean(c);
            (c.iter().map(|v| (v - m).powi(2)).sum::<f64>() / c.len() as f64).sqrt()
        };
        let quantile = |q: f64| {
            move |c: &[f64]| {
                let mut sorted = c.to_vec();
                sorted.sort_by(f64::total_cmp);
                sorted[((sorted.len() - 1) as f64 * q).round() as usize]
            }
        };
        let count = self.values.first().map_or(0, Vec::len);
        json!({
            "min": per(&|c| c.iter().copied().fold(f64::INFINITY, f64::min)),
            "max": per(&|c| c.iter().copied().fold(f64::NEG_INFINITY, f64::max)),
            "mean": per(&mean),
            "std": per(&std),
            "count": [count],
            "q01": per(&quantile(0.01)),
            "q10": per(&quantile(0.10)),
            "q50": per(&quantile(0.50)),
            "q90": per(&quantile(0.90)),
            "q99": per(&quantile(0.99)),
        })
    }
}

/// Per-channel pixel statistics in [0, 1], shaped (3, 1, 1) as LeRobot's image stats are.
#[derive(Default)]
struct PixelStats {
    sum: [f64; 3],
    squares: [f64; 3],
    min: [u8; 3],
    max: [u8; 3],
    pixels: u64,
    frames: u64,
}

impl PixelStats {
    fn add(&mut self, frame: &[u8]) {
        if self.frames == 0 {
            self.min = [255; 3];
        }
        for pixel in frame.chunks_exact(3) {
            for (c, &v) in pixel.iter().enumerate() {
                self.sum[c] += v as f64;
                self.squares[c] += (v as f64).powi(2);
                self.min[c] = self.min[c].min(v);
                self.max[c] = self.max[c].max(v);
            }
        }
        self.pixels += (frame.len() / 3) as u64;
        self.frames += 1;
    }

    fn json(&self) -> Value {
        let n = self.pixels.max(1) as f64;
        let channel = |f: &dyn Fn(usize) -> f64| -> Value {
            json!((0..3).map(|c| vec![vec![f(c)]]).collect::<Vec<_>>())
        };
        let mean = |c: usize| self.sum[c] / n / 255.0;
        json!({
            "min": channel(&|c| self.min[c] as f64 / 255.0),
            "max": channel(&|c| self.max[c] as f64 / 255.0),
            "mean": channel(&mean),
            "std": channel(&|c| (self.squares[c] / n / 65025.0 - mean(c).powi(2)).max(0.0).sqrt()),
            "count": [self.frames],
        })
    }
}

/// The columns of one data file, built frame by frame.
#[derive(Default)]
struct Columns {
    state: Vec<f32>,
    environment_state: Vec<f32>,
    action: Vec<f32>,
    success: Vec<bool>,
    timestamp: Vec<f32>,
    frame_index: Vec<i64>,
    episode_index: Vec<i64>,
    index: Vec<i64>,
    task_index: Vec<i64>,
}

fn vector_field(name: &str, width: usize) -> Field {
    let item = Arc::new(Field::new("element", DataType::Float32, true));
    Field::new(name, DataType::FixedSizeList(item, width as i32), true)
}

fn vector_column(values: &[f32], width: usize) -> Result<ArrayRef> {
    let item = Arc::new(Field::new("element", DataType::Float32, true));
    let values = Arc::new(Float32Array::from(values.to_vec()));
    Ok(Arc::new(FixedSizeListArray::try_new(
        item,
        width as i32,
        values,
        None,
    )?))
}

impl Columns {
    fn batch(&self, dims: (usize, usize, usize)) -> Result<RecordBatch> {
        let (state, target, action) = dims;
        let schema = Schema::new(vec![
            vector_field("observation.state", state),
            vector_field("observation.environment_state", target),
            vector_field("action", action),
            Field::new("next.success", DataType::Boolean, true),
            Field::new("timestamp", DataType::Float32, true),
            Field::new("frame_index", DataType::Int64, true),
            Field::new("episode_index", DataType::Int64, true),
            Field::new("index", DataType::Int64, true),
            Field::new("task_index", DataType::Int64, true),
        ]);
        let ints = |v: &[i64]| -> ArrayRef { Arc::new(Int64Array::from(v.to_vec())) };
        Ok(RecordBatch::try_new(
            Arc::new(schema),
            vec![
                vector_column(&self.state, state)?,
                vector_column(&self.environment_state, target)?,
                vector_column(&self.action, action)?,
                Arc::new(BooleanArray::from(self.success.clone())),
                Arc::new(Float32Array::from(self.timestamp.clone())),
                ints(&self.frame_index),
                ints(&self.episode_index),
                ints(&self.index),
                ints(&self.task_index),
            ],
        )?)
    }
}

/// One row of the episodes table.
struct EpisodeRow {
    episode: i64,
    task: String,
    length: i64,
    file: usize,
    from_index: i64,
    /// The episode's first frame in its video file.
    first_frame: usize,
}

fn chunk_and_file(file: usize) -> (i64, i64) {
    ((file / CHUNKS_SIZE) as i64, (file % CHUNKS_SIZE) as i64)
}

fn relative(kind: &str, file: usize) -> String {
    let (chunk, index) = chunk_and_file(file);
    match kind {
        "data" => format!("data/chunk-{chunk:03}/file-{index:03}.parquet"),
        _ => format!("videos/{CAMERA}/chunk-{chunk:03}/file-{index:03}.mp4"),
    }
}

/// The task string of each context: an imported store's own names (its `import.json`), else the
/// env and the context's values.
fn task_names(store_dir: &Path, env: &str, contexts: &[Vec<f64>]) -> Vec<String> {
    let imported: BTreeMap<String, String> = std::fs::read(store_dir.join("import.json"))
        .ok()
        .and_then(|bytes| serde_json::from_slice::<Value>(&bytes).ok())
        .and_then(|v| serde_json::from_value(v["tasks"].clone()).ok())
        .unwrap_or_default();
    let mut names: Vec<String> = Vec::new();
    for (i, context) in contexts.iter().enumerate() {
        let name = match context.as_slice() {
            [task] => imported.get(&(*task as i64).to_string()).cloned(),
            _ => None,
        };
        let name = name.unwrap_or_else(|| {
            let values: Vec<String> = context.iter().map(|v| format!("{v:.4}")).collect();
            format!("{env} context [{}]", values.join(", "))
        });
        // LeRobot looks tasks up by their string: two tasks never share one.
        names.push(match names.contains(&name) {
            true => format!("{name} (task {i})"),
            false => name,
        });
    }
    names
}

/// Writes the store at `store_dir` as a new LeRobotDataset v3.0 at `out` (which must not exist).
pub fn export_lerobot(
    store_dir: &Path,
    out: &Path,
    options: &ExportOptions,
) -> Result<ExportSummary> {
    let (store, index) = Store::open(store_dir)?;
    let info = &index.info;
    ensure!(
        !index.episodes.is_empty(),
        "{}: an empty dataset (no episodes)",
        store_dir.display()
    );
    ensure!(
        options.codec == VideoCodec::H264Lossless || info.image_size.is_multiple_of(2),
        "{}: {}-pixel frames; yuv420p video needs an even size (use --codec h264-lossless)",
        store_dir.display(),
        info.image_size
    );
    crate::video::require_ffmpeg("idx export lerobot", "install it first")?;
    let mut contexts: Vec<Vec<f64>> = Vec::new();
    for entry in &index.episodes {
        if !contexts.contains(&entry.context) {
            contexts.push(entry.context.clone());
        }
    }
    let tasks = task_names(store_dir, &info.env, &contexts);
    if let Some(empty) = index.episodes.iter().find(|e| e.length == 0) {
        anyhow::bail!(
            "{}: episode {} has no transitions (it starts solved); a LeRobotDataset frame needs \
             an action",
            store_dir.display(),
            empty.id
        );
    }
    crate::data::build_in_place(out, |tmp| {
        let mut rows = Vec::new();
        let mut stats: BTreeMap<&str, Stats> = BTreeMap::new();
        let mut pixels = PixelStats::default();
        let mut frames = 0usize;
        let bar = crate::progress::bar(index.episodes.len() as u64, "export lerobot", "episodes");
        for (file, entries) in index.episodes.chunks(EPISODES_PER_FILE).enumerate() {
            let mut columns = Columns::default();
            let video = tmp.join(relative("video", file));
            let mut first_frame = 0usize;
            let episodes = entries.iter().enumerate().map(|(k, entry)| {
                let episode = store.load(entry)?;
                let task = contexts
                    .iter()
                    .position(|c| *c == entry.context)
                    .expect("a context");
                rows.push(EpisodeRow {
                    episode: (file * EPISODES_PER_FILE + k) as i64,
                    task: tasks[task].clone(),
                    length: episode.len() as i64 + 1,
                    file,
                    from_index: frames as i64,
                    first_frame,
                });
                add_rows(
                    &mut columns,
                    &episode,
                    rows.len() - 1,
                    task,
                    frames,
                    options.fps,
                );
                for t in 0..=episode.len() {
                    pixels.add(episode.frame(t));
                    stats
                        .entry("observation.state")
                        .or_default()
                        .add(episode.state(t));
                    let target = episode.target(t);
                    stats
                        .entry("observation.environment_state")
                        .or_default()
                        .add(target);
                    stats
                        .entry("action")
                        .or_default()
                        .add(episode.action(t.min(episode.len() - 1)));
                }
                frames += episode.len() + 1;
                first_frame += episode.len() + 1;
                bar.inc(1);
                Ok(episode.frames)
            });
            // Each episode's frames, one at a time, into one video.
            let size = info.image_size;
            let stream = episodes.flat_map(|frames: Result<Vec<u8>>| -> Vec<Result<Vec<u8>>> {
                match frames {
                    Ok(frames) => frames
                        .chunks(size * size * 3)
                        .map(|f| Ok(f.to_vec()))
                        .collect(),
                    Err(e) => vec![Err(e)],
                }
            });
            crate::video::encode_mp4(
                &video,
                stream,
                (size, size),
                options.fps,
                &options.codec.arguments(size),
            )?;
            let dims = (info.state_dim, info.target_dim, info.action_dim);
            table::write(&tmp.join(relative("data", file)), &columns.batch(dims)?)?;
        }
        bar.finish_and_clear();
        let files = index.episodes.len().div_ceil(EPISODES_PER_FILE);
        write_meta(tmp, info, options, &rows, &tasks, frames)?;
        let mut stats_json: BTreeMap<String, Value> = (stats.iter())
            .map(|(k, s)| (k.to_string(), s.json()))
            .collect();
        stats_json.insert(CAMERA.into(), pixels.json());
        crate::atomic_file::write_atomic(
            &tmp.join("meta/stats.json"),
            &serde_json::to_vec_pretty(&stats_json)?,
        )?;
        let video_bytes = (0..files)
            .map(|f| std::fs::metadata(tmp.join(relative("video", f))).map_or(0, |m| m.len()))
            .sum();
        Ok(ExportSummary {
            episodes: rows.len(),
            frames,
            tasks: tasks.len(),
            video_bytes,
        })
    })
}

/// The frame rows of one episode: T + 1 frames, the last repeating the last action.
fn add_rows(
    columns: &mut Columns,
    episode: &crate::data::Episode,
    episode_index: usize,
    task: usize,
    first_index: usize,
    fps: u32,
) {
    let last = episode.len() - 1;
    for t in 0..=episode.len() {
        columns.state.extend_from_slice(episode.state(t));
        columns
            .environment_state
            .extend_from_slice(episode.target(t));
        columns
            .action
            .extend_from_slice(episode.action(t.min(last)));
        columns
            .success
            .push(episode.successes[(t + 1).min(episode.len())]);
        columns.timestamp.push(t as f32 / fps as f32);
        columns.frame_index.push(t as i64);
        columns.episode_index.push(episode_index as i64);
        columns.index.push((first_index + t) as i64);
        columns.task_index.push(task as i64);
    }
}

/// `meta/info.json`, `meta/tasks.parquet` and `meta/episodes/chunk-000/file-000.parquet`.
fn write_meta(
    dir: &Path,
    info: &crate::data::DatasetInfo,
    options: &ExportOptions,
    rows: &[EpisodeRow],
    tasks: &[String],
    frames: usize,
) -> Result<()> {
    let names = |prefix: &str, n: usize| -> Vec<String> {
        (0..n).map(|i| format!("{prefix}_{i}")).collect()
    };
    let vector = |n: usize, prefix: &str| json!({"dtype": "float32", "shape": [n], "names": names(prefix, n)});
    let scalar = |dtype: &str| json!({"dtype": dtype, "shape": [1], "names": null});
    let size = info.image_size;
    let (codec, pix_fmt) = options.codec.names();
    let mut features = serde_json::Map::new();
    features.insert(
        CAMERA.into(),
        json!({
            "dtype": "video",
            "shape": [size, size, 3],
            "names": ["height", "width", "channels"],
            "info": {
                "video.height": size, "video.width": size, "video.codec": codec,
                "video.pix_fmt": pix_fmt, "video.is_depth_map": false, "video.fps": options.fps,
                "video.channels": 3, "has_audio": false,
            },
        }),
    );
    features.insert("observation.state".into(), vector(info.state_dim, "state"));
    features.insert(
        "observation.environment_state".into(),
        vector(info.target_dim, "target"),
    );
    features.insert("action".into(), vector(info.action_dim, "action"));
    features.insert("next.success".into(), scalar("bool"));
    for column in FRAME_COLUMNS {
        let dtype = if column == "timestamp" {
            "float32"
        } else {
            "int64"
        };
        features.insert(column.into(), scalar(dtype));
    }
    let info_json = json!({
        "codebase_version": "v3.0",
        "robot_type": info.env,
        "total_episodes": rows.len(),
        "total_frames": frames,
        "total_tasks": tasks.len(),
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": options.fps,
        "splits": {"train": format!("0:{}", rows.len())},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "features": features,
    });
    std::fs::create_dir_all(dir.join("meta/episodes/chunk-000"))?;
    crate::atomic_file::write_atomic(
        &dir.join("meta/info.json"),
        &serde_json::to_vec_pretty(&info_json)?,
    )?;
    write_tasks(&dir.join("meta/tasks.parquet"), tasks)?;
    write_episodes(
        &dir.join("meta/episodes/chunk-000/file-000.parquet"),
        rows,
        options.fps,
    )
}

/// `tasks.parquet` as pandas writes a frame indexed by the task string: LeRobot reads it with
/// pandas and looks the string up as the row's index, which the `pandas` metadata declares.
fn write_tasks(path: &Path, tasks: &[String]) -> Result<()> {
    let pandas = json!({
        "index_columns": ["task"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode",
                            "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
             "numpy_type": "int64", "metadata": null},
            {"name": "task", "field_name": "task", "pandas_type": "unicode",
             "numpy_type": "object", "metadata": null},
        ],
        "creator": {"library": "idx", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.0",
    });
    let schema = Schema::new(vec![
        Field::new("task_index", DataType::Int64, true),
        Field::new("task", DataType::Utf8, true),
    ])
    .with_metadata([("pandas".to_string(), pandas.to_string())].into());
    let batch = RecordBatch::try_new(
        Arc::new(schema),
        vec![
            Arc::new(Int64Array::from(
                (0..tasks.len() as i64).collect::<Vec<_>>(),
            )),
            Arc::new(StringArray::from(tasks.to_vec())),
        ],
    )?;
    table::write(path, &batch)
}

/// The episodes table: each episode's length, task, rows and span of its video file.
fn write_episodes(path: &Path, rows: &[EpisodeRow], fps: u32) -> Result<()> {
    let ints = |f: &dyn Fn(&EpisodeRow) -> i64| -> ArrayRef {
        Arc::new(Int64Array::from(rows.iter().map(f).collect::<Vec<_>>()))
    };
    let doubles = |f: &dyn Fn(&EpisodeRow) -> f64| -> ArrayRef {
        Arc::new(Float64Array::from(rows.iter().map(f).collect::<Vec<_>>()))
    };
    let task_lists: ArrayRef = {
        let values = StringArray::from(rows.iter().map(|r| r.task.clone()).collect::<Vec<_>>());
        let offsets = arrow::buffer::OffsetBuffer::from_lengths(std::iter::repeat_n(1, rows.len()));
        let item = Arc::new(Field::new("item", DataType::Utf8, true));
        Arc::new(ListArray::try_new(item, offsets, Arc::new(values), None)?)
    };
    let video = |key: &str| format!("videos/{CAMERA}/{key}");
    // From frame counts, so that each episode's end is the next one's start exactly.
    let seconds = |frames: usize| frames as f64 / fps as f64;
    let columns: Vec<(String, ArrayRef)> = vec![
        ("episode_index".into(), ints(&|r| r.episode)),
        ("tasks".into(), task_lists),
        ("length".into(), ints(&|r| r.length)),
        (
            "data/chunk_index".into(),
            ints(&|r| chunk_and_file(r.file).0),
        ),
        (
            "data/file_index".into(),
            ints(&|r| chunk_and_file(r.file).1),
        ),
        ("dataset_from_index".into(), ints(&|r| r.from_index)),
        (
            "dataset_to_index".into(),
            ints(&|r| r.from_index + r.length),
        ),
        (video("chunk_index"), ints(&|r| chunk_and_file(r.file).0)),
        (video("file_index"), ints(&|r| chunk_and_file(r.file).1)),
        (
            video("from_timestamp"),
            doubles(&|r| seconds(r.first_frame)),
        ),
        (
            video("to_timestamp"),
            doubles(&|r| seconds(r.first_frame + r.length as usize)),
        ),
        ("meta/episodes/chunk_index".into(), ints(&|_| 0)),
        ("meta/episodes/file_index".into(), ints(&|_| 0)),
    ];
    let schema = Schema::new(
        columns
            .iter()
            .map(|(name, array)| Field::new(name, array.data_type().clone(), true))
            .collect::<Vec<_>>(),
    );
    let batch = RecordBatch::try_new(
        Arc::new(schema),
        columns.into_iter().map(|(_, a)| a).collect(),
    )?;
    table::write(path, &batch)
}
