//! Where a sampler reads episodes from: episodes held in memory, or a store whose pixels stay on disk
//! and are read frame by frame, or episode by episode where compressed (so a dataset larger than
//! memory can be sampled).

use super::{Episode, Store};
use anyhow::{ensure, Context, Result};
use std::collections::HashMap;
use std::os::unix::fs::FileExt;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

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
    /// Frees episode e's frames, keeping its length, actions and targets, once they live on the
    /// device (`DeviceDataset::upload_moving`). A streamed store holds none to free.
    fn release_frames(&mut self, _e: usize) {}
}

impl EpisodeSource for Vec<Episode> {
    fn num_episodes(&self) -> usize {
        self.as_slice().len()
    }

    fn release_frames(&mut self, e: usize) {
        self[e].frames = Vec::new();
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

/// A store's episodes with everything but the pixels in memory. Raw frames are read from the
/// `pixels.npy` files with positioned reads; compressed episodes are decoded whole into a cache of
/// at most [`STREAM_CACHE_BYTES`], least recently used out first. Small arrays are verified
/// against their checksums when opened; raw pixel files are checked for their exact size
/// (truncation), not checksummed, since that would read the whole dataset (`Store::load` verifies
/// everything); compressed ones carry zstd's checksum, which decoding checks.
pub struct StreamedStore {
    pixel_files: Vec<PixelFile>,
    episodes: Vec<Episode>,
    frame_bytes: usize,
    cache: Mutex<FrameCache>,
}

/// Decoded episodes' frames a streamed compressed store keeps: 2 GB.
pub const STREAM_CACHE_BYTES: usize = 2 << 30;

enum PixelFile {
    /// A raw `.npy`: its path and the header's length.
    Raw(PathBuf, u64),
    /// A `.npy.zst`: its path and the most bytes it may decode to.
    Compressed(PathBuf, usize),
}

#[derive(Default)]
struct FrameCache {
    /// Episode -> (its frames after the `.npy` header's offset, last use).
    episodes: HashMap<usize, (Arc<Vec<u8>>, usize, u64)>,
    bytes: usize,
    clock: u64,
}

impl StreamedStore {
    pub fn open(store: &Store, entries: &[super::EpisodeEntry]) -> Result<StreamedStore> {
        let image = store.info.image_size;
        let frame_bytes = image * image * 3;
        let mut pixel_files = Vec::with_capacity(entries.len());
        let mut episodes = Vec::with_capacity(entries.len());
        for entry in entries {
            let path = store.on_disk(entry, "pixels.npy");
            let size = std::fs::metadata(&path)
                .with_context(|| format!("reading {}", path.display()))?
                .len();
            if super::compressed::is_compressed(&path) {
                let limit = store.decoded_limit(entry, "pixels.npy");
                pixel_files.push(PixelFile::Compressed(path, limit));
            } else {
                let data = entry.length.saturating_add(1).saturating_mul(frame_bytes);
                let header = (size as usize).checked_sub(data);
                ensure!(
                    header.is_some_and(|h| h >= 10 && (h % 16 == 0)),
                    "{}: {size} bytes, but {} frames of {image}² RGB need {data} plus a header \
                     (truncated?); regenerate the dataset",
                    path.display(),
                    entry.length + 1
                );
                pixel_files.push(PixelFile::Raw(path, header.unwrap_or(0) as u64));
            }
            episodes.push(store.load_without_pixels(entry)?);
        }
        Ok(StreamedStore {
            pixel_files,
            episodes,
            frame_bytes,
            cache: Mutex::default(),
        })
    }

    /// Episode `e`'s decoded `.npy` bytes and the offset of its first frame, from the cache or
    /// decoded now (outside the lock, so threads decode different episodes at once).
    fn decoded(
        &self,
        e: usize,
        path: &std::path::Path,
        limit: usize,
    ) -> Result<(Arc<Vec<u8>>, usize)> {
        {
            let mut cache = self.cache.lock().unwrap();
            cache.clock += 1;
            let now = cache.clock;
            if let Some((bytes, offset, used)) = cache.episodes.get_mut(&e) {
                *used = now;
                return Ok((bytes.clone(), *offset));
            }
        }
        let file = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        let bytes = super::compressed::decompress(&file, limit, path)?;
        let data = (self.episodes[e].len() + 1) * self.frame_bytes;
        let offset = bytes.len().checked_sub(data).with_context(|| {
            format!(
                "{}: decodes to fewer bytes than its frames need",
                path.display()
            )
        })?;
        let bytes = Arc::new(bytes);
        let mut cache = self.cache.lock().unwrap();
        while cache.bytes + bytes.len() > STREAM_CACHE_BYTES && !cache.episodes.is_empty() {
            let oldest = *(cache.episodes.iter())
                .min_by_key(|(_, (_, _, used))| *used)
                .map(|(e, _)| e)
                .expect("not empty");
            let (gone, _, _) = cache.episodes.remove(&oldest).expect("present");
            cache.bytes -= gone.len();
        }
        cache.clock += 1;
        let now = cache.clock;
        if cache
            .episodes
            .insert(e, (bytes.clone(), offset, now))
            .is_none()
        {
            cache.bytes += bytes.len();
        }
        Ok((bytes, offset))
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
        match &self.pixel_files[e] {
            PixelFile::Raw(path, header) => {
                let start = out.len();
                out.resize(start + self.frame_bytes, 0);
                let file = std::fs::File::open(path)
                    .with_context(|| format!("opening {}", path.display()))?;
                file.read_exact_at(&mut out[start..], header + (t * self.frame_bytes) as u64)
                    .with_context(|| format!("reading frame {t} of {}", path.display()))
            }
            PixelFile::Compressed(path, limit) => {
                let (bytes, offset) = self.decoded(e, path, *limit)?;
                let at = offset + t * self.frame_bytes;
                out.extend_from_slice(&bytes[at..at + self.frame_bytes]);
                Ok(())
            }
        }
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
