//! Device-resident sampling: the pretraining set uploaded once into three device arrays with a row
//! per stored observation (episodes end to end), and each batch gathered from them by an exported
//! graph (jax_export/graphs.py `gather_graph`), so a train step never waits on a host-to-device copy
//! of pixels. Transitions are drawn on the host exactly as [`TransitionSampler`] draws them and only
//! their row indices cross to the device, so both paths train on the same batches, bit for bit.

use super::{EpisodeSource, TransitionSampler};
use super::{HostArray, HostBatch};
use crate::artifacts::{Artifacts, ShapeSet, TensorSpec};
use crate::runtime::{bytes_of, Buffer, Client, Executable};
use crate::seeded::SplitMix64;
use anyhow::{bail, ensure, Context, Result};
use std::sync::Arc;

/// Where each episode's rows start, and its length: what turns (episode, t) into row indices.
pub struct RowIndex {
    offsets: Vec<usize>,
    lengths: Vec<usize>,
}

impl RowIndex {
    fn of(source: &dyn EpisodeSource) -> RowIndex {
        let lengths: Vec<usize> = (0..source.num_episodes()).map(|e| source.len(e)).collect();
        let offsets = lengths
            .iter()
            .scan(0, |next, &len| {
                let start = *next;
                *next += len + 1;
                Some(start)
            })
            .collect();
        RowIndex { offsets, lengths }
    }

    /// Observations stored: each episode has one more than it has transitions.
    pub fn rows(&self) -> usize {
        self.lengths.iter().map(|len| len + 1).sum()
    }

    /// The gather's index inputs for `picks`: o_t, o_{min(t+n, T)} and the action rows
    /// a_{min(t+k, T-1)}, k < n (the host sampler's clamping, docs/reference.md §5).
    pub fn indices(&self, specs: &[TensorSpec], picks: &[(usize, usize)]) -> Result<HostBatch> {
        let nstep = specs[2].shape[1] as usize;
        let row = |e: usize, t: usize| (self.offsets[e] + t) as i32;
        let obs: Vec<i32> = picks.iter().map(|&(e, t)| row(e, t)).collect();
        let next: Vec<i32> = picks
            .iter()
            .map(|&(e, t)| row(e, (t + nstep).min(self.lengths[e])))
            .collect();
        let actions: Vec<i32> = picks
            .iter()
            .flat_map(|&(e, t)| (0..nstep).map(move |k| row(e, (t + k).min(self.lengths[e] - 1))))
            .collect();
        let arrays = [obs, next, actions]
            .iter()
            .zip(specs)
            .map(|(values, spec)| HostArray::new(spec, bytes_of(values).to_vec()))
            .collect::<Result<Vec<_>>>()?;
        Ok(HostBatch(arrays))
    }
}

/// The episodes an upload reads: kept as they are, or moved (each one's frames freed once copied).
enum Episodes<'a> {
    Kept(&'a dyn EpisodeSource),
    Moved(&'a mut dyn EpisodeSource),
}

impl Episodes<'_> {
    fn get(&self) -> &dyn EpisodeSource {
        match self {
            Episodes::Kept(source) => *source,
            Episodes::Moved(source) => &**source,
        }
    }

    fn release(&mut self, e: usize) {
        if let Episodes::Moved(source) = self {
            source.release_frames(e);
        }
    }
}

/// The dataset's pixels, actions and targets on the device, zero-padded to the gather's capacity.
pub struct DeviceDataset {
    arrays: Vec<Buffer>,
    /// The gather's data inputs, which every gather over this dataset must share.
    specs: Vec<TensorSpec>,
    pub rows: RowIndex,
}

impl DeviceDataset {
    /// Uploads `source` into arrays shaped as `gather`'s first three inputs. `origin` names the
    /// config key that sets their size, for the error when the dataset does not fit.
    pub fn upload(
        client: &Client,
        gather: &ShapeSet,
        source: &dyn EpisodeSource,
        origin: &str,
    ) -> Result<DeviceDataset> {
        DeviceDataset::build(client, gather, Episodes::Kept(source), origin)
    }

    /// As [`DeviceDataset::upload`], freeing each episode's frames in `source` once copied, so
    /// that the host never holds the set's frames twice; `source` keeps lengths, actions and
    /// targets, enough to sample transitions for the gather.
    pub fn upload_moving(
        client: &Client,
        gather: &ShapeSet,
        source: &mut dyn EpisodeSource,
        origin: &str,
    ) -> Result<DeviceDataset> {
        DeviceDataset::build(client, gather, Episodes::Moved(source), origin)
    }

    fn build(
        client: &Client,
        gather: &ShapeSet,
        mut episodes: Episodes,
        origin: &str,
    ) -> Result<DeviceDataset> {
        let specs = gather.graph("gather")?.inputs[..3].to_vec();
        let rows = RowIndex::of(episodes.get());
        let capacity = specs[0].shape[0] as usize;
        if rows.rows() > capacity {
            bail!(
                "the pretraining set has {} observations, more than {origin} = {capacity}: set it \
                 to at least {} and run `make export`, or remove it to sample on the host",
                rows.rows(),
                rows.rows()
            );
        }
        let frame_bytes = specs[0].num_elements() / capacity;
        let (action_dim, target_dim) = (specs[1].shape[1] as usize, specs[2].shape[1] as usize);
        // Zeroed pages: the padding's stay untouched and cost no memory, on the host and on the
        // CPU device, which uses these pages in place.
        let mut pages = crate::runtime::HostPages::zeroed(capacity * frame_bytes)?;
        let frames = pages.as_mut_slice();
        let mut filled = 0;
        let mut frame = Vec::with_capacity(frame_bytes);
        let mut actions = Vec::with_capacity(capacity * action_dim);
        let mut targets = Vec::with_capacity(capacity * target_dim);
        for e in 0..episodes.get().num_episodes() {
            let source = episodes.get();
            let len = source.len(e);
            for t in 0..=len {
                frame.clear();
                source.frame_into(e, t, &mut frame)?;
                ensure!(
                    frame.len() == frame_bytes,
                    "the pretraining set's frames have {} bytes, the gather's {frame_bytes}",
                    frame.len()
                );
                frames[filled..filled + frame_bytes].copy_from_slice(&frame);
                filled += frame_bytes;
            }
            for t in 0..len {
                actions.extend_from_slice(source.action(e, t));
                targets.extend_from_slice(source.target(e, t));
            }
            // The last observation is never a transition's start: its rows are padding.
            actions.extend(std::iter::repeat_n(0.0, action_dim));
            targets.extend(std::iter::repeat_n(0.0, target_dim));
            episodes.release(e);
        }
        ensure!(
            filled == rows.rows() * frame_bytes
                && actions.len() == rows.rows() * action_dim
                && targets.len() == rows.rows() * target_dim,
            "the pretraining set's frames, actions or targets do not have the gather's shapes \
             ({frame_bytes} bytes, {action_dim} and {target_dim} numbers per observation)"
        );
        actions.resize(capacity * action_dim, 0.0);
        targets.resize(capacity * target_dim, 0.0);
        let upload = || -> Result<Vec<Buffer>> {
            let frames = client.upload_pages(pages, specs[0].element_type()?, &specs[0].shape)?;
            let mut arrays = vec![frames];
            for (spec, bytes) in specs[1..]
                .iter()
                .zip([bytes_of(&actions), bytes_of(&targets)])
            {
                arrays.push(client.upload(bytes, spec.element_type()?, &spec.shape)?);
            }
            Ok(arrays)
        };
        let arrays = upload().with_context(|| {
            format!(
                "uploading the pretraining set ({:.2} GB) to the device; remove {origin} to \
                     sample on the host",
                (capacity * (frame_bytes + 4 * (action_dim + target_dim))) as f64 / 1e9
            )
        })?;
        Ok(DeviceDataset {
            arrays,
            specs,
            rows,
        })
    }
}

/// One stage's gather: index arrays in, that stage's train_step batch out, on the device.
pub struct Gather {
    executable: Arc<Executable>,
    /// The index inputs (obs_index, next_index, action_index).
    pub index_specs: Vec<TensorSpec>,
    /// For each of train_step's batch inputs, the gather output that feeds it.
    take: Vec<usize>,
}

impl Gather {
    pub fn new(
        artifacts: &Artifacts,
        client: &Client,
        set: &ShapeSet,
        dataset: &DeviceDataset,
        batch: &[TensorSpec],
    ) -> Result<Gather> {
        let graph = set.graph("gather")?;
        let same = |a: &TensorSpec, b: &TensorSpec| a.shape == b.shape && a.dtype == b.dtype;
        ensure!(
            graph.inputs[..3]
                .iter()
                .zip(&dataset.specs)
                .all(|(a, b)| same(a, b)),
            "{} does not gather from the uploaded dataset's arrays",
            set.shape.key()
        );
        let take = batch
            .iter()
            .map(|spec| {
                graph
                    .outputs
                    .iter()
                    .position(|out| out.name == spec.name && same(out, spec))
                    .with_context(|| {
                        format!(
                            "{} has no output for the batch input {} {:?}",
                            set.shape.key(),
                            spec.name,
                            spec.shape
                        )
                    })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Gather {
            executable: artifacts.compile(client, set, "gather")?,
            index_specs: graph.inputs[3..].to_vec(),
            take,
        })
    }

    /// The index arrays of one batch, drawn from `rng` exactly as `sampler.sample` would draw it.
    pub fn sample(
        &self,
        rows: &RowIndex,
        sampler: &TransitionSampler,
        rng: &mut SplitMix64,
    ) -> Result<HostBatch> {
        let batch = self.index_specs[0].shape[0] as usize;
        rows.indices(&self.index_specs, &sampler.picks(batch, rng))
    }

    /// Uploads the indices (a few KB) and gathers the batch in train_step's input order.
    pub fn batch(
        &self,
        client: &Client,
        dataset: &DeviceDataset,
        indices: &HostBatch,
    ) -> Result<Vec<Buffer>> {
        let uploaded = indices.upload(client)?;
        let inputs: Vec<&Buffer> = dataset.arrays.iter().chain(&uploaded).collect();
        let mut outputs: Vec<Option<Buffer>> = self
            .executable
            .execute(Vec::new(), &inputs)?
            .into_iter()
            .map(Some)
            .collect();
        self.take
            .iter()
            .map(|&i| {
                outputs[i]
                    .take()
                    .context("a gather output feeds two inputs")
            })
            .collect()
    }
}
