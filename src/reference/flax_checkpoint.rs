//! Reference checkpoints, both ways: flax's `checkpoints.save_checkpoint` of a learner's
//! `JointTrainState` (MessagePack, arrays as extension 1) to an idx checkpoint, and back.
//!
//! A reference `TrainState` is `{step, params, opt_state}`; its optimizer, `optax.adamw` with a
//! cosine schedule, keeps `opt_state = ({count, mu, nu}, {}, {count})`. idx's AdamW state is the
//! same numbers (jax_export/optim.py), so parameters, both moments and the step cross over.

use super::msgpack::{self, Value};
use super::names::{self, Learner, ReferenceOnly};
use crate::artifacts::ShapeSet;
use crate::atomic_file::write_atomic;
use crate::checkpoint;
use anyhow::{bail, ensure, Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// flax's MessagePack extension codes (flax/serialization.py).
const EXT_NDARRAY: i8 = 1;
const EXT_NPSCALAR: i8 = 3;

/// The record `idx import-checkpoint` leaves beside the checkpoint: where it came from, and the
/// reference name of every state array.
pub const PROVENANCE: &str = "reference.json";

#[derive(Clone, Debug, PartialEq)]
pub struct FlaxArray {
    pub shape: Vec<i64>,
    pub dtype: String,
    pub data: Vec<u8>,
}

fn ndarray(value: &Value, path: &str) -> Result<Option<FlaxArray>> {
    let bad = || format!("{path}: a malformed flax array");
    Ok(Some(match value {
        Value::Ext(EXT_NDARRAY, payload) => {
            let Value::Array(parts) = msgpack::decode(payload).with_context(bad)? else {
                bail!(bad())
            };
            let [Value::Array(shape), Value::String(dtype), Value::Binary(data)] = parts.as_slice()
            else {
                bail!(bad())
            };
            let shape = shape
                .iter()
                .map(|d| d.as_i64().filter(|n| *n >= 0).with_context(bad))
                .collect::<Result<Vec<_>>>()?;
            FlaxArray {
                shape,
                dtype: dtype.as_str().with_context(bad)?.to_string(),
                data: data.clone(),
            }
        }
        Value::Ext(EXT_NPSCALAR, payload) => {
            let Value::Array(parts) = msgpack::decode(payload).with_context(bad)? else {
                bail!(bad())
            };
            let [Value::String(dtype), Value::Binary(data)] = parts.as_slice() else {
                bail!(bad())
            };
            FlaxArray {
                shape: vec![],
                dtype: dtype.as_str().with_context(bad)?.to_string(),
                data: data.clone(),
            }
        }
        // A step that was never updated is a Python int.
        Value::Integer(v) => FlaxArray {
            shape: vec![],
            dtype: "int32".into(),
            data: (v.as_i64().and_then(|v| i32::try_from(v).ok()))
                .with_context(bad)?
                .to_le_bytes()
                .to_vec(),
        },
        _ => return Ok(None),
    }))
}

fn to_ndarray(array: &FlaxArray) -> Value {
    let shape = array.shape.iter().map(|&d| Value::from(d)).collect();
    let payload = Value::Array(vec![
        Value::Array(shape),
        msgpack::string(&array.dtype),
        Value::Binary(array.data.clone()),
    ]);
    Value::Ext(EXT_NDARRAY, msgpack::encode(&payload))
}

/// Every array of a state dict by its slash-joined path.
fn flatten(value: &Value, path: &str, out: &mut BTreeMap<String, FlaxArray>) -> Result<()> {
    if let Value::Map(entries) = value {
        for (key, child) in entries {
            let key = key
                .as_str()
                .with_context(|| format!("{path}: a map key that is not a string"))?;
            let child_path = if path.is_empty() {
                key.to_string()
            } else {
                format!("{path}/{key}")
            };
            flatten(child, &child_path, out)?;
        }
    } else if let Some(array) = ndarray(value, path)? {
        out.insert(path.to_string(), array);
    }
    Ok(())
}

/// The checkpoint file a reference path names: the file itself, or the highest-numbered
/// `checkpoint_<step>` in it or in its `state/` (the learner's `save_checkpoint(path)` writes
/// `path/state/checkpoint_<step>`).
pub fn find_checkpoint(path: &Path) -> Result<PathBuf> {
    if path.is_file() {
        return Ok(path.to_path_buf());
    }
    let dir = if path.join("state").is_dir() {
        path.join("state")
    } else {
        path.to_path_buf()
    };
    let entries = std::fs::read_dir(&dir).with_context(|| format!("reading {}", dir.display()))?;
    let mut best = None;
    for entry in entries {
        let name = entry?.file_name().to_string_lossy().into_owned();
        if let Some(step) = name
            .strip_prefix("checkpoint_")
            .and_then(|s| s.parse::<u64>().ok())
        {
            if best.as_ref().is_none_or(|(s, _)| step > *s) {
                best = Some((step, dir.join(&name)));
            }
        }
    }
    best.map(|(_, p)| p).with_context(|| {
        format!(
            "no checkpoint_<step> file in {} (the reference's save_checkpoint(path) writes \
             path/state/checkpoint_<step>)",
            dir.display()
        )
    })
}

/// Where one idx state array (`params/…`, `mu/…`, `nu/…`) sits in the reference state dict.
fn reference_path(learner: &Learner, name: &str) -> Result<String> {
    let (part, param) = match name.split_once('/') {
        Some((part @ ("mu" | "nu"), rest)) => (part, format!("params/{rest}")),
        Some(("params", _)) => ("params", name.to_string()),
        _ => bail!("{name:?} is not a parameter or an optimizer moment"),
    };
    let reference = learner.reference_name(&param)?;
    Ok(match part {
        "params" => reference.params_path(),
        moment => format!(
            "{}/opt_state/0/{moment}/{}",
            reference.field, reference.path
        ),
    })
}

fn dtype_bytes(dtype: &str) -> Result<usize> {
    Ok(match dtype {
        "float32" | "int32" | "uint32" => 4,
        other => bail!("dtype {other:?} is not one an idx state holds"),
    })
}

pub struct Imported {
    pub source: PathBuf,
    pub step: u64,
    pub arrays: usize,
    /// Reference arrays no idx array takes (the reference-only fields).
    pub ignored_fields: Vec<String>,
}

/// Why a reference checkpoint does not fit idx's arrays, one line per kind of misfit.
fn misfits(missing: &[String], misshapen: &[String], unmatched: &[&String]) -> Vec<String> {
    let mut problems = Vec::new();
    if !missing.is_empty() {
        problems.push(format!(
            "missing in the reference checkpoint: {}",
            missing.join(", ")
        ));
    }
    if !misshapen.is_empty() {
        problems.push(format!("misshapen: {}", misshapen.join("; ")));
    }
    if !unmatched.is_empty() {
        let names: Vec<&str> = unmatched.iter().map(|s| s.as_str()).collect();
        problems.push(format!(
            "reference arrays no idx array takes: {}",
            names.join(", ")
        ));
    }
    problems
}

/// Reads the reference checkpoint at `reference` into an idx checkpoint of `set` in `out`.
pub fn import(reference: &Path, set: &ShapeSet, out: &Path) -> Result<Imported> {
    let objective = set.shape.objective.as_str();
    let learner = names::learner(objective)?;
    let source = find_checkpoint(reference)?;
    let bytes = std::fs::read(&source).with_context(|| format!("reading {}", source.display()))?;
    let tree = msgpack::decode(&bytes)
        .with_context(|| format!("{} is not a flax MessagePack checkpoint", source.display()))?;
    let mut arrays = BTreeMap::new();
    flatten(&tree, "", &mut arrays).with_context(|| format!("reading {}", source.display()))?;

    let mut steps = BTreeMap::new();
    for field in learner.mapped_fields() {
        let path = format!("{field}/step");
        let step = arrays.get(&path).with_context(|| {
            format!(
                "{}: no {path} (not a {objective} learner state?)",
                source.display()
            )
        })?;
        ensure!(
            step.shape.is_empty() && step.dtype == "int32",
            "{}: {path} is not an int32 scalar",
            source.display()
        );
        let bytes = (step.data.get(..4)).with_context(|| {
            format!(
                "{}: {path} holds {} bytes, not 4",
                source.display(),
                step.data.len()
            )
        })?;
        steps.insert(field, i32::from_le_bytes(bytes.try_into()?));
    }
    let step = *steps
        .values()
        .next()
        .context("a learner state has a field")?;
    ensure!(
        steps.values().all(|&s| s == step) && step >= 0,
        "{}: the sub-networks' steps differ ({steps:?})",
        source.display()
    );

    let specs = set.state_specs()?;
    let (mut data, mut provenance) = (Vec::new(), BTreeMap::new());
    let (mut missing, mut misshapen) = (Vec::new(), Vec::new());
    let mut used = std::collections::BTreeSet::new();
    for spec in specs {
        if spec.name == "step" {
            ensure!(
                spec.dtype == "int32" && spec.shape.is_empty(),
                "step is an int32 scalar"
            );
            data.push(step.to_le_bytes().to_vec());
            continue;
        }
        let path = reference_path(learner, &spec.name)?;
        provenance.insert(spec.name.clone(), path.clone());
        match arrays.get(&path) {
            None => {
                missing.push(format!("{path} (idx {})", spec.name));
                data.push(Vec::new());
            }
            Some(array) => {
                used.insert(path.clone());
                let expected =
                    spec.shape.iter().product::<i64>() as usize * dtype_bytes(&spec.dtype)?;
                if array.shape != spec.shape
                    || array.dtype != spec.dtype
                    || array.data.len() != expected
                {
                    misshapen.push(format!(
                        "{path}: {} {:?}, idx {} wants {} {:?}",
                        array.dtype, array.shape, spec.name, spec.dtype, spec.shape
                    ));
                } else {
                    checkpoint::check_finite(&source, spec, &array.data)
                        .with_context(|| format!("{path} (idx {})", spec.name))?;
                }
                data.push(array.data.clone());
            }
        }
    }
    // Every reference parameter and moment of a field idx fills must be taken exactly once.
    let unmatched: Vec<&String> = arrays
        .keys()
        .filter(|path| {
            learner.mapped_fields().any(|field| {
                ["params/", "opt_state/0/mu/", "opt_state/0/nu/"]
                    .iter()
                    .any(|part| path.starts_with(&format!("{field}/{part}")))
            }) && !used.contains(*path)
        })
        .collect();
    let problems = misfits(&missing, &misshapen, &unmatched);
    ensure!(
        problems.is_empty(),
        "{} does not fit idx's {}:\n  {}",
        source.display(),
        set.shape.key(),
        problems.join("\n  ")
    );
    checkpoint::save(
        out,
        &set.shape.key(),
        step as u64,
        set.num_params,
        specs,
        &data,
    )?;
    let record = serde_json::json!({
        "source": source,
        "source_sha256": crate::atomic_file::sha256_hex(&bytes),
        "shape_key": set.shape.key(),
        "reference_names": provenance,
    });
    write_atomic(&out.join(PROVENANCE), &serde_json::to_vec_pretty(&record)?)?;
    let ignored_fields = learner
        .reference_only
        .iter()
        .filter(|(field, _)| arrays.keys().any(|p| p.starts_with(&format!("{field}/"))))
        .map(|(field, _)| field.to_string())
        .collect();
    Ok(Imported {
        source,
        step: step as u64,
        arrays: specs.len(),
        ignored_fields,
    })
}

/// A nested dict from slash-joined paths, keys sorted as jax sorts a dict's keys.
#[derive(Default)]
struct Trie {
    children: BTreeMap<String, Trie>,
    leaf: Option<Value>,
}

impl Trie {
    fn insert(&mut self, path: &str, value: Value) {
        match path.split_once('/') {
            Some((head, rest)) => self
                .children
                .entry(head.into())
                .or_default()
                .insert(rest, value),
            None => self.children.entry(path.into()).or_default().leaf = Some(value),
        }
    }

    fn into_value(self) -> Value {
        match self.leaf {
            Some(leaf) => leaf,
            None => Value::Map(
                self.children
                    .into_iter()
                    .map(|(k, v)| (msgpack::string(&k), v.into_value()))
                    .collect(),
            ),
        }
    }
}

fn entry(key: &str, value: Value) -> (Value, Value) {
    (msgpack::string(key), value)
}

/// Writes the idx checkpoint in `dir` as the reference learner state that its
/// `restore_checkpoint(out)` loads: `out/state/checkpoint_<step>`.
pub fn export(dir: &Path, out: &Path) -> Result<PathBuf> {
    let layout = checkpoint::read_layout(dir)?;
    let saved = checkpoint::load(dir, &layout.shape_key)?;
    let objective = layout
        .shape_key
        .split('-')
        .next()
        .context("a shape key starts with its objective")?;
    let learner = names::learner(objective)?;
    let step = i32::try_from(saved.layout.step).context("a step beyond int32")?;
    let scalar = |v: i32| {
        to_ndarray(&FlaxArray {
            shape: vec![],
            dtype: "int32".into(),
            data: v.to_le_bytes().to_vec(),
        })
    };
    let mut fields: BTreeMap<&str, [Trie; 3]> = BTreeMap::new();
    for (spec, data) in saved.specs.iter().zip(&saved.arrays) {
        if spec.name == "step" {
            continue;
        }
        let (part, param) = match spec.name.split_once('/') {
            Some(("params", _)) => (0, spec.name.clone()),
            Some(("mu", rest)) => (1, format!("params/{rest}")),
            Some(("nu", rest)) => (2, format!("params/{rest}")),
            _ => bail!("{}: unexpected array {}", dir.display(), spec.name),
        };
        let reference = learner.reference_name(&param)?;
        let array = FlaxArray {
            shape: spec.shape.clone(),
            dtype: spec.dtype.clone(),
            data: data.clone(),
        };
        fields.entry(reference.field).or_default()[part]
            .insert(&reference.path, to_ndarray(&array));
    }
    let mut states = BTreeMap::new();
    for (field, [params, mu, nu]) in fields {
        let adam = Value::Map(vec![
            entry("count", scalar(step)),
            entry("mu", mu.into_value()),
            entry("nu", nu.into_value()),
        ]);
        let opt_state = Value::Map(vec![
            entry("0", adam),
            entry("1", Value::Map(vec![])),
            entry("2", Value::Map(vec![entry("count", scalar(step))])),
        ]);
        let state = Value::Map(vec![
            entry("step", scalar(step)),
            entry("params", params.into_value()),
            entry("opt_state", opt_state),
        ]);
        states.insert(field, state);
    }
    let mut top = Vec::new();
    for field in learner.fields {
        let value = match learner.reference_only.iter().find(|(f, _)| f == field) {
            Some((_, ReferenceOnly::Nil)) => Value::Nil,
            Some((_, ReferenceOnly::CopyOf(source))) => states
                .get(source)
                .cloned()
                .with_context(|| format!("{}: no {source} to copy into {field}", dir.display()))?,
            None => states.get(field).cloned().with_context(|| {
                format!("{}: nothing fills the reference's {field}", dir.display())
            })?,
        };
        top.push(entry(field, value));
    }
    let path = out.join("state").join(format!("checkpoint_{step}"));
    std::fs::create_dir_all(path.parent().expect("has a parent"))
        .with_context(|| format!("creating {}", out.display()))?;
    write_atomic(&path, &msgpack::encode(&Value::Map(top)))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_highest_step_is_found_in_the_learner_path_its_state_dir_or_as_a_file() {
        let dir = tempfile::tempdir().unwrap();
        let state = dir.path().join("state");
        std::fs::create_dir_all(&state).unwrap();
        for name in [
            "checkpoint_9",
            "checkpoint_10",
            "checkpoint_2",
            "checkpoint_x",
            "other",
        ] {
            std::fs::write(state.join(name), b"").unwrap();
        }
        let latest = state.join("checkpoint_10");
        assert_eq!(find_checkpoint(dir.path()).unwrap(), latest);
        assert_eq!(find_checkpoint(&state).unwrap(), latest);
        assert_eq!(
            find_checkpoint(&state.join("checkpoint_2")).unwrap(),
            state.join("checkpoint_2")
        );
        let empty = tempfile::tempdir().unwrap();
        let err = find_checkpoint(empty.path()).unwrap_err().to_string();
        assert!(err.contains("save_checkpoint"), "{err}");
    }

    #[test]
    fn arrays_cross_as_flax_writes_them() {
        let array = FlaxArray {
            shape: vec![2, 3],
            dtype: "float32".into(),
            data: (0..24).collect(),
        };
        let value = to_ndarray(&array);
        // msgpack.packb(((2, 3), "float32", bytes(range(24))), use_bin_type=True)
        let Value::Ext(EXT_NDARRAY, payload) = &value else {
            panic!("{value:?}")
        };
        assert_eq!(&payload[..14], b"\x93\x92\x02\x03\xa7float32\xc4\x18");
        assert_eq!(ndarray(&value, "x").unwrap(), Some(array));
        let scalar = msgpack::encode(&Value::Array(vec![
            msgpack::string("int32"),
            Value::Binary(vec![5, 0, 0, 0]),
        ]));
        let parsed = ndarray(&Value::Ext(EXT_NPSCALAR, scalar), "s")
            .unwrap()
            .unwrap();
        assert!(parsed.shape.is_empty() && parsed.data == [5, 0, 0, 0]);
        assert!(ndarray(&Value::Ext(EXT_NDARRAY, vec![0xc0]), "bad").is_err());
    }
}
