//! Trained models from their run directories, for use outside `idx run`: a pretraining stage's
//! frozen encoder (`encode`) and a finetuned policy (the encoder, then its head's `act`), run
//! through idx's own PJRT runtime on any number of inputs, padded to the exported batch. The
//! Python package's `idx.Encoder` and `idx.Policy` are these.
//!
//! A stage directory's `checkpoint.json` names its shape set; a policy's directory is
//! `<run>/finetune/<representation>/seed-<i>`, its encoder found through the run's
//! `pretrain_stages.json`.

use crate::artifacts::{Artifacts, ShapeSet};
use crate::checkpoint;
use crate::config::Representation;
use crate::run::encode_frames;
use crate::runtime::{bytes_of, Buffer, Client, Device};
use crate::train::{load_params, Inference};
use anyhow::{bail, ensure, Context, Result};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The exported graphs and a client, shared by the models opened from them.
#[derive(Clone)]
pub struct Runtime {
    artifacts: Arc<Artifacts>,
    client: Client,
}

impl Runtime {
    /// `artifacts` (default: [`Artifacts::default_dir`]) on `device`.
    pub fn open(artifacts: Option<&Path>, device: Device) -> Result<Runtime> {
        let dir = artifacts.map_or_else(Artifacts::default_dir, Path::to_path_buf);
        Ok(Runtime {
            artifacts: Arc::new(Artifacts::open(&dir)?),
            client: Client::open(device)?,
        })
    }

    /// The shape set a checkpoint in `dir` was trained for.
    fn set_of(&self, dir: &Path) -> Result<&ShapeSet> {
        ensure!(
            checkpoint::exists(dir),
            "{}: no checkpoint.json; expected a finished stage directory",
            dir.display()
        );
        let key = checkpoint::read_layout(dir)?.shape_key;
        let set = self
            .artifacts
            .manifest
            .shape_sets
            .get(&key)
            .with_context(|| {
                format!(
                "{}: its graphs ({key}) are not among the exported ones in {}; export the config \
                 that trained it (`idx export --configs ...`)",
                dir.display(),
                self.artifacts.dir.display()
            )
            })?;
        Ok(set)
    }
}

/// A frozen encoder: `(N, H, W, 3)` uint8 pixels to `(N, features)` float32.
pub struct Encoder {
    encode: Inference,
    params: Vec<Buffer>,
    pub image_size: usize,
    pub features: usize,
    pub dir: PathBuf,
}

impl Encoder {
    /// The encoder of the pretraining stage in `dir` (`<run>/pretrain/id-n1`).
    pub fn open(runtime: &Runtime, dir: &Path) -> Result<Encoder> {
        let set = runtime.set_of(dir)?;
        ensure!(
            set.graphs.contains_key("encode"),
            "{}: a {} checkpoint, which has no encoder (a policy head's? open it as a Policy)",
            dir.display(),
            set.shape.key()
        );
        let encode = Inference::new(&runtime.artifacts, &runtime.client, set, "encode")?;
        let params = load_params(&runtime.client, set, dir)?;
        Ok(Encoder {
            image_size: encode.input.shape[1] as usize,
            features: encode.output_width(),
            encode,
            params,
            dir: dir.to_path_buf(),
        })
    }

    /// Features of `pixels`, stacked uint8 `image_size`² RGB frames, any number of them.
    pub fn encode(&self, pixels: &[u8]) -> Result<Vec<f32>> {
        encode_frames(&self.encode, &self.params, pixels)
    }
}

/// What a policy reads: an encoder's features of pixels, pixels (Pixels+Aug), or states.
pub enum Input {
    Encoded(Box<Encoder>),
    Pixels { image_size: usize },
    States { state_dim: usize },
}

/// A finetuned policy: observations to actions in [-1, 1], dropout off, as idx evaluates it.
pub struct Policy {
    pub input: Input,
    act: Inference,
    params: Vec<Buffer>,
    pub action_dim: usize,
    pub representation: Representation,
}

/// A head trained in a vmapped chunk: its weights are row `index` of the chunk's checkpoint.
#[derive(serde::Deserialize)]
struct HeadPointer {
    chunk: PathBuf,
    index: usize,
}

impl Policy {
    /// The policy in `dir` (`<run>/finetune/<representation>/seed-<i>`); its encoder is the run's
    /// (`pretrain_stages.json`), or the stage directory `encoder` where given.
    pub fn open(runtime: &Runtime, dir: &Path, encoder: Option<&Path>) -> Result<Policy> {
        let name = dir
            .parent()
            .and_then(Path::file_name)
            .and_then(|n| n.to_str())
            .unwrap_or_default();
        let representation = Representation::try_from(name.to_string()).map_err(|e| {
            anyhow::anyhow!(
                "{}: not a policy directory (<run>/finetune/<representation>/seed-<i>): {e}",
                dir.display()
            )
        })?;
        let (set, params) = head_params(runtime, dir)?;
        let act = Inference::new(&runtime.artifacts, &runtime.client, set, "act")?;
        let input = match (representation.encoder(), encoder) {
            (_, Some(stage)) => Input::Encoded(Box::new(Encoder::open(runtime, stage)?)),
            (Some(objective), None) => {
                let stage = encoder_stage(dir, objective.name())?;
                Input::Encoded(Box::new(Encoder::open(runtime, &stage)?))
            }
            (None, None) if representation == Representation::PixelsAug => Input::Pixels {
                image_size: act.input.shape[act.input.shape.len() - 2] as usize,
            },
            (None, None) if representation == Representation::States => Input::States {
                state_dim: act.input.shape[act.input.shape.len() - 1] as usize,
            },
            (None, None) => bail!(
                "{}: a {} policy reads a ResNet on brought weights; pass its stage as encoder",
                dir.display(),
                representation.name()
            ),
        };
        Ok(Policy {
            action_dim: act.output_width(),
            input,
            act,
            params,
            representation,
        })
    }

    /// Actions for `n` observations: uint8 frames for pixel policies, float32 states for the
    /// States baseline, in calls of the exported batch.
    pub fn act(&self, observations: &[u8], n: usize) -> Result<Vec<f32>> {
        let obs: Vec<u8> = match &self.input {
            Input::Encoded(encoder) => bytes_of(&encoder.encode(observations)?).to_vec(),
            _ => observations.to_vec(),
        };
        ensure!(
            n > 0 && obs.len().is_multiple_of(n),
            "{} observation bytes for {n} observations",
            obs.len()
        );
        let row = obs.len() / n;
        let k = self.act.batch();
        let mut out = Vec::with_capacity(n * self.action_dim);
        for chunk in obs.chunks(k * row) {
            let mut input = chunk.to_vec();
            input.resize(k * row, 0);
            let actions = self.act.run(&self.params, &input)?;
            let rows = chunk.len() / row;
            out.extend(
                actions[..rows * self.action_dim]
                    .iter()
                    .map(|a| a.clamp(-1.0, 1.0)),
            );
        }
        Ok(out)
    }
}

/// A head's shape set and parameters: its own checkpoint, or its row of a chunk's.
fn head_params<'a>(runtime: &'a Runtime, dir: &Path) -> Result<(&'a ShapeSet, Vec<Buffer>)> {
    let pointer = dir.join("head.json");
    if !pointer.exists() {
        let set = runtime.set_of(dir)?;
        return Ok((set, load_params(&runtime.client, set, dir)?));
    }
    let text = std::fs::read(&pointer).with_context(|| format!("reading {}", pointer.display()))?;
    let head: HeadPointer = serde_json::from_slice(&text)
        .with_context(|| format!("{}: not a head pointer", pointer.display()))?;
    let chunk = chunk_dir(dir, &head.chunk)?;
    let chunk_set = runtime.set_of(&chunk)?;
    let width = chunk_set.shape.heads as usize;
    ensure!(
        head.index < width,
        "{}: head {} of a chunk of {width}",
        pointer.display(),
        head.index
    );
    let single = crate::artifacts::ShapeKey {
        heads: 1,
        ..chunk_set.shape.clone()
    };
    let set = runtime.artifacts.shape_set(&single)?;
    let saved = checkpoint::load(&chunk, &chunk_set.shape.key())?;
    let specs = &set.state_specs()?[..set.num_params];
    let params = specs
        .iter()
        .zip(&saved.specs)
        .zip(&saved.arrays)
        .map(|((spec, stacked), bytes)| {
            // Every parameter of a vmapped head carries the head axis first.
            ensure!(
                stacked.name == spec.name
                    && stacked.shape.first() == Some(&(width as i64))
                    && stacked.shape[1..] == spec.shape[..],
                "{}: array {} is {:?}, not {width} heads of {:?}",
                chunk.display(),
                stacked.name,
                stacked.shape,
                spec.shape
            );
            let part = bytes.len() / width;
            let row = &bytes[head.index * part..(head.index + 1) * part];
            Ok(runtime
                .client
                .upload(row, spec.element_type()?, &spec.shape)?)
        })
        .collect::<Result<Vec<_>>>()?;
    Ok((set, params))
}

/// A chunk's directory as its heads' pointers name it, which is relative to wherever the run was
/// started: as written, else under the head's run (or its sweep's shared stages) by its last two
/// components (`finetune/<representation>-heads-<key>`).
fn chunk_dir(head_dir: &Path, written: &Path) -> Result<PathBuf> {
    if checkpoint::exists(written) {
        return Ok(written.to_path_buf());
    }
    let parts: Vec<_> = written.components().collect();
    let tail: PathBuf = parts[parts.len().saturating_sub(2)..].iter().collect();
    head_dir
        .ancestors()
        .nth(3)
        .and_then(|run| stage_under(run, &tail))
        .with_context(|| {
            format!(
                "{}: the chunk holding this head's weights ({}) has no checkpoint",
                head_dir.join("head.json").display(),
                written.display()
            )
        })
}

/// The stage `relative` to a run's stage root that holds a checkpoint: the run's own directory, or
/// its sweep's shared one (a sweep's runs live in <sweep>/runs/<id>, its stages in <sweep>/shared).
fn stage_under(run: &Path, relative: &Path) -> Option<PathBuf> {
    let sweep = run.ancestors().nth(2);
    [
        Some(run.join(relative)),
        sweep.map(|s| s.join("shared").join(relative)),
    ]
    .into_iter()
    .flatten()
    .find(|dir| checkpoint::exists(dir))
}

/// The stage directory of the run's `objective` encoder, from `<run>/pretrain_stages.json`: in the
/// run's directory, or a sweep's shared one.
fn encoder_stage(policy_dir: &Path, objective: &str) -> Result<PathBuf> {
    let run = policy_dir
        .ancestors()
        .nth(3)
        .context("a policy directory is <run>/finetune/<representation>/seed-<i>")?;
    let path = run.join(crate::run::PRETRAIN_STAGES);
    let text = std::fs::read(&path).with_context(|| {
        format!(
            "reading {} (to find the policy's encoder); pass the encoder's stage directory",
            path.display()
        )
    })?;
    let stages: std::collections::BTreeMap<String, String> = serde_json::from_slice(&text)
        .with_context(|| format!("{}: not a stage map", path.display()))?;
    let relative = (stages.iter())
        .find(|(name, _)| name.starts_with(&format!("{objective}-n")))
        .map(|(_, relative)| relative)
        .with_context(|| format!("{}: no {objective} encoder", path.display()))?;
    stage_under(run, Path::new(relative)).with_context(|| {
        format!(
            "{}: the {objective} encoder's stage ({relative}) has no checkpoint; pass its \
             stage directory",
            path.display()
        )
    })
}
