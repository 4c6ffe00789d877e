//! LeRobotDataset, the Hugging Face robot-learning format, in and out of idx's episode store
//! (docs/datasets.md): `idx import lerobot` reads v3.0 and v2.1, `idx export lerobot` writes v3.0.
//!
//! ```text
//! meta/info.json                               version, fps, features, path templates
//! meta/tasks.parquet                           task strings (the index) → task_index (v3.0)
//! meta/episodes/chunk-000/file-000.parquet     one row per episode: length, rows, video spans
//! data/chunk-000/file-000.parquet              one row per frame: action, observation.state, ...
//! videos/<camera>/chunk-000/file-000.mp4       the camera's frames, episodes one after another
//! ```
//! v2.1 keeps one parquet and one mp4 per episode, and its episodes and tasks as JSON lines.

mod export;
mod import;
mod table;

pub use export::{export_lerobot, ExportOptions, ExportSummary, VideoCodec};
pub use import::{import_lerobot, ImportOptions};

use anyhow::{bail, Context, Result};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The columns every LeRobotDataset's frames carry, besides its own features.
const FRAME_COLUMNS: [&str; 5] = [
    "timestamp",
    "frame_index",
    "episode_index",
    "index",
    "task_index",
];

/// `meta/info.json`, the keys idx reads (the others are ignored).
#[derive(Debug, Deserialize)]
struct Info {
    codebase_version: String,
    #[serde(default)]
    total_episodes: usize,
    #[serde(default = "thousand")]
    chunks_size: usize,
    fps: f64,
    #[serde(default)]
    video_path: Option<String>,
    features: BTreeMap<String, Feature>,
}

fn thousand() -> usize {
    1000
}

/// One feature of `info.json`: its dtype (`float32`, `video`, `image`, ...) and shape.
#[derive(Debug, Deserialize)]
struct Feature {
    dtype: String,
    #[serde(default)]
    shape: Vec<usize>,
}

/// The layout generations idx reads.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Version {
    /// Many episodes per file; episodes metadata in parquet.
    V3,
    /// One file per episode; episodes and tasks as JSON lines.
    V2,
}

impl Info {
    fn read(dir: &Path) -> Result<Info> {
        let path = dir.join("meta/info.json");
        let bytes = std::fs::read(&path).with_context(|| {
            format!(
                "{}: no LeRobotDataset here (reading {})",
                dir.display(),
                path.display()
            )
        })?;
        serde_json::from_slice(&bytes)
            .with_context(|| format!("{}: not a LeRobot info.json", path.display()))
    }

    fn version(&self, path: &Path) -> Result<Version> {
        match self.codebase_version.as_str() {
            v if v.starts_with("v3.") => Ok(Version::V3),
            "v2.1" | "v2.0" => Ok(Version::V2),
            v => bail!(
                "{}: codebase_version {v}; idx reads LeRobotDataset v3.0 and v2.1",
                path.display()
            ),
        }
    }

    /// The feature `key`, or an error naming the file and the features of `dtypes` it has.
    fn feature(&self, key: &str, dtypes: &[&str], what: &str, path: &Path) -> Result<&Feature> {
        let feature = self.features.get(key).with_context(|| {
            let have: Vec<&str> = (self.features.iter())
                .filter(|(_, f)| dtypes.contains(&f.dtype.as_str()))
                .map(|(k, _)| k.as_str())
                .collect();
            format!(
                "{}: no feature `{key}` ({what}); its {} features are: {}",
                path.display(),
                dtypes.join("/"),
                if have.is_empty() {
                    "none".to_string()
                } else {
                    have.join(", ")
                }
            )
        })?;
        if !dtypes.contains(&feature.dtype.as_str()) {
            bail!(
                "{}: feature `{key}` has dtype {}, expected {} ({what})",
                path.display(),
                feature.dtype,
                dtypes.join(" or ")
            );
        }
        Ok(feature)
    }
}

/// A LeRobot path template (`data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet`) filled in:
/// `{name}` and `{name:0Nd}` placeholders.
fn fill(template: &str, values: &[(&str, String)]) -> Result<String> {
    let mut out = String::new();
    let mut rest = template;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let close = rest[open..]
            .find('}')
            .with_context(|| format!("path template {template}: unclosed {{"))?;
        let field = &rest[open + 1..open + close];
        let (name, spec) = field.split_once(':').unwrap_or((field, ""));
        let value = values
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| v.as_str())
            .with_context(|| format!("path template {template}: unknown field {name}"))?;
        let width: usize = match spec {
            "" => 0,
            s => s
                .trim_start_matches('0')
                .trim_end_matches('d')
                .parse()
                .with_context(|| format!("path template {template}: format {s}"))?,
        };
        out.push_str(&format!("{value:0>width$}"));
        rest = &rest[open + close + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_templates_fill_as_python_formats_them() {
        let v3 = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";
        let values = [
            ("video_key", "observation.image".to_string()),
            ("chunk_index", "0".to_string()),
            ("file_index", "12".to_string()),
        ];
        assert_eq!(
            fill(v3, &values).unwrap(),
            "videos/observation.image/chunk-000/file-012.mp4"
        );
        let v2 = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet";
        let values = [
            ("episode_chunk", "1".to_string()),
            ("episode_index", "1042".to_string()),
        ];
        assert_eq!(
            fill(v2, &values).unwrap(),
            "data/chunk-001/episode_001042.parquet"
        );
        assert!(fill("{missing}", &values).is_err());
    }
}
