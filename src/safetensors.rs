//! Reading safetensors files (an 8-byte header length, a JSON header naming each tensor's dtype,
//! shape and byte range, then the bytes): checkpoints, and weights that users bring. A truncated
//! or malformed file is an error naming it, never a panic.

use crate::runtime::TensorSpec;
use anyhow::{bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One tensor's entry in the header.
#[derive(Serialize, Deserialize)]
pub struct TensorInfo {
    pub dtype: String,
    pub shape: Vec<i64>,
    pub data_offsets: [usize; 2],
}

pub struct Tensors {
    pub path: PathBuf,
    header: BTreeMap<String, TensorInfo>,
    bytes: Vec<u8>,
    data_start: usize,
}

impl Tensors {
    /// Parses `bytes`, the contents of `path`.
    pub fn parse(path: &Path, bytes: Vec<u8>) -> Result<Tensors> {
        let fail =
            |why: &str| anyhow::anyhow!("{}: not a safetensors file ({why})", path.display());
        let head: [u8; 8] = bytes
            .get(..8)
            .and_then(|b| b.try_into().ok())
            .ok_or_else(|| fail("shorter than its header length"))?;
        let header_len = u64::from_le_bytes(head) as usize;
        let header_bytes = bytes
            .get(8..8usize.saturating_add(header_len))
            .ok_or_else(|| fail("truncated header"))?;
        let mut raw: BTreeMap<String, serde_json::Value> =
            serde_json::from_slice(header_bytes).map_err(|e| fail(&e.to_string()))?;
        raw.remove("__metadata__");
        let mut header = BTreeMap::new();
        let data_len = bytes.len() - 8 - header_len;
        for (name, value) in raw {
            let info: TensorInfo =
                serde_json::from_value(value).map_err(|e| fail(&format!("{name}: {e}")))?;
            let [start, end] = info.data_offsets;
            ensure!(
                start <= end && end <= data_len,
                "{}: tensor {name} lies at bytes {start}..{end} of {data_len}; the file is truncated \
                 or corrupt",
                path.display()
            );
            header.insert(name, info);
        }
        Ok(Tensors {
            path: path.to_path_buf(),
            header,
            bytes,
            data_start: 8 + header_len,
        })
    }

    pub fn read(path: &Path) -> Result<Tensors> {
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        Tensors::parse(path, bytes)
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.header.keys().map(String::as_str)
    }

    /// The tensor `name`: its spec (the manifest's dtype names) and raw little-endian bytes.
    pub fn get(&self, name: &str) -> Result<Option<(TensorSpec, &[u8])>> {
        let Some(info) = self.header.get(name) else {
            return Ok(None);
        };
        let dtype = match info.dtype.as_str() {
            "F32" => "float32",
            "I32" => "int32",
            "U32" => "uint32",
            "U8" => "uint8",
            other => bail!(
                "{}: tensor {name} is {other}; idx reads F32, I32, U32 and U8",
                self.path.display()
            ),
        };
        let spec = TensorSpec {
            name: name.to_string(),
            shape: info.shape.clone(),
            dtype: dtype.into(),
        };
        let [start, end] = info.data_offsets;
        let bytes = &self.bytes[self.data_start + start..self.data_start + end];
        let expected = spec.num_elements() * spec.element_type()?.size();
        ensure!(
            bytes.len() == expected,
            "{}: tensor {name} has {} bytes for shape {:?} ({expected} expected)",
            self.path.display(),
            bytes.len(),
            spec.shape
        );
        Ok(Some((spec, bytes)))
    }
}
