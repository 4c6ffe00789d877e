//! A sweep file: grids of axes over base configs, resolved into one run config per grid point.
//!
//! ```yaml
//! name: smoke
//! grids:
//!   - base: [../configs/smoke.yaml]      # relative to the sweep file; the grid runs per base
//!     representation: [id, pixels_aug]   # finetune.representations (and the encoder it needs)
//!     finetune_episodes: [1, 2]          # finetune.episodes (nested subsets of one dataset)
//!     seed: [0, 1]                       # finetune.seeds: which finetuning dataset and head seed
//!     # pretrain_episodes, context (env.finetune_task), nstep, in_distribution,
//!     # pretrain_steps, pretrain_lr (pretrain.steps and pretrain.lr),
//!     # crop (pretrain.crop, e.g. [{pad: 8}, {pad: 0}, {pad: 8, shared: true}])
//!     # probe: {episodes, steps, batch_size, lr}   not an axis: the probes for these runs
//!     set:                               # any dotted config key as an axis, as `--set` takes it
//!       finetune.lr: [1.0e-3, 3.0e-3]    # (applied after the named axes, validated like --set)
//!   - base: [...]                        # another grid, e.g. other sizes for another dataset
//! ```

use crate::config::{Config, CropConfig, Override, Representation};
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    name: String,
    grids: Vec<Grid>,
}

/// Base configs and the axes varied over each; an absent axis keeps the base config's value.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct Grid {
    base: Vec<PathBuf>,
    representation: Option<Vec<Representation>>,
    pretrain_episodes: Option<Vec<usize>>,
    finetune_episodes: Option<Vec<usize>>,
    context: Option<Vec<u32>>,
    seed: Option<Vec<usize>>,
    nstep: Option<Vec<u32>>,
    in_distribution: Option<Vec<bool>>,
    pretrain_steps: Option<Vec<u64>>,
    pretrain_lr: Option<Vec<f32>>,
    crop: Option<Vec<CropConfig>>,
    /// Axes over any dotted config key, e.g. `finetune.lr: [1.0e-3, 3.0e-3]`: each value is set as
    /// `--set key=value` would set it, after the named axes.
    #[serde(default)]
    set: BTreeMap<String, Vec<serde_yaml::Value>>,
    /// Not an axis: the representation probes (a config's `probe` section) for every run here.
    probe: Option<crate::config::ProbeConfig>,
}

/// What a run is, in the terms the report groups by.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunFacts {
    pub id: String,
    /// The base config's `name` and env.
    pub base: String,
    pub env: String,
    /// Whether the env's context can be read from the first frame (door, Meta-World splits), as the
    /// paper's "inferrable"; point mass, pick-place and the kitchen are latent.
    pub inferrable: bool,
    pub representations: Vec<String>,
    pub pretrain_episodes: usize,
    pub finetune_episodes: usize,
    pub context: u32,
    pub seeds: Vec<usize>,
    pub nstep: u32,
    pub in_distribution: bool,
    /// The encoder's pretraining steps and peak lr (0 for a scratch baseline); absent in a
    /// sweep.json written before they were recorded.
    #[serde(default)]
    pub pretrain_steps: u64,
    #[serde(default)]
    pub pretrain_lr: f32,
    #[serde(default)]
    pub crop: CropConfig,
    /// The base config's pretraining lr, before the grid's axes: the point a report holds other
    /// figures at (0 where the base pretrains nothing, or in an older sweep.json).
    #[serde(default)]
    pub base_pretrain_lr: f32,
    /// The values of the grid's `set` axes, as `--set` would take them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub set: Vec<(String, String)>,
}

pub struct PlannedRun {
    pub facts: RunFacts,
    pub config: Config,
}

pub struct Sweep {
    pub name: String,
    pub path: PathBuf,
    pub runs: Vec<PlannedRun>,
}

impl Sweep {
    pub fn load(path: &Path) -> Result<Sweep> {
        Sweep::load_with(path, &[])
    }

    /// The sweep with `--set` overrides applied to each base config before its grid's axes.
    pub fn load_with(path: &Path, overrides: &[Override]) -> Result<Sweep> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let file: SweepFile =
            serde_yaml::from_str(&text).map_err(|e| crate::config::yaml_error(path, e))?;
        // Errors name the line of the key within its grid (the i-th `- ` item under `grids:`).
        let fail = |grid: usize, key: &str, why: &str| -> anyhow::Error {
            anyhow::anyhow!(
                "{}:{}: `grids[{grid}].{key}` {why}",
                path.display(),
                grid_line(&text, grid, key)
            )
        };
        if file.grids.is_empty() {
            bail!(
                "{}: `grids` is empty; give at least one grid",
                path.display()
            );
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut runs = Vec::new();
        for (g, grid) in file.grids.iter().enumerate() {
            if grid.base.is_empty() {
                return Err(fail(g, "base", "is empty; name at least one config"));
            }
            let axes = [
                ("representation", problem(grid.representation.as_deref())),
                (
                    "pretrain_episodes",
                    problem(grid.pretrain_episodes.as_deref()),
                ),
                (
                    "finetune_episodes",
                    problem(grid.finetune_episodes.as_deref()),
                ),
                ("context", problem(grid.context.as_deref())),
                ("seed", problem(grid.seed.as_deref())),
                ("nstep", problem(grid.nstep.as_deref())),
                ("in_distribution", problem(grid.in_distribution.as_deref())),
                ("pretrain_steps", problem(grid.pretrain_steps.as_deref())),
                ("pretrain_lr", problem(grid.pretrain_lr.as_deref())),
                ("crop", problem(grid.crop.as_deref())),
            ];
            if let Some((axis, Some(why))) = axes.into_iter().find(|(_, p)| p.is_some()) {
                return Err(fail(g, axis, why));
            }
            for (key, values) in &grid.set {
                if !crate::config::is_dotted_key(key) || key == "name" {
                    return Err(fail(
                        g,
                        "set",
                        &format!("has `{key}`, which is not a config key"),
                    ));
                }
                if let Some(why) = problem(Some(values)) {
                    return Err(fail(g, "set", &format!("`{key}` {why}")));
                }
            }
            for base_path in &grid.base {
                let base_path = dir.join(base_path);
                let base = Config::load_with(&base_path, overrides)
                    .with_context(|| format!("{}: base config", path.display()))?;
                for point in grid_points(grid)? {
                    let config = point.apply(&base, grid).with_context(|| {
                        format!("{}: the run {}", path.display(), point.id(&base))
                    })?;
                    let run = point.resolve(&base, config).with_context(|| {
                        format!("{}: the run {}", path.display(), point.id(&base))
                    })?;
                    runs.push(run);
                }
            }
        }
        let mut ids: Vec<&str> = runs.iter().map(|r| r.facts.id.as_str()).collect();
        ids.sort_unstable();
        if let Some(pair) = ids.windows(2).find(|w| w[0] == w[1]) {
            bail!(
                "{}: two runs are both named {}; give the base configs distinct names",
                path.display(),
                pair[0]
            );
        }
        Ok(Sweep {
            name: file.name,
            path: path.to_path_buf(),
            runs,
        })
    }
}

/// The 1-based line of `key` in the `grid`-th item of `grids:`, or of the item itself.
fn grid_line(text: &str, grid: usize, key: &str) -> usize {
    let lines: Vec<&str> = text.lines().collect();
    let start = lines
        .iter()
        .position(|l| l.starts_with("grids:"))
        .unwrap_or(0);
    let items: Vec<usize> = (start + 1..lines.len())
        .filter(|&i| lines[i].trim_start().starts_with("- "))
        .collect();
    let Some(&from) = items.get(grid) else {
        return start + 1;
    };
    let to = items.get(grid + 1).copied().unwrap_or(lines.len());
    let key_line = (from..to).find(|&i| {
        let line = lines[i].trim_start();
        let line = line.strip_prefix("- ").unwrap_or(line);
        line.starts_with(&format!("{key}:"))
    });
    key_line.unwrap_or(from) + 1
}

/// What is wrong with an axis's values, if anything.
fn problem<T: PartialEq>(values: Option<&[T]>) -> Option<&'static str> {
    let values = values?;
    if values.is_empty() {
        return Some("is an empty list; give it values or leave it out");
    }
    let repeats = values
        .iter()
        .enumerate()
        .any(|(i, x)| values[..i].contains(x));
    repeats.then_some("repeats a value")
}

/// One grid point: a value per axis, `None` where the axis is absent.
#[derive(Clone, Default)]
struct Point {
    representation: Option<Representation>,
    pretrain_episodes: Option<usize>,
    finetune_episodes: Option<usize>,
    context: Option<u32>,
    seed: Option<usize>,
    nstep: Option<u32>,
    in_distribution: Option<bool>,
    pretrain_steps: Option<u64>,
    pretrain_lr: Option<f32>,
    crop: Option<CropConfig>,
    /// The `set` axes' values, as overrides in key order.
    set: Vec<Override>,
}

/// Every combination of the grid's values, the last axis varying fastest.
fn grid_points(grid: &Grid) -> Result<Vec<Point>> {
    fn expand<T: Clone>(
        points: Vec<Point>,
        values: &Option<Vec<T>>,
        set: impl Fn(&mut Point, T),
    ) -> Vec<Point> {
        let Some(values) = values else {
            return points;
        };
        points
            .into_iter()
            .flat_map(|p| {
                values
                    .iter()
                    .map(|v| {
                        let mut q = p.clone();
                        set(&mut q, v.clone());
                        q
                    })
                    .collect::<Vec<_>>()
            })
            .collect()
    }
    let mut points = vec![Point::default()];
    points = expand(points, &grid.representation, |p, v| {
        p.representation = Some(v)
    });
    points = expand(points, &grid.pretrain_episodes, |p, v| {
        p.pretrain_episodes = Some(v)
    });
    points = expand(points, &grid.finetune_episodes, |p, v| {
        p.finetune_episodes = Some(v)
    });
    points = expand(points, &grid.context, |p, v| p.context = Some(v));
    points = expand(points, &grid.nstep, |p, v| p.nstep = Some(v));
    points = expand(points, &grid.in_distribution, |p, v| {
        p.in_distribution = Some(v)
    });
    points = expand(points, &grid.pretrain_steps, |p, v| {
        p.pretrain_steps = Some(v)
    });
    points = expand(points, &grid.pretrain_lr, |p, v| p.pretrain_lr = Some(v));
    points = expand(points, &grid.crop, |p, v| p.crop = Some(v));
    for (key, values) in &grid.set {
        let overrides = values
            .iter()
            .map(|value| {
                let text = serde_yaml::to_string(value)?;
                Ok(Override {
                    key: key.clone(),
                    value: text.trim_end().to_string(),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        points = expand(points, &Some(overrides), |p, v| p.set.push(v));
    }
    points = expand(points, &grid.seed, |p, v| p.seed = Some(v));
    Ok(points)
}

impl Point {
    fn id(&self, base: &Config) -> String {
        let mut parts = vec![base.name.clone()];
        if let Some(r) = self.representation {
            parts.push(r.name().to_string());
        }
        if let Some(n) = self.pretrain_episodes {
            parts.push(format!("pt{n}"));
        }
        if let Some(n) = self.finetune_episodes {
            parts.push(format!("ft{n}"));
        }
        if let Some(c) = self.context {
            parts.push(format!("c{c}"));
        }
        if let Some(n) = self.nstep {
            parts.push(format!("n{n}"));
        }
        if let Some(b) = self.in_distribution {
            parts.push(if b { "indist" } else { "ood" }.to_string());
        }
        if let Some(n) = self.pretrain_steps {
            parts.push(format!("steps{n}"));
        }
        if let Some(lr) = self.pretrain_lr {
            parts.push(format!("lr{lr:e}"));
        }
        if let Some(crop) = self.crop {
            parts.push(crop.label());
        }
        let mut id = crate::config::run_name(&parts.join("-"), &self.set);
        if let Some(s) = self.seed {
            id.push_str(&format!("-s{s}"));
        }
        id
    }

    /// The base config with this point's values. Datasets are sized for the whole grid, so that
    /// finetuning sizes are nested subsets of one dataset and every seed's dataset exists.
    fn apply(&self, base: &Config, grid: &Grid) -> Result<Config> {
        let mut config = base.clone();
        config.name = self.id(base);
        if let Some(r) = self.representation {
            let finetune = config.finetune.as_mut().with_context(|| {
                format!(
                    "{}: grid.representation needs a finetune section",
                    base.path.display()
                )
            })?;
            finetune.representations = vec![r];
            match r.encoder() {
                Some(objective) => {
                    let pretrain = config.pretrain.as_mut().with_context(|| {
                        format!(
                            "{}: grid.representation {} needs a pretrain section",
                            base.path.display(),
                            objective.name()
                        )
                    })?;
                    pretrain.objectives = vec![objective];
                }
                None => config.pretrain = None,
            }
        }
        let data = config.data.as_mut().with_context(|| {
            format!(
                "{}: a sweep's base config needs a data section",
                base.path.display()
            )
        })?;
        if let Some(n) = self.pretrain_episodes {
            data.pretrain_episodes = n;
        }
        if let Some(sizes) = &grid.finetune_episodes {
            data.finetune_episodes = data
                .finetune_episodes
                .max(*sizes.iter().max().expect("non-empty"));
        }
        if let Some(seeds) = &grid.seed {
            data.finetune_seeds = data
                .finetune_seeds
                .max(seeds.iter().max().expect("non-empty") + 1);
        }
        if let Some(finetune) = config.finetune.as_mut() {
            if let Some(n) = self.finetune_episodes {
                finetune.episodes = n;
            }
            if let Some(s) = self.seed {
                finetune.seeds = Some(vec![s]);
            }
        }
        if let Some(c) = self.context {
            config.env.finetune_task = c;
        }
        if let (Some(n), Some(pretrain)) = (self.nstep, config.pretrain.as_mut()) {
            pretrain.nsteps = vec![n];
        }
        if let Some(b) = self.in_distribution {
            config.env.in_distribution = b;
        }
        if let Some(pretrain) = config.pretrain.as_mut() {
            if let Some(n) = self.pretrain_steps {
                pretrain.steps = n;
            }
            if let Some(lr) = self.pretrain_lr {
                pretrain.lr = lr;
            }
            if let Some(crop) = self.crop {
                pretrain.crop = crop;
            }
        }
        if grid.probe.is_some() {
            config.probe = grid.probe.clone();
        }
        if !self.set.is_empty() {
            let text = serde_yaml::to_string(&config)?;
            let merged = crate::config::apply_overrides(&text, &base.path, &self.set)?;
            let path = config.path.clone();
            config = serde_yaml::from_str(&merged)?;
            config.path = path;
        }
        // Probes read pretrained encoders; a scratch baseline's run has none.
        if config.pretrain.is_none() {
            config.probe = None;
        }
        Ok(config)
    }

    /// Validates the run's config as if it were a file of its own, and records its facts.
    fn resolve(&self, base: &Config, config: Config) -> Result<PlannedRun> {
        let text = serde_yaml::to_string(&config)?;
        let as_set = PathBuf::from(format!("{} (as the sweep sets it)", base.path.display()));
        let mut config = Config::parse(&text, &as_set)?;
        config.path = base.path.clone();
        let finetune = config.finetune.as_ref();
        let data = config.data.as_ref().expect("checked by apply");
        let facts = RunFacts {
            id: config.name.clone(),
            base: base.name.clone(),
            env: format!("{:?}", config.env.name),
            inferrable: config.env.name.context_is_inferrable(),
            representations: finetune
                .map(|f| {
                    f.representations
                        .iter()
                        .map(|&r| r.name().to_string())
                        .collect()
                })
                .unwrap_or_default(),
            pretrain_episodes: data.pretrain_episodes,
            finetune_episodes: finetune.map_or(0, |f| f.episodes),
            context: config.env.finetune_task,
            seeds: config.finetune_seed_indices(),
            nstep: config.pretrain.as_ref().map_or(1, |p| p.nsteps[0]),
            in_distribution: config.env.in_distribution,
            pretrain_steps: config.pretrain.as_ref().map_or(0, |p| p.steps),
            pretrain_lr: config.pretrain.as_ref().map_or(0.0, |p| p.lr),
            crop: config
                .pretrain
                .as_ref()
                .map_or_else(CropConfig::default, |p| p.crop),
            base_pretrain_lr: base.pretrain.as_ref().map_or(0.0, |p| p.lr),
            set: (self.set.iter())
                .map(|o| (o.key.clone(), o.value.clone()))
                .collect(),
        };
        Ok(PlannedRun { facts, config })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sweep_file(grid: &str) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/smoke_sweep.yaml");
        let path = dir.path().join("sweep.yaml");
        let text = format!("name: t\ngrids:\n  - base: [{}]\n{grid}", base.display());
        std::fs::write(&path, text).unwrap();
        (dir, path)
    }

    #[test]
    fn the_grid_is_every_combination_sized_for_the_whole_grid() {
        let (_dir, path) = sweep_file(
            "    representation: [id, pixels_aug]\n    finetune_episodes: [1, 3]\n    seed: [0, 2]\n",
        );
        let sweep = Sweep::load(&path).unwrap();
        assert_eq!(sweep.runs.len(), 8);
        let ids: Vec<&str> = sweep.runs.iter().map(|r| r.facts.id.as_str()).collect();
        assert_eq!(ids[0], "smoke_sweep-id-ft1-s0");
        assert_eq!(ids[7], "smoke_sweep-pixels_aug-ft3-s2");
        for run in &sweep.runs {
            let data = run.config.data.as_ref().unwrap();
            // One finetuning dataset per seed serves every size: the largest, nested.
            assert_eq!(data.finetune_episodes, 3);
            assert_eq!(data.finetune_seeds, 3);
            assert_eq!(run.config.finetune_seed_indices(), run.facts.seeds);
            assert_eq!(run.facts.seeds.len(), 1);
            let pretrains = run.config.pretrain.as_ref().map(|p| p.objectives.clone());
            match run.facts.representations[0].as_str() {
                "id" => assert_eq!(pretrains, Some(vec![crate::config::Objective::Id])),
                _ => assert_eq!(pretrains, None),
            }
        }
    }

    #[test]
    fn steps_lr_and_crop_axes_set_the_encoders_pretraining() {
        let (_dir, path) = sweep_file(
            "    representation: [id]\n    pretrain_steps: [5, 9]\n    pretrain_lr: [1.0e-3]\n    \
             crop: [{pad: 0}, {pad: 8, shared: true}]\n",
        );
        let sweep = Sweep::load(&path).unwrap();
        let ids: Vec<&str> = sweep.runs.iter().map(|r| r.facts.id.as_str()).collect();
        assert_eq!(
            ids,
            [
                "smoke_sweep-id-steps5-lr1e-3-crop0",
                "smoke_sweep-id-steps5-lr1e-3-crop8s",
                "smoke_sweep-id-steps9-lr1e-3-crop0",
                "smoke_sweep-id-steps9-lr1e-3-crop8s",
            ]
        );
        let last = &sweep.runs[3];
        let pretrain = last.config.pretrain.as_ref().unwrap();
        assert_eq!((pretrain.steps, pretrain.lr), (9, 1.0e-3));
        assert!(pretrain.crop.shared);
        assert_eq!(
            (last.facts.pretrain_steps, last.facts.crop),
            (9, pretrain.crop)
        );
        let key = last
            .config
            .pretrain_key(crate::config::Objective::Id)
            .unwrap();
        assert!(key.key().ends_with("-c8s"), "{}", key.key());
    }

    #[test]
    fn any_dotted_key_is_an_axis() {
        let (_dir, path) = sweep_file(
            "    representation: [states]\n    seed: [0, 1]\n    set:\n      \
             finetune.lr: [1.0e-3, 0.01]\n      eval.episodes: [8]\n",
        );
        let sweep = Sweep::load(&path).unwrap();
        let ids: Vec<&str> = sweep.runs.iter().map(|r| r.facts.id.as_str()).collect();
        assert_eq!(
            ids,
            [
                "smoke_sweep-states-eval.episodes=8-finetune.lr=0.001-s0",
                "smoke_sweep-states-eval.episodes=8-finetune.lr=0.001-s1",
                "smoke_sweep-states-eval.episodes=8-finetune.lr=0.01-s0",
                "smoke_sweep-states-eval.episodes=8-finetune.lr=0.01-s1",
            ]
        );
        let last = &sweep.runs[3];
        assert_eq!(last.config.finetune.as_ref().unwrap().lr, 0.01);
        assert_eq!(last.config.eval.episodes, 8);
        assert_eq!(
            last.facts.set,
            [
                ("eval.episodes".to_string(), "8".to_string()),
                ("finetune.lr".to_string(), "0.01".to_string())
            ]
        );

        // Validated as `--set` is: an unknown key, a value of the wrong type, a rule broken.
        for (axis, expected) in [
            ("finetune.lrr: [0.1]", "unknown field `lrr`"),
            ("eval.episodes: [many]", "--set eval.episodes=many"),
            ("eval.episodes: [0]", "eval.episodes"),
        ] {
            let (_dir, path) = sweep_file(&format!("    set:\n      {axis}\n"));
            let err = format!("{:#}", Sweep::load(&path).err().unwrap());
            assert!(err.contains(expected), "{axis}: {err}");
        }
        let (_dir, path) = sweep_file("    set:\n      finetune.lr: []\n");
        let err = format!("{:#}", Sweep::load(&path).err().unwrap());
        assert!(
            err.contains("sweep.yaml:4: `grids[0].set` `finetune.lr` is an empty list"),
            "{err}"
        );
    }

    #[test]
    fn malformed_grids_name_the_line() {
        let (_dir, path) = sweep_file("    representation: [id]\n    seeds: [0, 1]\n");
        let err = format!("{:#}", Sweep::load(&path).err().unwrap());
        assert!(
            err.contains("sweep.yaml:5") && err.contains("seeds"),
            "{err}"
        );

        // The second grid's empty axis is named, with its own line.
        let text = "    representation: [id]\n  - base: [x.yaml]\n    seed: []\n";
        let (_dir, path) = sweep_file(text);
        let err = format!("{:#}", Sweep::load(&path).err().unwrap());
        assert!(
            err.contains("sweep.yaml:6: `grids[1].seed` is an empty list"),
            "{err}"
        );

        let (_dir, path) = sweep_file("    seed: [1, 1]\n");
        let err = format!("{:#}", Sweep::load(&path).err().unwrap());
        assert!(err.contains("`grids[0].seed` repeats a value"), "{err}");

        // A value the base config cannot take fails before anything runs, naming the run.
        let (_dir, path) = sweep_file("    context: [0, 3]\n");
        let err = format!("{:#}", Sweep::load(&path).err().unwrap());
        assert!(
            err.contains("smoke_sweep-c3") && err.contains("env.finetune_task"),
            "{err}"
        );
    }

    #[test]
    fn shipped_sweeps_resolve() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps");
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            let sweep = Sweep::load(&path).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
            assert!(!sweep.runs.is_empty(), "{}", path.display());
        }
    }
}
