//! Safetensors files through Hugging Face's `safetensors` crate: checkpoints, and weights that users
//! bring. The crate validates the header (its length, every tensor's byte range, a data section
//! that the ranges cover exactly); idx adds the file's path to every error and maps dtypes to the
//! manifest's names. A truncated or malformed file is an error naming it, never a panic.

use crate::runtime::TensorSpec;
use anyhow::{anyhow, bail, Context, Result};
use safetensors::tensor::{Dtype, Metadata, SafeTensors, TensorView};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The safetensors dtype of a manifest dtype.
fn dtype_of(dtype: &str) -> Result<Dtype> {
    Ok(match dtype {
        "float32" => Dtype::F32,
        "int32" => Dtype::I32,
        "uint32" => Dtype::U32,
        "uint8" => Dtype::U8,
        other => bail!("no safetensors dtype for {other:?}"),
    })
}

/// The manifest dtype of a safetensors dtype idx reads.
fn manifest_dtype(dtype: Dtype) -> Option<&'static str> {
    Some(match dtype {
        Dtype::F32 => "float32",
        Dtype::I32 => "int32",
        Dtype::U32 => "uint32",
        Dtype::U8 => "uint8",
        _ => return None,
    })
}

/// The whole file: `arrays` laid out as `specs`, and one `(key, value)` in the header's
/// `__metadata__`. One, because the crate writes that map in a `HashMap`'s order, which changes
/// from process to process; with one entry the same arrays give the same bytes.
pub fn encode(specs: &[TensorSpec], arrays: &[Vec<u8>], metadata: (&str, &str)) -> Result<Vec<u8>> {
    let views = specs
        .iter()
        .zip(arrays)
        .map(|(spec, bytes)| {
            let shape = spec.shape.iter().map(|&d| d as usize).collect();
            let view = TensorView::new(dtype_of(&spec.dtype)?, shape, bytes)
                .map_err(|e| anyhow!("{}: {e}", spec.name))?;
            Ok((spec.name.as_str(), view))
        })
        .collect::<Result<Vec<_>>>()?;
    let metadata = HashMap::from([(metadata.0.to_string(), metadata.1.to_string())]);
    safetensors::serialize(views, Some(metadata)).map_err(|e| anyhow!("safetensors: {e}"))
}

pub struct Tensors {
    pub path: PathBuf,
    metadata: Metadata,
    /// Every tensor's name, sorted.
    names: Vec<String>,
    bytes: Vec<u8>,
    /// Where the data section starts: after the 8-byte length and the header.
    data_start: usize,
}

impl Tensors {
    /// Parses `bytes`, the contents of `path`.
    pub fn parse(path: &Path, bytes: Vec<u8>) -> Result<Tensors> {
        let (header_len, metadata) = SafeTensors::read_metadata(&bytes).map_err(|e| {
            anyhow!(
                "{}: not a safetensors file, or truncated or corrupt ({e})",
                path.display()
            )
        })?;
        let mut names: Vec<String> = metadata.tensors().into_keys().collect();
        names.sort_unstable();
        Ok(Tensors {
            path: path.to_path_buf(),
            metadata,
            names,
            bytes,
            data_start: 8 + header_len,
        })
    }

    pub fn read(path: &Path) -> Result<Tensors> {
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        Tensors::parse(path, bytes)
    }

    /// Every tensor's name, sorted.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.names.iter().map(String::as_str)
    }

    /// The tensor `name`: its spec (the manifest's dtype names) and raw little-endian bytes.
    pub fn get(&self, name: &str) -> Result<Option<(TensorSpec, &[u8])>> {
        let Some(info) = self.metadata.info(name) else {
            return Ok(None);
        };
        let dtype = manifest_dtype(info.dtype).with_context(|| {
            format!(
                "{}: tensor {name} is {:?}; idx reads F32, I32, U32 and U8",
                self.path.display(),
                info.dtype
            )
        })?;
        let spec = TensorSpec {
            name: name.to_string(),
            shape: info.shape.iter().map(|&d| d as i64).collect(),
            dtype: dtype.into(),
        };
        // The crate checked every range against the data section and the shape's size.
        let (start, end) = info.data_offsets;
        Ok(Some((
            spec,
            &self.bytes[self.data_start + start..self.data_start + end],
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(name: &str, shape: Vec<i64>, dtype: &str) -> TensorSpec {
        TensorSpec {
            name: name.into(),
            shape,
            dtype: dtype.into(),
        }
    }

    #[test]
    fn arrays_come_back_and_damaged_files_are_named() {
        let specs = [spec("b", vec![2], "float32"), spec("a", vec![3], "uint8")];
        let arrays = [
            [1.5f32, -2.0]
                .iter()
                .flat_map(|x| x.to_le_bytes())
                .collect(),
            vec![7, 8, 9],
        ];
        let file = encode(&specs, &arrays, ("k", "v")).unwrap();
        assert_eq!(file, encode(&specs, &arrays, ("k", "v")).unwrap());
        let path = Path::new("weights.safetensors");
        let tensors = Tensors::parse(path, file.clone()).unwrap();
        assert_eq!(tensors.names().collect::<Vec<_>>(), ["a", "b"]);
        let (spec_b, bytes) = tensors.get("b").unwrap().unwrap();
        assert_eq!(
            (spec_b.shape, spec_b.dtype.as_str(), bytes),
            (vec![2], "float32", &arrays[0][..])
        );
        assert!(tensors.get("c").unwrap().is_none());
        for damaged in [&file[..file.len() - 1], &file[..6], &file[..20]] {
            let err = Tensors::parse(path, damaged.to_vec())
                .err()
                .unwrap()
                .to_string();
            assert!(
                err.starts_with("weights.safetensors: not a safetensors file"),
                "{err}"
            );
        }
        let err = encode(&specs, &[vec![0; 3], vec![0; 3]], ("k", "v")).unwrap_err();
        assert!(err.to_string().starts_with("b: "), "{err}");
    }
}
