//! The exported graphs on disk: `artifacts/manifest.json` and the modules it names.
//!
//! The manifest is the one source of truth for every graph's flat inputs, outputs, donation and
//! metric names. Rust never hard-codes them; it checks them against what a config asks for.

use crate::atomic_file::hex;
use crate::compile_cache::{CompileCache, Origin};
use crate::project_files::{Found, Part, Source};
pub use crate::runtime::TensorSpec;
use crate::runtime::{Client, Executable};
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

pub const MANIFEST_FORMAT: u32 = 1;
pub const EXPORT_HINT: &str = "run `make export` (it exports every shape that configs/*.yaml and \
     sweeps/*.yaml need; for a config of your own as well: `make export EXTRA_CONFIGS=<config>`)";

#[derive(Debug, Deserialize, Clone)]
pub struct GraphFile {
    pub file: String,
    #[serde(default)]
    pub sha256: Option<String>,
}

#[derive(Debug, Deserialize, Clone)]
pub struct GraphSpec {
    pub files: BTreeMap<String, GraphFile>,
    pub inputs: Vec<TensorSpec>,
    pub outputs: Vec<TensorSpec>,
    pub donated: Vec<usize>,
    pub metrics: Vec<String>,
}

#[derive(Debug, Deserialize, Serialize, Clone, PartialEq, Eq)]
pub struct ShapeKey {
    pub objective: String,
    pub image_size: u32,
    pub action_dim: u32,
    pub target_dim: u32,
    pub state_dim: u32,
    pub nstep: u32,
    pub batch: u32,
    pub infer_batch: u32,
    /// Independent models vmapped side by side: every array gains a leading axis of this size.
    #[serde(default = "one_head")]
    pub heads: u32,
    /// Observations the device-resident dataset holds: the gather's capacity (0 for other sets).
    #[serde(default)]
    pub frames: u32,
    /// The random crop's edge padding in px (0: no crop); the default for sets that never crop.
    #[serde(default = "default_crop_pad")]
    pub crop_pad: u32,
    /// One crop for o and o' (the reference's `single_aug`).
    #[serde(default)]
    pub shared_crop: bool,
}

fn one_head() -> u32 {
    1
}

/// The reference's crop padding; `idx shapes` hands each set's to the exporter.
pub const DEFAULT_CROP_PAD: u32 = 8;

fn default_crop_pad() -> u32 {
    DEFAULT_CROP_PAD
}

impl ShapeKey {
    /// The canonical key string: the directory and manifest key of the exported set.
    pub fn key(&self) -> String {
        let heads = match self.heads {
            0 | 1 => String::new(),
            h => format!("-h{h}"),
        };
        let frames = match self.frames {
            0 => String::new(),
            f => format!("-f{f}"),
        };
        let crop = match (self.crop_pad, self.shared_crop) {
            (DEFAULT_CROP_PAD, false) => String::new(),
            (pad, shared) => format!("-c{pad}{}", if shared { "s" } else { "" }),
        };
        format!(
            "{}-px{}-a{}-t{}-s{}-n{}-b{}-k{}{heads}{frames}{crop}",
            self.objective,
            self.image_size,
            self.action_dim,
            self.target_dim,
            self.state_dim,
            self.nstep,
            self.batch,
            self.infer_batch
        )
    }

    pub fn hash(&self) -> String {
        hex(&Sha256::digest(self.key().as_bytes()))[..16].to_string()
    }
}

#[derive(Debug, Deserialize, Clone)]
pub struct ShapeSet {
    pub shape: ShapeKey,
    pub shape_hash: String,
    pub param_counts: BTreeMap<String, u64>,
    pub num_params: usize,
    pub num_state: usize,
    /// One model's batch; a vmapped set (`heads` > 1) takes them stacked ([`Self::stacked_batch`]).
    pub batch: Vec<TensorSpec>,
    pub graphs: BTreeMap<String, GraphSpec>,
}

impl ShapeSet {
    pub fn graph(&self, name: &str) -> Result<&GraphSpec> {
        self.graphs
            .get(name)
            .with_context(|| format!("shape set {} has no graph {name:?}", self.shape.key()))
    }

    /// The state's arrays in flat order (params, mu, nu, step): train_step's leading inputs.
    pub fn state_specs(&self) -> Result<&[TensorSpec]> {
        Ok(&self.graph("train_step")?.inputs[..self.num_state])
    }

    /// train_step's batch inputs: `batch` with the leading head axis of a vmapped set.
    pub fn stacked_batch(&self) -> Result<Vec<TensorSpec>> {
        let inputs = &self.graph("train_step")?.inputs;
        Ok(inputs[self.num_state..self.num_state + self.batch.len()].to_vec())
    }

    pub fn total_params(&self) -> u64 {
        self.param_counts.values().sum()
    }
}

#[derive(Debug, Deserialize)]
pub struct Manifest {
    pub format: u32,
    pub jax_version: String,
    pub jaxlib_version: String,
    pub stablehlo_version: String,
    pub source_hash: String,
    /// The exporter's files that run graphs rather than define them, left out of `source_hash`
    /// (jax_export/shapes.py's `NOT_GRAPH_SOURCES`, recorded here so the list lives in one place).
    #[serde(default)]
    pub unhashed_sources: Vec<String>,
    /// Per device, jax's own serialized compile options, so PJRT compiles as jax.jit does.
    #[serde(default)]
    pub compile_options: BTreeMap<String, String>,
    pub shape_sets: BTreeMap<String, ShapeSet>,
}

/// The artifact directory and its parsed manifest.
pub struct Artifacts {
    pub dir: PathBuf,
    pub manifest: Manifest,
    /// Executables compiled so far, by (client, shape set, graph): a run compiles each graph once.
    compiled: Mutex<HashMap<(usize, String, String), Arc<Executable>>>,
    /// Executables compiled in earlier processes ($IDX_CACHE).
    pub cache: CompileCache,
    /// How many graphs this process compiled, loaded from the cache, or recompiled over a bad entry.
    origins: Mutex<BTreeMap<Origin, usize>>,
}

impl Artifacts {
    /// Opens `dir/manifest.json`, and refuses it when the exporter's sources have changed since.
    pub fn open(dir: &Path) -> Result<Artifacts> {
        let path = dir.join("manifest.json");
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("no exported graphs at {}: {EXPORT_HINT}", path.display()))?;
        let manifest: Manifest = serde_json::from_str(&text).with_context(|| {
            format!("{} is not a valid manifest: {EXPORT_HINT}", path.display())
        })?;
        if manifest.format != MANIFEST_FORMAT {
            bail!(
                "{} has manifest format {}, idx reads format {MANIFEST_FORMAT}: {EXPORT_HINT}",
                path.display(),
                manifest.format
            );
        }
        let artifacts = Artifacts {
            dir: dir.to_path_buf(),
            manifest,
            compiled: Mutex::new(HashMap::new()),
            cache: CompileCache::from_env(),
            origins: Mutex::new(BTreeMap::new()),
        };
        artifacts.check_sources()?;
        Ok(artifacts)
    }

    /// The default artifact directory: `$IDX_ARTIFACTS`, else the installed package's graphs, else
    /// a checkout's `artifacts/`.
    pub fn default_dir() -> PathBuf {
        Self::default_found().path
    }

    /// [`Artifacts::default_dir`], and where it was found.
    pub fn default_found() -> Found {
        if let Some(dir) = std::env::var_os("IDX_ARTIFACTS") {
            return Found {
                path: PathBuf::from(dir),
                source: Source::Env("IDX_ARTIFACTS"),
            };
        }
        let part = Part {
            env: None,
            package: Some("share/artifacts/manifest.json"),
            checkout: Some("artifacts/manifest.json"),
        };
        let found = part.find().unwrap_or_else(|_| Found {
            path: PathBuf::from("artifacts/manifest.json"),
            source: Source::Checkout,
        });
        Found {
            path: found
                .path
                .parent()
                .map_or_else(PathBuf::new, Path::to_path_buf),
            source: found.source,
        }
    }

    /// Where the `jax_export/` sources are present, their hash must be the one exported.
    fn check_sources(&self) -> Result<()> {
        let Some(sources) = self.sources_dir() else {
            return Ok(());
        };
        let current = source_hash(&sources, &self.manifest.unhashed_sources)?;
        if current != self.manifest.source_hash {
            bail!(
                "exported graphs in {} are stale: {} changed since they were exported \
                 (source hash {} != manifest's {}): {EXPORT_HINT}",
                self.dir.display(),
                sources.display(),
                &current[..12],
                &self.manifest.source_hash[..12.min(self.manifest.source_hash.len())]
            );
        }
        Ok(())
    }

    fn sources_dir(&self) -> Option<PathBuf> {
        let beside = self.dir.parent().map(|p| p.join("jax_export"));
        beside.filter(|p| p.join("export.py").exists())
    }

    /// The shape set a config needs, or an error saying how to export it.
    pub fn shape_set(&self, key: &ShapeKey) -> Result<&ShapeSet> {
        let set = self.manifest.shape_sets.get(&key.key()).with_context(|| {
            format!(
                "the graph {} was not exported to {}: {EXPORT_HINT}",
                key.key(),
                self.dir.display()
            )
        })?;
        if set.shape_hash != key.hash() || &set.shape != key {
            bail!(
                "the manifest entry for {} has a stale shape hash: {EXPORT_HINT}",
                key.key()
            );
        }
        if set.batch != crate::batch_layout::batch_specs(key) {
            bail!(
                "the graphs of {} in {} take another batch layout than this idx defines: {EXPORT_HINT}",
                key.key(),
                self.dir.display()
            );
        }
        Ok(set)
    }

    /// The graph compiled for `client`, compiling it on first use.
    pub fn compile(&self, client: &Client, set: &ShapeSet, graph: &str) -> Result<Arc<Executable>> {
        // The cached executable holds its client alive, so the address cannot be reused meanwhile.
        let key = (
            Arc::as_ptr(&client.inner) as usize,
            set.shape.key(),
            graph.to_string(),
        );
        if let Some(hit) = self.compiled.lock().expect("not poisoned").get(&key) {
            return Ok(hit.clone());
        }
        let executable = Arc::new(self.compile_uncached(client, set, graph)?);
        self.compiled
            .lock()
            .expect("not poisoned")
            .insert(key, executable.clone());
        Ok(executable)
    }

    /// How many graphs this process has compiled, loaded from the compile cache, or recompiled
    /// because their cache entry failed a check.
    pub fn compile_origins(&self) -> BTreeMap<Origin, usize> {
        self.origins.lock().expect("not poisoned").clone()
    }

    /// Reads a graph's module for `device` and compiles it, or loads it from the compile cache.
    fn compile_uncached(&self, client: &Client, set: &ShapeSet, graph: &str) -> Result<Executable> {
        let spec = set.graph(graph)?;
        let file = spec.files.get(client.device.name()).with_context(|| {
            format!(
                "{}/{graph} was not exported for {}: {EXPORT_HINT}",
                set.shape.key(),
                client.device.name()
            )
        })?;
        let path = self.dir.join(&file.file);
        let module = std::fs::read(&path)
            .with_context(|| format!("missing artifact {}: {EXPORT_HINT}", path.display()))?;
        if let Some(expected) = &file.sha256 {
            let actual = hex(&Sha256::digest(&module));
            if &actual != expected {
                bail!(
                    "artifact {} does not match its manifest checksum: {EXPORT_HINT}",
                    path.display()
                );
            }
        }
        let options = match self.manifest.compile_options.get(client.device.name()) {
            Some(file) => {
                let path = self.dir.join(file);
                Some(
                    std::fs::read(&path)
                        .with_context(|| format!("missing {}: {EXPORT_HINT}", path.display()))?,
                )
            }
            None => None,
        };
        let (executable, origin) = self
            .cache
            .compile(
                client,
                &module,
                &format!("{}/{graph}", set.shape.key()),
                options.as_deref(),
            )
            .with_context(|| format!("compiling {}", path.display()))?;
        *self
            .origins
            .lock()
            .expect("not poisoned")
            .entry(origin)
            .or_default() += 1;
        if executable.num_outputs != spec.outputs.len() {
            bail!(
                "{} has {} outputs, the manifest says {}: {EXPORT_HINT}",
                path.display(),
                executable.num_outputs,
                spec.outputs.len()
            );
        }
        Ok(executable)
    }
}

/// sha256 over `*.py` under `root` (tests and the `unhashed` file names excluded), in sorted
/// relative-path order: the same bytes jax_export/shapes.py hashes.
pub fn source_hash(root: &Path, unhashed: &[String]) -> Result<String> {
    let mut files = Vec::new();
    collect_py(root, root, unhashed, &mut files)?;
    files.sort();
    let mut digest = Sha256::new();
    for relative in files {
        let bytes =
            std::fs::read(root.join(&relative)).with_context(|| format!("reading {relative}"))?;
        digest.update(relative.as_bytes());
        digest.update([0]);
        digest.update(&bytes);
        digest.update([0]);
    }
    Ok(hex(&digest.finalize()))
}

fn collect_py(root: &Path, dir: &Path, unhashed: &[String], out: &mut Vec<String>) -> Result<()> {
    for entry in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let path = entry?.path();
        let name = path
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .to_string();
        if path.is_dir() {
            if name != "__pycache__" {
                collect_py(root, &path, unhashed, out)?;
            }
        } else if name.ends_with(".py") && !name.starts_with("test_") && !unhashed.contains(&name) {
            let relative = path.strip_prefix(root).expect("under root");
            out.push(relative.to_string_lossy().replace('\\', "/"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_name_only_what_differs_from_the_defaults() {
        let base = ShapeKey {
            objective: "id".into(),
            image_size: 48,
            action_dim: 2,
            target_dim: 2,
            state_dim: 0,
            nstep: 1,
            batch: 64,
            infer_batch: 10,
            heads: 1,
            frames: 0,
            crop_pad: DEFAULT_CROP_PAD,
            shared_crop: false,
        };
        assert_eq!(base.key(), "id-px48-a2-t2-s0-n1-b64-k10");
        let with = |f: fn(&mut ShapeKey)| {
            let mut key = base.clone();
            f(&mut key);
            key.key()
        };
        assert_eq!(with(|k| k.heads = 4), "id-px48-a2-t2-s0-n1-b64-k10-h4");
        assert_eq!(with(|k| k.frames = 6), "id-px48-a2-t2-s0-n1-b64-k10-f6");
        assert_eq!(with(|k| k.crop_pad = 4), "id-px48-a2-t2-s0-n1-b64-k10-c4");
        assert_eq!(
            with(|k| k.shared_crop = true),
            "id-px48-a2-t2-s0-n1-b64-k10-c8s"
        );
        assert_eq!(base.hash().len(), 16);
    }
}
