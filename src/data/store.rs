//! The episode store: a dataset directory with one directory of `.npy` arrays per episode.
//!
//! ```text
//! <dataset>/dataset.json            what was generated: env, shapes, the plan's hash
//! <dataset>/index.json              every episode: dir, length, context, seed, success, sha256 per file
//! <dataset>/episodes/000042/        pixels.npy.zst (T+1, H, W, 3) uint8, zstd-compressed, or
//!                                   pixels.npy raw; actions.npy (T, A) float32, states.npy (T+1, S),
//!                                   targets.npy (T+1, D), success.npy (T+1,) uint8,
//!                                   meta.json (this episode's index entry)
//! ```
//! The index's checksums are those of the `.npy` bytes, compressed or not (src/data/compressed.rs),
//! so a dataset's index does not depend on how its frames are stored.
//! An episode is written into a hidden temporary directory and renamed into place, so it is either
//! whole or absent; the index is rebuilt from the episodes' `meta.json` files and replaced atomically.

use super::compressed::{self, compressed_path, COMPRESSED};
use super::Episode;
use crate::artifacts::TensorSpec;
use crate::atomic_file::{sha256_hex, sync_dir, write_atomic, write_synced};
use anyhow::{bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub const FORMAT: u32 = 1;
const EPISODES: &str = "episodes";

/// What a dataset holds; a resumed generation must match it exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetInfo {
    pub format: u32,
    pub env: String,
    pub image_size: usize,
    pub action_dim: usize,
    pub state_dim: usize,
    pub target_dim: usize,
    /// Episodes in the plan.
    pub episodes: usize,
    /// sha256 of the plan (every episode's context and seed).
    pub plan_hash: String,
    /// How an import drew its frames (`RenderConfig::label`); absent for generated datasets, whose
    /// keys name their rendering, and for imports drawn before it was recorded (fast).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rendered: Option<String>,
}

/// One episode's index entry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeEntry {
    /// Position in the plan; also the directory name.
    pub id: usize,
    pub dir: String,
    /// Transitions (T); the episode has T + 1 observations.
    pub length: usize,
    pub context_id: u64,
    pub context: Vec<f64>,
    pub seed: u64,
    /// Success at any step (failed demonstrations are kept and flagged).
    pub success: bool,
    /// sha256 of every array file, by file name.
    pub sha256: BTreeMap<String, String>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Index {
    pub info: DatasetInfo,
    pub episodes: Vec<EpisodeEntry>,
}

pub struct Store {
    pub dir: PathBuf,
    pub info: DatasetInfo,
    /// Whether [`Store::write`] compresses the frames (the default).
    pub compress: bool,
}

/// Builds a new dataset directory at `out` (which must not exist) in a hidden sibling directory,
/// renamed into place once `build` has finished it, so that an import or export that fails or is
/// interrupted leaves no dataset behind.
pub fn build_in_place<T>(out: &Path, build: impl FnOnce(&Path) -> Result<T>) -> Result<T> {
    ensure!(
        !out.exists(),
        "{} already exists; choose another output directory or delete it",
        out.display()
    );
    let name = out
        .file_name()
        .with_context(|| format!("{}: not a directory name", out.display()))?;
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    let tmp = parent.join(format!(".{}.importing", name.to_string_lossy()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp)?;
    }
    std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let built = build(&tmp).and_then(|done| {
        std::fs::rename(&tmp, out)
            .with_context(|| format!("moving {} to {}", tmp.display(), out.display()))?;
        Ok(done)
    });
    if built.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    built
}

/// Episode `id`'s directory, relative to the store (the index's `dir`).
fn episode_dir_name(id: usize) -> String {
    format!("{EPISODES}/{id:06}")
}

/// The arrays of one episode, in file order.
fn arrays(episode: &Episode) -> Vec<(&'static str, TensorSpec, Vec<u8>)> {
    let t = episode.len() as i64;
    let spec = |name: &str, shape: Vec<i64>, dtype: &str| TensorSpec {
        name: name.into(),
        shape,
        dtype: dtype.into(),
    };
    let floats = |v: &[f32]| crate::runtime::bytes_of(v).to_vec();
    let size = episode.image_size as i64;
    vec![
        (
            "pixels.npy",
            spec("pixels", vec![t + 1, size, size, 3], "uint8"),
            episode.frames.clone(),
        ),
        (
            "actions.npy",
            spec("actions", vec![t, episode.action_dim as i64], "float32"),
            floats(&episode.actions),
        ),
        (
            "states.npy",
            spec("states", vec![t + 1, episode.state_dim as i64], "float32"),
            floats(&episode.states),
        ),
        (
            "targets.npy",
            spec("targets", vec![t + 1, episode.target_dim as i64], "float32"),
            floats(&episode.targets),
        ),
        (
            "success.npy",
            spec("success", vec![t + 1], "uint8"),
            episode.successes.iter().map(|&s| s as u8).collect(),
        ),
    ]
}

impl Store {
    /// Opens `dir` for writing, creating it, or checks that an existing dataset there has `info`.
    pub fn create(dir: &Path, info: DatasetInfo) -> Result<Store> {
        let path = dir.join("dataset.json");
        if path.exists() {
            let existing: DatasetInfo = read_json(&path)?;
            ensure!(
                existing == info,
                "{} holds a dataset generated from another plan ({} episodes of {}, plan {}); \
                 delete it or choose another output directory",
                dir.display(),
                existing.episodes,
                existing.env,
                &existing.plan_hash[..12.min(existing.plan_hash.len())]
            );
        } else {
            std::fs::create_dir_all(dir.join(EPISODES))
                .with_context(|| format!("creating {}", dir.display()))?;
            write_atomic(&path, &serde_json::to_vec_pretty(&info)?)?;
        }
        Ok(Store {
            dir: dir.to_path_buf(),
            info,
            compress: true,
        })
    }

    /// The store, writing its frames compressed (`true`, the default) or raw.
    pub fn compressed(self, compress: bool) -> Store {
        Store { compress, ..self }
    }

    /// Opens a finished dataset: reads its index and checks that every episode's files are there
    /// with the sizes their headers promise (a cheap check; [`Store::load`] verifies checksums).
    pub fn open(dir: &Path) -> Result<(Store, Index)> {
        let index_path = dir.join("index.json");
        ensure!(
            index_path.exists(),
            "{} is not a finished dataset (no index.json); run `idx generate` for it",
            dir.display()
        );
        let index: Index = read_json(&index_path)?;
        ensure!(
            index.info.format == FORMAT,
            "{}: dataset format {}, this idx reads format {FORMAT}; regenerate it",
            index_path.display(),
            index.info.format
        );
        ensure!(
            index.info.action_dim > 0,
            "{}: action_dim 0 (episode lengths are counted in actions); the index is corrupt",
            index_path.display()
        );
        let store = Store {
            dir: dir.to_path_buf(),
            info: index.info.clone(),
            compress: true,
        };
        Ok((store, index))
    }

    fn episode_dir(&self, id: usize) -> PathBuf {
        self.dir.join(episode_dir_name(id))
    }

    /// Ids of the episodes already written whole.
    pub fn written(&self) -> Result<Vec<usize>> {
        Ok(self.entries()?.into_iter().map(|entry| entry.id).collect())
    }

    /// The entries of every episode on disk, read from their `meta.json`, in id order.
    fn entries(&self) -> Result<Vec<EpisodeEntry>> {
        let dir = self.dir.join(EPISODES);
        let mut entries = Vec::new();
        for item in std::fs::read_dir(&dir).with_context(|| format!("reading {}", dir.display()))? {
            let path = item?.path();
            let name = path.file_name().unwrap_or_default().to_string_lossy();
            if name.starts_with('.') {
                // A temporary directory left by an interrupted write: never part of the dataset.
                std::fs::remove_dir_all(&path)
                    .with_context(|| format!("removing {}", path.display()))?;
                continue;
            }
            entries.push(read_json::<EpisodeEntry>(&path.join("meta.json"))?);
        }
        entries.sort_by_key(|e| e.id);
        Ok(entries)
    }

    /// Writes one episode atomically: every file into a temporary directory, then one rename.
    pub fn write(
        &self,
        id: usize,
        context_id: u64,
        context: &[f64],
        seed: u64,
        episode: &Episode,
    ) -> Result<EpisodeEntry> {
        self.put_episode(id, |tmp| {
            let mut sha256 = BTreeMap::new();
            for (file, spec, bytes) in arrays(episode) {
                let encoded = crate::npy::encode(&spec, &bytes)?;
                sha256.insert(file.to_string(), sha256_hex(&encoded));
                if self.compress && COMPRESSED.contains(&file) {
                    let packed = compressed::compress(&encoded)?;
                    write_synced(&compressed_path(&tmp.join(file)), &packed)?;
                } else {
                    write_synced(&tmp.join(file), &encoded)?;
                }
            }
            Ok(EpisodeEntry {
                id,
                dir: episode_dir_name(id),
                length: episode.len(),
                context_id,
                context: context.to_vec(),
                seed,
                success: episode.succeeded(),
                sha256,
            })
        })
    }

    /// Adds episode `entry` of `source` as episode `id`, atomically like [`Store::write`]: its
    /// array files are hard-linked (copied across file systems), so selecting a subset of an
    /// imported dataset costs no pixel copies.
    pub fn link(&self, id: usize, source: &Store, entry: &EpisodeEntry) -> Result<EpisodeEntry> {
        self.put_episode(id, |tmp| {
            for file in entry.sha256.keys() {
                let from = source.on_disk(entry, file);
                let to = tmp.join(from.file_name().expect("a file"));
                if std::fs::hard_link(&from, &to).is_err() {
                    std::fs::copy(&from, &to).with_context(|| {
                        format!("copying {} to {}", from.display(), to.display())
                    })?;
                }
            }
            Ok(EpisodeEntry {
                id,
                dir: episode_dir_name(id),
                ..entry.clone()
            })
        })
    }

    /// Episode `id`'s directory, built whole in a temporary one by `fill` (which puts the array
    /// files there and returns the entry), then its meta.json, then one rename into place.
    fn put_episode(
        &self,
        id: usize,
        fill: impl FnOnce(&Path) -> Result<EpisodeEntry>,
    ) -> Result<EpisodeEntry> {
        let final_dir = self.episode_dir(id);
        let tmp = self.dir.join(EPISODES).join(format!(".tmp-{id:06}"));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp)?;
        }
        std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        let entry = fill(&tmp)?;
        write_synced(&tmp.join("meta.json"), &serde_json::to_vec_pretty(&entry)?)?;
        // The files are synced; the directory entry is synced once, by `finish`. An episode whose
        // rename a power cut loses is simply generated again.
        std::fs::rename(&tmp, &final_dir)
            .with_context(|| format!("moving {} into place", final_dir.display()))?;
        Ok(entry)
    }

    /// Writes index.json from the episodes on disk; fails unless every planned episode is there.
    pub fn finish(&self) -> Result<Index> {
        let episodes = self.entries()?;
        sync_dir(&self.dir.join(EPISODES))?;
        ensure!(
            episodes.len() == self.info.episodes,
            "{}: {} of {} episodes written",
            self.dir.display(),
            episodes.len(),
            self.info.episodes
        );
        let index = Index {
            info: self.info.clone(),
            episodes,
        };
        write_atomic(
            &self.dir.join("index.json"),
            &serde_json::to_vec_pretty(&index)?,
        )?;
        Ok(index)
    }

    /// Reads one episode, verifying every file against the index's checksum.
    pub fn load(&self, entry: &EpisodeEntry) -> Result<Episode> {
        self.read(entry, true)
    }

    /// Reads every episode of `entries`, verified, in order: in parallel across episodes, so
    /// decoding compressed frames costs a load little more than reading raw ones.
    pub fn load_all(&self, entries: &[EpisodeEntry]) -> Result<Vec<Episode>> {
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let next = std::sync::atomic::AtomicUsize::new(0);
        let loaded: Vec<std::sync::Mutex<Option<Result<Episode>>>> =
            entries.iter().map(|_| Default::default()).collect();
        std::thread::scope(|scope| {
            for _ in 0..threads.min(entries.len()) {
                scope.spawn(|| loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(entry) = entries.get(i) else { break };
                    *loaded[i].lock().unwrap() = Some(self.load(entry));
                });
            }
        });
        (loaded.into_iter())
            .map(|slot| {
                slot.into_inner()
                    .unwrap()
                    .expect("every episode was loaded")
            })
            .collect()
    }

    /// Where array `file` of an episode is on disk: its compressed twin where that exists.
    pub fn on_disk(&self, entry: &EpisodeEntry, file: &str) -> PathBuf {
        let path = self.dir.join(&entry.dir).join(file);
        let twin = compressed_path(&path);
        if twin.exists() {
            twin
        } else {
            path
        }
    }

    /// The most bytes array `file` of an episode can decode to (its frames, or its widest float
    /// rows), with room for the `.npy` header: what bounds a corrupt compressed file's size field.
    pub fn decoded_limit(&self, entry: &EpisodeEntry, file: &str) -> usize {
        let info = &self.info;
        let row = match file {
            "pixels.npy" => info.image_size * info.image_size * 3,
            _ => {
                4 * info
                    .action_dim
                    .max(info.state_dim)
                    .max(info.target_dim)
                    .max(1)
            }
        };
        (entry.length.saturating_add(1).saturating_mul(row)).saturating_add(4096)
    }

    /// Reads one episode without its pixels (an empty `frames`), verifying the files it reads.
    pub fn load_without_pixels(&self, entry: &EpisodeEntry) -> Result<Episode> {
        self.read(entry, false)
    }

    fn read(&self, entry: &EpisodeEntry, with_pixels: bool) -> Result<Episode> {
        let dir = self.dir.join(&entry.dir);
        let mut arrays = BTreeMap::new();
        for (file, expected) in &entry.sha256 {
            if file == "pixels.npy" && !with_pixels {
                continue;
            }
            let path = self.on_disk(entry, file);
            let bytes = compressed::read_array_file(&path, self.decoded_limit(entry, file))?;
            let actual = sha256_hex(&bytes);
            if &actual != expected {
                bail!(
                    "{}: checksum mismatch (index.json says sha256 {}, the file has {}); the file \
                     is corrupt or truncated: regenerate the dataset",
                    path.display(),
                    expected,
                    actual
                );
            }
            arrays.insert(
                file.as_str(),
                crate::npy::decode(&bytes, &path.display().to_string())?,
            );
        }
        let (t, info) = (entry.length, &self.info);
        let t1 = t.saturating_add(1);
        let size = info.image_size;
        let expected: [(&str, Vec<usize>, &str); 5] = [
            ("actions.npy", vec![t, info.action_dim], "float32"),
            ("states.npy", vec![t1, info.state_dim], "float32"),
            ("targets.npy", vec![t1, info.target_dim], "float32"),
            ("success.npy", vec![t1], "uint8"),
            ("pixels.npy", vec![t1, size, size, 3], "uint8"),
        ];
        for (file, shape, dtype) in expected {
            let Some(array) = arrays.get(file) else {
                continue;
            };
            ensure!(
                array.shape == shape && array.dtype == dtype,
                "{}: {file} is {} {:?}; the index ({} transitions) and dataset.json say {dtype} \
                 {shape:?}; the dataset is corrupt: regenerate it",
                dir.display(),
                array.dtype,
                array.shape,
                t
            );
        }
        let get = |file: &str| {
            arrays
                .get(file)
                .with_context(|| format!("{}: no {file}", dir.display()))
        };
        let actions = get("actions.npy")?;
        let states = get("states.npy")?;
        let targets = get("targets.npy")?;
        let frames = match with_pixels {
            true => get("pixels.npy")?.data.clone(),
            false => Vec::new(),
        };
        let episode = Episode {
            image_size: self.info.image_size,
            action_dim: actions.shape[1],
            target_dim: targets.shape[1],
            state_dim: states.shape[1],
            frames,
            actions: actions.to_f32()?,
            targets: targets.to_f32()?,
            states: states.to_f32()?,
            successes: get("success.npy")?.data.iter().map(|&s| s != 0).collect(),
        };
        ensure!(
            episode.len() == entry.length,
            "{}: {} transitions on disk, the index says {}",
            dir.display(),
            episode.len(),
            entry.length
        );
        Ok(episode)
    }
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_slice(&text).with_context(|| format!("parsing {}", path.display()))
}
