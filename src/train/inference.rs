//! The exported inference graphs, `encode` (pixels -> frozen features) and `act` (obs -> actions),
//! run on a trained parameter set with dropout and augmentation off.

use crate::artifacts::{Artifacts, ShapeSet, TensorSpec};
use crate::data::HostArray;
use crate::runtime::{Buffer, Client, Executable};
use anyhow::{Context, Result};
use std::sync::Arc;

pub struct Inference {
    executable: Arc<Executable>,
    client: Client,
    /// The graph's last input: the pixels or observations of `infer_batch` samples.
    pub input: TensorSpec,
    /// Its single output: embeddings or actions, (batch, width), or (heads, batch, width) for a
    /// vmapped shape set.
    pub output: TensorSpec,
    /// Leading axes that index samples: 2 (head, row) for a vmapped set, else 1.
    batch_axes: usize,
}

impl Inference {
    pub fn new(
        artifacts: &Artifacts,
        client: &Client,
        set: &ShapeSet,
        graph: &str,
    ) -> Result<Inference> {
        let spec = set.graph(graph)?;
        let input = spec
            .inputs
            .last()
            .context("an inference graph has an input")?
            .clone();
        let output = spec
            .outputs
            .first()
            .context("an inference graph has an output")?
            .clone();
        Ok(Inference {
            output,
            batch_axes: if set.shape.heads > 1 { 2 } else { 1 },
            executable: artifacts.compile(client, set, graph)?,
            client: client.clone(),
            input,
        })
    }

    /// Rows of the graph's batch: all heads' rows of a vmapped set, head-major.
    pub fn batch(&self) -> usize {
        self.input.shape[..self.batch_axes].iter().product::<i64>() as usize
    }

    /// Bytes of one input batch.
    pub fn input_bytes(&self) -> Result<usize> {
        Ok(self.input.num_elements() * self.input.element_type()?.size())
    }

    /// Values per row of the output.
    pub fn output_width(&self) -> usize {
        self.output.shape[self.batch_axes..].iter().product::<i64>() as usize
    }

    /// Runs the graph on `params` (borrowed) and one input batch, returning its flat f32 output.
    pub fn run(&self, params: &[Buffer], input: &[u8]) -> Result<Vec<f32>> {
        let input = HostArray::new(&self.input, input.to_vec())?.upload(&self.client)?;
        let mut borrowed: Vec<&Buffer> = params.iter().collect();
        borrowed.push(&input);
        let outputs = self.executable.execute(Vec::new(), &borrowed)?;
        Ok(outputs[0].to_f32()?)
    }
}
