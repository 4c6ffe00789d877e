//! Minimal `.npy` (format 1.0) reading and writing, so numpy and jax read idx's arrays directly.

use crate::runtime::TensorSpec;
use anyhow::{bail, ensure, Context, Result};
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

/// The manifest dtype of a numpy descriptor.
fn dtype_of(descr: &str) -> Result<&'static str> {
    Ok(match descr {
        "<f4" => "float32",
        "<i4" => "int32",
        "<u4" => "uint32",
        "|u1" => "uint8",
        "<f8" => "float64",
        "<i8" => "int64",
        "|b1" => "bool",
        other => bail!("unsupported .npy dtype {other:?}"),
    })
}

/// The whole file: header and `bytes` (little-endian, C order) as an array of `spec`'s shape.
pub fn encode(spec: &TensorSpec, bytes: &[u8]) -> Result<Vec<u8>> {
    let expected = spec.num_elements() * spec.element_type()?.size();
    ensure!(
        bytes.len() == expected,
        "{}: {} bytes for shape {:?}, expected {expected}",
        spec.name,
        bytes.len(),
        spec.shape
    );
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
    Ok(out)
}

/// Writes `bytes` as an array of `spec`'s shape and dtype.
pub fn write(path: &Path, spec: &TensorSpec, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, encode(spec, bytes)?)
        .with_context(|| format!("writing {}", path.display()))
}

/// A decoded array: its dtype (manifest spelling), shape and raw data.
#[derive(Debug)]
pub struct Array {
    pub dtype: &'static str,
    pub shape: Vec<usize>,
    pub data: Vec<u8>,
}

/// Parses a whole `.npy` file of the dtypes above, checking that the data has the header's size.
pub fn decode(file: &[u8], name: &str) -> Result<Array> {
    ensure!(
        file.len() >= 10 && &file[..6] == b"\x93NUMPY",
        "{name}: not a .npy file"
    );
    let (header_len, start) = match file[6] {
        1 => (u16::from_le_bytes([file[8], file[9]]) as usize, 10),
        2 | 3 if file.len() >= 12 => (
            u32::from_le_bytes(file[8..12].try_into().unwrap()) as usize,
            12,
        ),
        v => bail!("{name}: unsupported .npy version {v}"),
    };
    let header = file
        .get(start..start + header_len)
        .with_context(|| format!("{name}: truncated .npy header"))?;
    let header = std::str::from_utf8(header).with_context(|| format!("{name}: bad header"))?;
    let field = |key: &str| -> Result<&str> {
        let at = header
            .find(&format!("'{key}':"))
            .with_context(|| format!("{name}: header has no {key:?}"))?;
        Ok(header[at + key.len() + 3..].trim_start())
    };
    ensure!(
        field("fortran_order")?.starts_with("False"),
        "{name}: Fortran order is not supported"
    );
    let descr = field("descr")?;
    let descr = descr
        .strip_prefix('\'')
        .and_then(|d| d.split('\'').next())
        .with_context(|| format!("{name}: bad descr"))?;
    let dtype = dtype_of(descr).with_context(|| name.to_string())?;
    let shape = field("shape")?;
    let inner = shape
        .strip_prefix('(')
        .and_then(|s| s.split(')').next())
        .with_context(|| format!("{name}: bad shape"))?;
    let shape = inner
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| d.parse::<usize>())
        .collect::<std::result::Result<Vec<_>, _>>()
        .with_context(|| format!("{name}: bad shape {inner:?}"))?;
    let item = item_size(dtype);
    let expected = shape.iter().product::<usize>() * item;
    let data = &file[start + header_len..];
    ensure!(
        data.len() == expected,
        "{name}: {} data bytes, but its header's shape {shape:?} needs {expected} (truncated?)",
        data.len()
    );
    Ok(Array {
        dtype,
        shape,
        data: data.to_vec(),
    })
}

fn item_size(dtype: &str) -> usize {
    match dtype {
        "uint8" | "bool" => 1,
        "float64" | "int64" => 8,
        _ => 4,
    }
}

impl Array {
    /// Every element as f64, whatever the numeric dtype (numpy writes float64 and int64 arrays by
    /// default, so imported data arrives in them).
    pub fn to_f64(&self) -> Vec<f64> {
        let item = item_size(self.dtype);
        self.data
            .chunks_exact(item)
            .map(|c| match self.dtype {
                "float32" => f32::from_le_bytes(c.try_into().unwrap()) as f64,
                "float64" => f64::from_le_bytes(c.try_into().unwrap()),
                "int32" => i32::from_le_bytes(c.try_into().unwrap()) as f64,
                "uint32" => u32::from_le_bytes(c.try_into().unwrap()) as f64,
                "int64" => i64::from_le_bytes(c.try_into().unwrap()) as f64,
                _ => c[0] as f64,
            })
            .collect()
    }

    pub fn to_f32(&self) -> Result<Vec<f32>> {
        ensure!(
            self.dtype == "float32",
            "expected float32, found {}",
            self.dtype
        );
        Ok(self
            .data
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decode_reads_what_encode_writes() {
        let spec = TensorSpec {
            name: "x".into(),
            shape: vec![2, 3],
            dtype: "float32".into(),
        };
        let values: Vec<f32> = (0..6).map(|i| i as f32 * 0.5).collect();
        let file = encode(&spec, crate::runtime::bytes_of(&values)).unwrap();
        assert_eq!(file.len() % 64, 24); // header padded to 64, then 24 data bytes
        let array = decode(&file, "x.npy").unwrap();
        assert_eq!(array.shape, [2, 3]);
        assert_eq!(array.to_f32().unwrap(), values);
        let err = decode(&file[..file.len() - 4], "x.npy").unwrap_err();
        assert!(format!("{err}").contains("truncated"), "{err}");
    }
}
