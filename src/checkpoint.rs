//! Checkpoints: a learner's flat state as safetensors, plus a JSON sidecar describing the layout,
//! so Python loads them with `safetensors.numpy.load_file` and knows which arrays are parameters.
//!
//! ```text
//! checkpoint.safetensors   every state array under its manifest name (params/…, mu/…, nu/…, step)
//! checkpoint.json          shape key, step, the flat order, how many leading arrays are params
//! ```
//! Both files are replaced atomically, the safetensors file first; the sidecar names the step and
//! the safetensors file's sha256, so a pair from two different saves is detected.

use crate::artifacts::TensorSpec;
use crate::atomic_file::hex;
use crate::atomic_file::write_atomic;
use anyhow::{ensure, Context, Result};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Layout {
    /// The shape set (`id-px84-a2-…`) whose graphs this state belongs to.
    pub shape_key: String,
    /// Training steps done.
    pub step: u64,
    /// Array names in the graphs' flat order.
    pub order: Vec<String>,
    /// The first `num_params` arrays are the parameters that encode / act take.
    pub num_params: usize,
    pub safetensors_sha256: String,
}

pub struct Checkpoint {
    pub layout: Layout,
    /// Raw little-endian bytes of each array, in `layout.order`.
    pub arrays: Vec<Vec<u8>>,
    pub specs: Vec<TensorSpec>,
}

pub fn paths(dir: &Path) -> (PathBuf, PathBuf) {
    (
        dir.join("checkpoint.safetensors"),
        dir.join("checkpoint.json"),
    )
}

/// Whether `dir` holds a checkpoint.
pub fn exists(dir: &Path) -> bool {
    paths(dir).1.exists()
}

/// Saves `arrays` (laid out as `specs`) as the checkpoint of `step` in `dir`.
pub fn save(
    dir: &Path,
    shape_key: &str,
    step: u64,
    num_params: usize,
    specs: &[TensorSpec],
    arrays: &[Vec<u8>],
) -> Result<()> {
    ensure!(specs.len() == arrays.len(), "one array per spec");
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    // The step is the `step` array and the sidecar's; the header names the shape set.
    let file = crate::safetensors::encode(specs, arrays, ("shape_key", shape_key))?;
    let layout = Layout {
        shape_key: shape_key.into(),
        step,
        order: specs.iter().map(|s| s.name.clone()).collect(),
        num_params,
        safetensors_sha256: hex(&Sha256::digest(&file)),
    };
    let (tensors, sidecar) = paths(dir);
    write_atomic(&tensors, &file)?;
    write_atomic(&sidecar, &serde_json::to_vec_pretty(&layout)?)?;
    Ok(())
}

/// The sidecar of the checkpoint in `dir`.
pub fn read_layout(dir: &Path) -> Result<Layout> {
    let sidecar = paths(dir).1;
    let text = std::fs::read(&sidecar).with_context(|| format!("reading {}", sidecar.display()))?;
    serde_json::from_slice(&text).with_context(|| format!("parsing {}", sidecar.display()))
}

/// Loads the checkpoint in `dir`, checking it against the sidecar and against `expected_key`.
pub fn load(dir: &Path, expected_key: &str) -> Result<Checkpoint> {
    let (tensors, sidecar) = paths(dir);
    let layout = read_layout(dir)?;
    ensure!(
        layout.shape_key == expected_key,
        "{} holds a {} checkpoint, not {expected_key}",
        dir.display(),
        layout.shape_key
    );
    let file = std::fs::read(&tensors).with_context(|| format!("reading {}", tensors.display()))?;
    let actual = hex(&Sha256::digest(&file));
    ensure!(
        actual == layout.safetensors_sha256,
        "{}: checksum mismatch with {} (sha256 {actual}, expected {}); the checkpoint is corrupt",
        tensors.display(),
        sidecar.display(),
        layout.safetensors_sha256
    );
    let file = crate::safetensors::Tensors::parse(&tensors, file)?;
    ensure!(
        layout.num_params <= layout.order.len(),
        "{}: {} parameters of {} arrays",
        sidecar.display(),
        layout.num_params,
        layout.order.len()
    );
    let mut arrays = Vec::new();
    let mut specs = Vec::new();
    for (i, name) in layout.order.iter().enumerate() {
        ensure!(
            !layout.order[..i].contains(name),
            "{}: {name} is listed twice",
            sidecar.display()
        );
        let (spec, bytes) = file
            .get(name)?
            .with_context(|| format!("{}: no tensor {name}", tensors.display()))?;
        check_finite(&tensors, &spec, bytes)?;
        if name == "step" && spec.dtype == "int32" && spec.shape.is_empty() {
            let step = i32::from_le_bytes(bytes.try_into().context("a 4-byte int32")?);
            ensure!(
                u64::try_from(step).ok() == Some(layout.step),
                "{}: the step array says {step}, {} says {}; the pair is from two saves",
                tensors.display(),
                sidecar.display(),
                layout.step
            );
        }
        arrays.push(bytes.to_vec());
        specs.push(spec);
    }
    Ok(Checkpoint {
        layout,
        arrays,
        specs,
    })
}

/// Refuses a float32 array holding a NaN or an infinity: a learner never saves one (a
/// non-finite loss stops training first), so it is damage, or a diverged run's state.
pub fn check_finite(file: &Path, spec: &TensorSpec, bytes: &[u8]) -> Result<()> {
    if spec.dtype != "float32" {
        return Ok(());
    }
    let bad = bytes
        .chunks_exact(4)
        .position(|c| !f32::from_le_bytes(c.try_into().expect("4 bytes")).is_finite());
    if let Some(i) = bad {
        anyhow::bail!(
            "{}: {} holds a non-finite value at flat index {i} (shape {:?}); the file is corrupt \
             or its run diverged",
            file.display(),
            spec.name,
            spec.shape
        );
    }
    Ok(())
}
