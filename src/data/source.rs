//! Where a sampler reads episodes from: episodes held in memory, or a store whose pixels stay on disk
//! and are read frame by frame (so a dataset larger than memory can be sampled).

use super::{Episode, Store};
use anyhow::{ensure, Context, Result};
use std::os::unix::fs::FileExt;
use std::path::PathBuf;

/// Random access to the transitions of a set of episodes.
pub trait EpisodeSource: Sync {
    fn num_episodes(&self) -> usize;
    /// Transitions of episode `e` (it has one more observation).
    fn len(&self, e: usize) -> usize;
    /// Appends observation t of episode e (uint8 HWC) to `out`.
    fn frame_into(&self, e: usize, t: usize, out: &mut Vec<u8>) -> Result<()>;
    fn action(&self, e: usize, t: usize) -> &[f32];
    fn action_dim(&self) -> usize;
    fn target(&self, e: usize, t: usize) -> &[f32];
}

impl EpisodeSource for Vec<Episode> {
    fn num_episodes(&self) -> usize {
        self.as_slice().len()
    }

    fn len(&self, e: usize) -> usize {
        self[e].len()
    }

    fn frame_into(&self, e: usize, t: usize, out: &mut Vec<u8>) -> Result<()> {
        out.extend_from_slice(self[e].frame(t));
        Ok(())
    }

    fn action(&self, e: usize, t: usize) -> &[f32] {
        self[e].action(t)
    }

    fn action_dim(&self) -> usize {
        self.first().map_or(0, |e| e.action_dim)
    }

    fn target(&self, e: usize, t: usize) -> &[f32] {
        self[e].target(t)
    }
}

/// A store's episodes with everything but the pixels in memory; frames are read from the
/// `pixels.npy` files with positioned reads. Small arrays are verified against their checksums when
/// opened; pixel files are checked for their exact size (truncation), not checksummed, since that
/// would read the whole dataset (`Store::load` verifies everything).
pub struct StreamedStore {
    pixel_files: Vec<(PathBuf, u64)>,
    episodes: Vec<Episode>,
    frame_bytes: usize,
}

impl StreamedStore {
    pub fn open(store: &Store, entries: &[super::EpisodeEntry]) -> Result<StreamedStore> {
        let image = store.info.image_size;
        let frame_bytes = image * image * 3;
        let mut pixel_files = Vec::with_capacity(entries.len());
        let mut episodes = Vec::with_capacity(entries.len());
        for entry in entries {
            let path = store.dir.join(&entry.dir).join("pixels.npy");
            let size = std::fs::metadata(&path)
                .with_context(|| format!("reading {}", path.display()))?
                .len();
            let data = (entry.length + 1) * frame_bytes;
            let header = (size as usize).checked_sub(data);
            ensure!(
                header.is_some_and(|h| h >= 10 && (h % 16 == 0)),
                "{}: {size} bytes, but {} frames of {image}² RGB need {data} plus a header \
                 (truncated?); regenerate the dataset",
                path.display(),
                entry.length + 1
            );
            pixel_files.push((path, header.unwrap_or(0) as u64));
            episodes.push(store.load_without_pixels(entry)?);
        }
        Ok(StreamedStore {
            pixel_files,
            episodes,
            frame_bytes,
        })
    }
}

impl EpisodeSource for StreamedStore {
    fn num_episodes(&self) -> usize {
        self.episodes.len()
    }

    fn len(&self, e: usize) -> usize {
        self.episodes[e].len()
    }

    fn frame_into(&self, e: usize, t: usize, out: &mut Vec<u8>) -> Result<()> {
        let (path, header) = &self.pixel_files[e];
        let start = out.len();
        out.resize(start + self.frame_bytes, 0);
        let file =
            std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
        file.read_exact_at(&mut out[start..], header + (t * self.frame_bytes) as u64)
            .with_context(|| format!("reading frame {t} of {}", path.display()))
    }

    fn action(&self, e: usize, t: usize) -> &[f32] {
        self.episodes[e].action(t)
    }

    fn action_dim(&self) -> usize {
        self.episodes.first().map_or(0, |e| e.action_dim)
    }

    fn target(&self, e: usize, t: usize) -> &[f32] {
        self.episodes[e].target(t)
    }
}
