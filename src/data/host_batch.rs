//! Batches on the host, laid out as a shape set's batch inputs, and their upload.

use crate::runtime::{Buffer, Client, ElementType, TensorSpec};
use anyhow::{bail, Result};

/// One host array of a batch: raw little-endian bytes in the spec's dtype.
#[derive(Clone, Debug)]
pub struct HostArray {
    pub spec: TensorSpec,
    pub bytes: Vec<u8>,
}

impl HostArray {
    pub fn new(spec: &TensorSpec, bytes: Vec<u8>) -> Result<HostArray> {
        let expected = spec.num_elements() * spec.element_type()?.size();
        if bytes.len() != expected {
            bail!(
                "{}: {} bytes for shape {:?}, expected {expected}",
                spec.name,
                bytes.len(),
                spec.shape
            );
        }
        Ok(HostArray {
            spec: spec.clone(),
            bytes,
        })
    }

    pub fn from_f32(spec: &TensorSpec, values: &[f32]) -> Result<HostArray> {
        if spec.element_type()? != ElementType::F32 {
            bail!("{} is {}, not float32", spec.name, spec.dtype);
        }
        HostArray::new(spec, crate::runtime::bytes_of(values).to_vec())
    }

    pub fn upload(&self, client: &Client) -> Result<Buffer> {
        Ok(client.upload(&self.bytes, self.spec.element_type()?, &self.spec.shape)?)
    }
}

/// A batch in the manifest's batch-input order.
#[derive(Clone, Debug)]
pub struct HostBatch(pub Vec<HostArray>);

impl HostBatch {
    pub fn upload(&self, client: &Client) -> Result<Vec<Buffer>> {
        self.0.iter().map(|array| array.upload(client)).collect()
    }

    /// One batch per head, stacked along the leading head axis of a vmapped shape set's `specs`.
    pub fn stack(heads: &[HostBatch], specs: &[TensorSpec]) -> Result<HostBatch> {
        let arrays = specs
            .iter()
            .enumerate()
            .map(|(i, spec)| {
                let bytes = heads.iter().flat_map(|h| h.0[i].bytes.iter().copied());
                HostArray::new(spec, bytes.collect())
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(HostBatch(arrays))
    }
}
