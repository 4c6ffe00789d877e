//! Minimal `.npy` (format 1.0) writing, so numpy and jax read idx's arrays directly.

use crate::artifacts::TensorSpec;
use anyhow::{bail, Context, Result};
use std::io::Write;
use std::path::Path;

/// numpy's dtype descriptor for a manifest dtype.
fn descr(dtype: &str) -> Result<&'static str> {
    Ok(match dtype {
        "float32" => "<f4",
        "int32" => "<i4",
        "uint32" => "<u4",
        "uint8" => "|u1",
        other => bail!("no .npy descriptor for dtype {other:?}"),
    })
}

/// Writes `bytes` (little-endian, C order) as an array of `spec`'s shape and dtype.
pub fn write(path: &Path, spec: &TensorSpec, bytes: &[u8]) -> Result<()> {
    let shape: Vec<String> = spec.shape.iter().map(|d| d.to_string()).collect();
    let shape = match shape.len() {
        1 => format!("({},)", shape[0]),
        _ => format!("({})", shape.join(", ")),
    };
    let mut header = format!(
        "{{'descr': '{}', 'fortran_order': False, 'shape': {shape}, }}",
        descr(&spec.dtype)?
    );
    // Magic (6) + version (2) + length (2) + header + newline is padded to a multiple of 64.
    let pad = 64 - (10 + header.len() + 1) % 64;
    header.push_str(&" ".repeat(pad % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + bytes.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(bytes);
    let mut file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    file.write_all(&out)
        .with_context(|| format!("writing {}", path.display()))
}
