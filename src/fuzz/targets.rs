//! One fuzz target per reader of outside bytes. Each builds its case from files idx's own writers
//! produce (or, for configs and sweeps, the repository's own), and reads each input as idx does.

use super::Target;
use crate::artifacts::{Artifacts, ShapeSet, TensorSpec};
use crate::checkpoint;
use crate::config::{Config, Override};
use crate::data::{DatasetInfo, Episode, Store, FORMAT};
use crate::reference::flax_checkpoint;
use crate::seeded::SplitMix64;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Every target, in the report's order.
pub fn all() -> Vec<Target> {
    vec![
        Target {
            name: "config",
            what: "a run config (YAML)",
            file: "config.yaml",
            seeds: |_| repository_files("configs"),
            read: |case| Config::load(&case.join("config.yaml")).map(drop),
            names: |_| "config.yaml".into(),
            rewrites_case: false,
        },
        Target {
            name: "sweep",
            what: "a sweep file (YAML) and its base configs",
            file: "sweeps/sweep.yaml",
            seeds: |case| {
                copy_dir(&repository_dir("configs")?, &case.join("configs"))?;
                std::fs::create_dir_all(case.join("sweeps"))?;
                repository_files("sweeps")
            },
            read: |case| crate::sweep::Sweep::load(&case.join("sweeps/sweep.yaml")).map(drop),
            names: |_| "sweep.yaml".into(),
            rewrites_case: false,
        },
        Target {
            name: "override",
            what: "a `--set KEY=VALUE` on the smoke config",
            file: "override.txt",
            seeds: |_| {
                Ok([
                    "pretrain.steps=200",
                    "finetune.lr=1.0e-3",
                    "pretrain.objectives=[id, bc]",
                    "render.fast=true",
                    "eval.episodes=5",
                    "data.pretrain_episodes=12",
                ]
                .map(|s| s.as_bytes().to_vec())
                .into())
            },
            read: |case| {
                let text = String::from_utf8(std::fs::read(case.join("override.txt"))?)
                    .context("override.txt: not UTF-8")?;
                let set: Override = text.parse().map_err(|e: String| anyhow::anyhow!(e))?;
                Config::load_with(&repository_dir("configs")?.join("smoke.yaml"), &[set]).map(drop)
            },
            names: |case| override_key(case),
            rewrites_case: false,
        },
        Target {
            name: "npy",
            what: "a `.npy` array",
            file: "array.npy",
            seeds: |_| {
                let mut rng = SplitMix64::new(1);
                let arrays = [
                    ("float32", vec![3, 4]),
                    ("uint8", vec![2, 4, 4, 3]),
                    ("int32", vec![5]),
                    ("float32", vec![]),
                ];
                arrays
                    .iter()
                    .map(|(dtype, shape)| npy_file(dtype, shape, &mut rng))
                    .collect()
            },
            read: |case| {
                let path = case.join("array.npy");
                crate::npy::decode(&std::fs::read(&path)?, &path.display().to_string()).map(drop)
            },
            names: |_| "array.npy".into(),
            rewrites_case: false,
        },
        Target {
            name: "kitchen-relay",
            what: "the kitchen relay arrays (observations)",
            file: "observations_seq.npy",
            seeds: |case| {
                let mut rng = SplitMix64::new(2);
                let (t, n) = (6, 2);
                let mask: Vec<u8> = (0..t * n).flat_map(|_| 1f32.to_le_bytes()).collect();
                let spec = |shape: Vec<i64>| TensorSpec {
                    name: "a".into(),
                    shape,
                    dtype: "float32".into(),
                };
                crate::npy::write(
                    &case.join("actions_seq.npy"),
                    &spec(vec![t, n, 9]),
                    &floats(&mut rng, (t * n * 9) as usize),
                )?;
                crate::npy::write(&case.join("existence_mask.npy"), &spec(vec![t, n]), &mask)?;
                let orders: Vec<u8> = [0f32, 1., 2., 3., 3., 2., 1., 0.]
                    .iter()
                    .flat_map(|v| v.to_le_bytes())
                    .collect();
                crate::npy::write(
                    &case.join("completed_task_ids.npy"),
                    &spec(vec![n, 4]),
                    &orders,
                )?;
                Ok(vec![npy_file("float32", &[t, n, 60], &mut rng)?])
            },
            read: |case| crate::data::kitchen_import::check_relay(case),
            names: |case| case.display().to_string(),
            rewrites_case: false,
        },
        Target {
            name: "safetensors",
            what: "a safetensors file",
            file: "checkpoint.safetensors",
            seeds: |case| Ok(vec![checkpoint_files(case)?.0]),
            read: |case| {
                let tensors =
                    crate::safetensors::Tensors::read(&case.join("checkpoint.safetensors"))?;
                let names: Vec<String> = tensors.names().map(String::from).collect();
                for name in names {
                    tensors.get(&name)?;
                }
                Ok(())
            },
            names: |_| "checkpoint.safetensors".into(),
            rewrites_case: false,
        },
        Target {
            name: "checkpoint-sidecar",
            what: "a checkpoint's `checkpoint.json` sidecar",
            file: "checkpoint.json",
            seeds: |case| Ok(vec![checkpoint_files(case)?.1]),
            read: |case| checkpoint::load(case, SHAPE_KEY).map(drop),
            names: |case| case.display().to_string(),
            rewrites_case: false,
        },
        Target {
            name: "checkpoint-arrays",
            what: "a checkpoint's arrays, the sidecar's checksum made to match",
            file: "checkpoint.safetensors",
            seeds: |case| Ok(vec![checkpoint_files(case)?.0]),
            read: |case| {
                let (tensors, sidecar) = checkpoint::paths(case);
                let mut layout = checkpoint::read_layout(case)?;
                layout.safetensors_sha256 =
                    crate::atomic_file::sha256_hex(&std::fs::read(&tensors)?);
                std::fs::write(&sidecar, serde_json::to_vec_pretty(&layout)?)?;
                checkpoint::load(case, SHAPE_KEY).map(drop)
            },
            names: |_| "checkpoint.safetensors".into(),
            rewrites_case: true,
        },
        Target {
            name: "flax-checkpoint",
            what: "a reference (flax MessagePack) checkpoint, imported",
            file: "reference/checkpoint_0",
            seeds: |case| {
                let set = smallest_id_set()?;
                let saved = case.join("idx");
                let specs = set.state_specs()?;
                let mut rng = SplitMix64::new(3);
                let arrays = state_arrays(specs, 7, &mut rng);
                checkpoint::save(&saved, &set.shape.key(), 7, set.num_params, specs, &arrays)?;
                let written = flax_checkpoint::export(&saved, &case.join("exported"))?;
                std::fs::create_dir_all(case.join("reference"))?;
                Ok(vec![std::fs::read(written)?])
            },
            read: |case| {
                let set = smallest_id_set()?;
                let out = case.join("imported");
                let _ = std::fs::remove_dir_all(&out);
                flax_checkpoint::import(&case.join("reference"), set, &out).map(drop)
            },
            names: |_| "checkpoint_0".into(),
            rewrites_case: false,
        },
        Target {
            name: "store-index",
            what: "a dataset's `index.json`, then every episode loaded",
            file: "data/index.json",
            seeds: |case| store_file(case, "data/index.json"),
            read: read_store,
            names: |case| case.join("data").display().to_string(),
            rewrites_case: false,
        },
        Target {
            name: "store-meta",
            what: "an episode's `meta.json`, then the dataset resumed and loaded",
            file: "data/episodes/000001/meta.json",
            seeds: |case| store_file(case, "data/episodes/000001/meta.json"),
            read: |case| {
                let (store, _) = Store::open(&case.join("data"))?;
                store.written()?;
                read_store(case)
            },
            names: |case| case.join("data").display().to_string(),
            rewrites_case: false,
        },
        Target {
            name: "store-frames",
            what: "an episode's compressed frames (`pixels.npy.zst`)",
            file: "data/episodes/000000/pixels.npy.zst",
            seeds: |case| store_file(case, "data/episodes/000000/pixels.npy.zst"),
            read: read_store,
            names: |_| "pixels.npy.zst".into(),
            rewrites_case: false,
        },
        Target {
            name: "store-arrays",
            what: "an episode's `actions.npy`, the index's checksum made to match",
            file: "data/episodes/000000/actions.npy",
            seeds: |case| store_file(case, "data/episodes/000000/actions.npy"),
            read: |case| {
                let actions = std::fs::read(case.join("data/episodes/000000/actions.npy"))?;
                match_first_episodes_checksum(case, "actions.npy", &actions)?;
                read_store(case)
            },
            names: |_| "000000".into(),
            rewrites_case: true,
        },
        Target {
            name: "store-shapes",
            what: "an episode array of any dtype and shape, the index's checksum made to match",
            file: "array.desc",
            seeds: |case| {
                small_store(case)?;
                // actions.npy as written: float32 (3, 2); success.npy: uint8 (4,).
                Ok(vec![vec![0, 0, 2, 3, 2, 7], vec![4, 1, 1, 4, 1]])
            },
            read: |case| {
                let description = std::fs::read(case.join("array.desc"))?;
                let (file, spec, data) = described_array(&description);
                let mut written = crate::npy::encode(&spec, &data)?;
                match_first_episodes_checksum(case, file, &written)?;
                let on_disk = case.join("data/episodes/000000").join(file);
                if file == "pixels.npy" {
                    written = crate::data::compressed::compress(&written)?;
                    std::fs::write(crate::data::compressed::compressed_path(&on_disk), written)?;
                } else {
                    std::fs::write(on_disk, written)?;
                }
                read_store(case)
            },
            names: |_| "000000".into(),
            rewrites_case: true,
        },
        Target {
            name: "compile-cache",
            what: "a compile-cache entry (header and payload checks)",
            file: "entry.pjrt",
            seeds: |case| {
                let (key, entry) = compile_cache_entry(case)?;
                std::fs::write(case.join("key"), key)?;
                Ok(vec![entry])
            },
            read: |case| {
                let key: [u8; 32] = (std::fs::read(case.join("key"))?.try_into())
                    .map_err(|_| anyhow::anyhow!("key: not 32 bytes"))?;
                let entry = std::fs::read(case.join("entry.pjrt"))?;
                match crate::compile_cache::read_entry(&entry, &key) {
                    Some(_) => Ok(()),
                    None => bail!("entry.pjrt: refused; compiled again"),
                }
            },
            names: |_| "entry.pjrt".into(),
            rewrites_case: false,
        },
        Target {
            name: "rates",
            what: "`idx plan`'s measured rates (`rates.json`)",
            file: "rates.json",
            seeds: |_| {
                let rates = serde_json::json!({
                    "cpu, 2 threads": {
                        "env-step point_mass 84 fast": 1650.5,
                        "train-step id-84": 0.0123,
                        "graph-memory id-84 train_step": 1.5e8,
                        "env-memory point_mass 84": -1.0
                    }
                });
                Ok(vec![serde_json::to_vec_pretty(&rates)?])
            },
            read: |case| crate::plan::rates::read_rates(&case.join("rates.json")).map(drop),
            names: |_| "rates.json".into(),
            rewrites_case: false,
        },
        Target {
            name: "head-widths",
            what: "the finetuning head-width table (`head_widths.json`)",
            file: "head_widths.json",
            seeds: |_| {
                let table = serde_json::json!({
                    "cpu head-id-48": {"seconds_per_head_step": {"1": 0.004, "4": 0.0021, "16": 0.0019}}
                });
                Ok(vec![serde_json::to_vec_pretty(&table)?])
            },
            read: |case| {
                crate::run::heads::read_head_widths(&case.join("head_widths.json")).map(drop)
            },
            names: |_| "head_widths.json".into(),
            rewrites_case: false,
        },
    ]
}

/// The shape key the checkpoint targets write and expect.
const SHAPE_KEY: &str = "fuzz-8-2";

fn repository_dir(name: &str) -> Result<PathBuf> {
    crate::project_files::locate(name).with_context(|| format!("no {name}/ in the project"))
}

/// Every YAML file of a repository directory.
fn repository_files(name: &str) -> Result<Vec<Vec<u8>>> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(repository_dir(name)?)?
        .map(|e| e.map(|e| e.path()))
        .collect::<std::io::Result<_>>()?;
    paths.retain(|p| p.extension().is_some_and(|e| e == "yaml"));
    paths.sort();
    paths.iter().map(|p| Ok(std::fs::read(p)?)).collect()
}

fn copy_dir(from: &Path, to: &Path) -> Result<()> {
    std::fs::create_dir_all(to)?;
    for entry in std::fs::read_dir(from)? {
        let path = entry?.path();
        if path.is_file() {
            std::fs::copy(&path, to.join(path.file_name().expect("a file has a name")))?;
        }
    }
    Ok(())
}

/// The key of the override in the case, as its refusal must name it (the whole text where it
/// has no `=`).
fn override_key(case: &Path) -> String {
    let Ok(text) = String::from_utf8(std::fs::read(case.join("override.txt")).unwrap_or_default())
    else {
        // The shell hands clap bytes; this harness reads them from the file.
        return "override.txt".into();
    };
    match text.split_once('=') {
        Some((key, _)) if !key.trim().is_empty() => key.trim().to_string(),
        // An empty or keyless override: the refusal must say what the form is.
        _ if text.trim().is_empty() => "KEY=VALUE".into(),
        _ => text.trim().to_string(),
    }
}

fn floats(rng: &mut SplitMix64, n: usize) -> Vec<u8> {
    (0..n)
        .flat_map(|_| (rng.uniform() * 2.0 - 1.0).to_le_bytes())
        .collect()
}

fn spec_bytes(spec: &TensorSpec, rng: &mut SplitMix64) -> Vec<u8> {
    let n: i64 = spec.shape.iter().product();
    match spec.dtype.as_str() {
        "float32" => floats(rng, n as usize),
        "uint8" => (0..n).map(|_| rng.next_u64() as u8).collect(),
        _ => (0..n)
            .flat_map(|_| (rng.next_u64() as u32 % 7).to_le_bytes())
            .collect(),
    }
}

/// A learner state of `specs` at `step`: random values, the `step` array saying `step`.
fn state_arrays(specs: &[TensorSpec], step: i32, rng: &mut SplitMix64) -> Vec<Vec<u8>> {
    (specs.iter())
        .map(|s| match s.name.as_str() {
            "step" => step.to_le_bytes().to_vec(),
            _ => spec_bytes(s, rng),
        })
        .collect()
}

fn npy_file(dtype: &str, shape: &[i64], rng: &mut SplitMix64) -> Result<Vec<u8>> {
    let spec = TensorSpec {
        name: "a".into(),
        shape: shape.to_vec(),
        dtype: dtype.into(),
    };
    crate::npy::encode(&spec, &spec_bytes(&spec, rng))
}

/// A checkpoint of three arrays written by `checkpoint::save`: its two files' bytes.
fn checkpoint_files(case: &Path) -> Result<(Vec<u8>, Vec<u8>)> {
    let spec = |name: &str, shape: Vec<i64>, dtype: &str| TensorSpec {
        name: name.into(),
        shape,
        dtype: dtype.into(),
    };
    let specs = [
        spec("params/encoder/kernel", vec![3, 3, 3, 8], "float32"),
        spec("params/head/bias", vec![2], "float32"),
        spec("step", vec![], "int32"),
    ];
    let mut rng = SplitMix64::new(4);
    let arrays = state_arrays(&specs, 12, &mut rng);
    checkpoint::save(case, SHAPE_KEY, 12, 2, &specs, &arrays)?;
    let (tensors, sidecar) = checkpoint::paths(case);
    Ok((std::fs::read(tensors)?, std::fs::read(sidecar)?))
}

/// The `id` shape set of the exported graphs with the fewest parameters (read once).
fn smallest_id_set() -> Result<&'static ShapeSet> {
    static SET: OnceLock<std::result::Result<ShapeSet, String>> = OnceLock::new();
    let set = SET.get_or_init(|| {
        let artifacts = Artifacts::open(&Artifacts::default_dir()).map_err(|e| format!("{e:#}"))?;
        (artifacts.manifest.shape_sets.into_values())
            .filter(|s| s.shape.objective == "id")
            .min_by_key(|s| s.param_counts.values().sum::<u64>())
            .ok_or_else(|| "the exported graphs have no id shape set".to_string())
    });
    set.as_ref().map_err(|e| anyhow::anyhow!("{e}"))
}

/// A finished two-episode dataset in `case/data`, written by `Store`, frames compressed.
fn small_store(case: &Path) -> Result<PathBuf> {
    let dir = case.join("data");
    let info = DatasetInfo {
        format: FORMAT,
        env: "point_mass".into(),
        image_size: 8,
        action_dim: 2,
        state_dim: 4,
        target_dim: 2,
        episodes: 2,
        plan_hash: "0".repeat(64),
        rendered: None,
    };
    let store = Store::create(&dir, info)?;
    let mut rng = SplitMix64::new(5);
    for id in 0..2 {
        let t = 3 + id;
        let episode = Episode {
            image_size: 8,
            action_dim: 2,
            target_dim: 2,
            state_dim: 4,
            frames: (0..(t + 1) * 8 * 8 * 3).map(|i| (i % 17) as u8).collect(),
            actions: (0..t * 2).map(|_| rng.uniform()).collect(),
            targets: (0..(t + 1) * 2).map(|_| rng.uniform()).collect(),
            states: (0..(t + 1) * 4).map(|_| rng.uniform()).collect(),
            successes: (0..=t).map(|i| i == t).collect(),
        };
        store.write(id, id as u64, &[0.1, -0.2], 40 + id as u64, &episode)?;
    }
    store.finish()?;
    Ok(dir)
}

/// Seeds a two-episode dataset in `case/data` and returns `file` (relative to `case`) of it.
fn store_file(case: &Path, file: &str) -> Result<Vec<Vec<u8>>> {
    small_store(case)?;
    Ok(vec![std::fs::read(case.join(file))?])
}

/// Sets the index's checksum of the first episode's `file` to that of `bytes` (its `.npy`
/// contents), so that the checks behind the checksum are reached.
fn match_first_episodes_checksum(case: &Path, file: &str, bytes: &[u8]) -> Result<()> {
    let path = case.join("data/index.json");
    let mut index: serde_json::Value = serde_json::from_slice(&std::fs::read(&path)?)?;
    index["episodes"][0]["sha256"][file] = crate::atomic_file::sha256_hex(bytes).into();
    std::fs::write(&path, serde_json::to_vec_pretty(&index)?)?;
    Ok(())
}

/// Opens and loads the dataset, then reads every frame and row as the samplers do: what a store
/// accepts must be usable.
fn read_store(case: &Path) -> Result<()> {
    let (store, index) = Store::open(&case.join("data"))?;
    for episode in store.load_all(&index.episodes)? {
        for t in 0..=episode.len() {
            std::hint::black_box(episode.frame(t));
            std::hint::black_box(&episode.states[t * episode.state_dim..][..episode.state_dim]);
            std::hint::black_box(&episode.targets[t * episode.target_dim..][..episode.target_dim]);
            std::hint::black_box(episode.successes[t]);
        }
    }
    Ok(())
}

/// A real compile-cache entry (the smallest exported graph, compiled on the CPU) and its key.
fn compile_cache_entry(case: &Path) -> Result<(Vec<u8>, Vec<u8>)> {
    let mut artifacts = Artifacts::open(&Artifacts::default_dir())?;
    let cache = crate::compile_cache::CompileCache::at(case.join("cache"));
    artifacts.cache = cache.clone();
    let set = smallest_id_set()?;
    let client = crate::runtime::Client::open(crate::runtime::Device::Cpu)?;
    artifacts.compile(&client, set, "encode")?;
    let entry =
        (cache.entry_paths()?.into_iter().next()).context("compiling wrote no cache entry")?;
    let bytes = std::fs::read(&entry)?;
    Ok((bytes[8..40].to_vec(), bytes))
}

/// The array a `store-shapes` input describes: which episode file (byte 0), the dtype (byte 1),
/// the rank (byte 2, 0 to 4), that many dimensions (each 0 to 11), then data bytes repeated to
/// fill it.
fn described_array(d: &[u8]) -> (&'static str, TensorSpec, Vec<u8>) {
    const FILES: [&str; 5] = [
        "actions.npy",
        "states.npy",
        "targets.npy",
        "pixels.npy",
        "success.npy",
    ];
    const DTYPES: [(&str, usize); 4] = [("float32", 4), ("uint8", 1), ("int32", 4), ("uint32", 4)];
    let byte = |i: usize| d.get(i).copied().unwrap_or(0) as usize;
    let file = FILES[byte(0) % FILES.len()];
    let (dtype, item) = DTYPES[byte(1) % DTYPES.len()];
    let rank = byte(2) % 5;
    let shape: Vec<i64> = (0..rank).map(|i| (byte(3 + i) % 12) as i64).collect();
    let size = shape.iter().product::<i64>() as usize * item;
    let fill = d.get(3 + rank..).filter(|f| !f.is_empty()).unwrap_or(&[0]);
    let data = fill.iter().copied().cycle().take(size).collect();
    let spec = TensorSpec {
        name: file.into(),
        shape,
        dtype: dtype.into(),
    };
    (file, spec, data)
}
