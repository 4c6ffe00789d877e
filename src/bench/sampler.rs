//! `idx bench sampler`: transition batches per second (o, o', action, target) from an episode store,
//! streamed from disk with the page cache warm and with it evicted, against the same batches from
//! episodes held in memory; each for a raw store and a zstd-compressed one of the same episodes,
//! with the time to load each into memory. The cold case evicts every pixel file from the page cache
//! (`posix_fadvise(DONTNEED)`) before it is timed, which is what a store larger than memory sees.

use super::median;
use crate::artifacts::{Artifacts, ShapeKey, TensorSpec};
use crate::data::{
    DatasetInfo, DeviceDataset, Episode, EpisodeSource, Gather, Index, Store, StreamedStore,
    TransitionSampler,
};
use crate::runtime::{Client, Device};
use crate::seeded::SplitMix64;
use anyhow::{ensure, Context, Result};
use std::os::fd::AsRawFd;
use std::path::Path;
use std::time::Instant;

#[derive(Clone, Debug, clap::Args)]
pub struct SamplerBench {
    /// Episodes in the synthetic store.
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// Transitions per episode.
    #[arg(long, default_value_t = 250)]
    pub length: usize,
    #[arg(long, default_value_t = 120)]
    pub image_size: usize,
    #[arg(long, default_value_t = 256)]
    pub batch: usize,
    /// Batches timed per measurement.
    #[arg(long, default_value_t = 20)]
    pub batches: usize,
    /// Measurement rounds (in memory, warm, cold each).
    #[arg(long, default_value_t = 5)]
    pub pairs: usize,
    /// Bench a copy of this finished store's episodes (rendered frames compress as real data
    /// does) instead of synthetic ones.
    #[arg(long)]
    pub from: Option<std::path::PathBuf>,
    /// Only the device-resident path against host-fed batches, on synthetic episodes held in
    /// memory (no store written): `--episodes 1000` is pick-place's 251,000 frames (10.8 GB).
    #[arg(long)]
    pub device_resident_only: bool,
}

fn synthetic_episode(image: usize, length: usize, e: usize) -> Episode {
    let frame = image * image * 3;
    Episode {
        image_size: image,
        action_dim: 4,
        target_dim: 18,
        state_dim: 0,
        frames: (0..(length + 1) * frame)
            .map(|i| (i / 7 + e) as u8)
            .collect(),
        actions: vec![0.5; length * 4],
        targets: vec![0.25; (length + 1) * 18],
        states: Vec::new(),
        successes: vec![false; length + 1],
    }
}

/// CPU seconds (user + system) this process has used.
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage fills the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) };
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    seconds(usage.ru_utime) + seconds(usage.ru_stime)
}

/// Batches per second and the share of one core used, sampling `batches` batches.
fn time_sampling(
    source: &dyn EpisodeSource,
    specs: &[TensorSpec],
    batches: usize,
    seed: u64,
) -> Result<(f64, f64)> {
    let sampler = TransitionSampler::new(source)?;
    let mut rng = SplitMix64::new(seed);
    let (start, cpu) = (Instant::now(), cpu_seconds());
    for _ in 0..batches {
        std::hint::black_box(sampler.sample(specs, &mut rng)?);
    }
    let wall = start.elapsed().as_secs_f64();
    Ok((batches as f64 / wall, (cpu_seconds() - cpu) / wall))
}

fn evict(store: &Store, entries: &[crate::data::EpisodeEntry]) -> Result<()> {
    for entry in entries {
        let path = store.on_disk(entry, "pixels.npy");
        let file = std::fs::File::open(&path)?;
        // SAFETY: a valid descriptor; the advice only drops clean cached pages.
        let rc = unsafe { libc::posix_fadvise(file.as_raw_fd(), 0, 0, libc::POSIX_FADV_DONTNEED) };
        ensure!(rc == 0, "posix_fadvise on {} failed ({rc})", path.display());
    }
    Ok(())
}

/// The synthetic store in `dir`, its frames compressed where `compress` (resumed if there).
fn synthetic_store(dir: &Path, bench: &SamplerBench, compress: bool) -> Result<(Store, Index)> {
    let image = bench.image_size;
    let info = DatasetInfo {
        format: crate::data::FORMAT,
        env: "synthetic".into(),
        image_size: image,
        action_dim: 4,
        state_dim: 0,
        target_dim: 18,
        episodes: bench.episodes,
        plan_hash: format!("bench-{}-{}-{image}", bench.episodes, bench.length),
        rendered: None,
    };
    let store = Store::create(dir, info)?.compressed(compress);
    let written = store.written()?.len();
    for e in written..bench.episodes {
        let episode = synthetic_episode(image, bench.length, e);
        store.write(e, 0, &[], e as u64, &episode)?;
    }
    let index = store.finish()?;
    Ok((store, index))
}

/// A copy of the store `from` in `dir` (array files linked), its frames then converted compressed
/// or raw.
fn copied_store(dir: &Path, from: &Path, compress: bool) -> Result<(Store, Index)> {
    let (source, index) = Store::open(from)?;
    let store = Store::create(dir, source.info.clone())?;
    let written = store.written()?;
    for entry in index.episodes.iter().filter(|e| !written.contains(&e.id)) {
        store.link(entry.id, &source, entry)?;
    }
    store.finish()?;
    crate::data::convert(dir, compress)?;
    Store::open(dir)
}

/// Bytes of the frame files on disk.
fn frame_bytes_on_disk(store: &Store, index: &Index) -> u64 {
    (index.episodes.iter())
        .map(|e| std::fs::metadata(store.on_disk(e, "pixels.npy")).map_or(0, |m| m.len()))
        .sum()
}

pub fn sampler(dir: &Path, bench: &SamplerBench, device: Device) -> Result<()> {
    if bench.device_resident_only {
        let episodes: Vec<Episode> = (0..bench.episodes)
            .map(|e| synthetic_episode(bench.image_size, bench.length, e))
            .collect();
        let specs = crate::batch_layout::transitions(
            bench.batch as u32,
            bench.image_size as u32,
            4,
            1,
            18,
            true,
        );
        return device_resident(bench, &episodes, &specs, device);
    }
    ensure!(
        device == Device::Cpu,
        "bench sampler times host stores; on {} use --device-resident-only",
        device.name()
    );
    let stores = match &bench.from {
        Some(from) => [
            ("raw", copied_store(&dir.join("from-raw"), from, false)?),
            ("zstd", copied_store(&dir.join("from-zstd"), from, true)?),
        ],
        None => [
            ("raw", synthetic_store(&dir.join("raw"), bench, false)?),
            ("zstd", synthetic_store(&dir.join("zstd"), bench, true)?),
        ],
    };
    let info = stores[0].1 .0.info.clone();
    let (image, episodes) = (info.image_size, &stores[0].1 .1.episodes);
    let frames: usize = episodes.iter().map(|e| e.length + 1).sum();
    println!(
        "stores: {} episodes, {frames} frames of {image}x{image}x3 = {:.2} GB of pixels in {}",
        episodes.len(),
        (frames * image * image * 3) as f64 / 1e9,
        dir.display()
    );
    for (name, (store, index)) in &stores {
        println!(
            "  {name}: {:.1} MB of frame files",
            frame_bytes_on_disk(store, index) as f64 / 1e6
        );
    }
    // ID's batch (on Meta-World's 4-d actions and 18-d targets, for the synthetic store).
    let (a, t) = (info.action_dim as u32, info.target_dim as u32);
    let specs = crate::batch_layout::transitions(bench.batch as u32, image as u32, a, 1, t, true);
    // [raw, zstd] of each measurement, per pair.
    let (mut loads, mut warm, mut cold) = ([vec![], vec![]], [vec![], vec![]], [vec![], vec![]]);
    let (mut memory, mut memory_share) = (Vec::new(), Vec::new());
    let mut in_memory = Vec::new();
    for pair in 0..bench.pairs {
        let seed = 100 + pair as u64;
        for (k, (_, (store, index))) in stores.iter().enumerate() {
            let start = Instant::now();
            in_memory = (store.load_all(&index.episodes)).context("loading the store")?;
            loads[k].push(start.elapsed().as_secs_f64());
            // Cold: the page cache evicted and, for compressed frames, nothing decoded yet.
            evict(store, &index.episodes)?;
            let streamed = StreamedStore::open(store, &index.episodes)?;
            cold[k].push(time_sampling(&streamed, &specs, bench.batches, seed + 1000)?.0);
            // Warm: the same batches' frames were just read (and decoded).
            time_sampling(&streamed, &specs, bench.batches, seed)?;
            warm[k].push(time_sampling(&streamed, &specs, bench.batches, seed)?.0);
        }
        let (rate, share) = time_sampling(&in_memory, &specs, bench.batches, seed)?;
        memory.push(rate);
        memory_share.push(share);
        println!(
            "pair {}: load raw {:.2} s, zstd {:.2} s; streamed warm raw {:.1}, zstd {:.1}; \
             streamed cold raw {:.1}, zstd {:.1} batches/s; in memory {:.1}",
            pair + 1,
            loads[0][pair],
            loads[1][pair],
            warm[0][pair],
            warm[1][pair],
            cold[0][pair],
            cold[1][pair],
            memory[pair]
        );
    }
    println!(
        "in memory (either store once loaded) median {:>7.1} batches/s of {} (o and o'), {:.0}% of \
         one core",
        median(&memory),
        bench.batch,
        100.0 * median(&memory_share)
    );
    for (what, rates) in [("streamed, warm", &warm), ("streamed, cold", &cold)] {
        println!(
            "{what:<15} median raw {:>7.1}, zstd {:>7.1} batches/s: zstd ratio {:.3}",
            median(&rates[0]),
            median(&rates[1]),
            median(&rates[1]) / median(&rates[0])
        );
    }
    println!(
        "load           median raw {:.2} s, zstd {:.2} s: zstd ratio {:.3} (speed)",
        median(&loads[0]),
        median(&loads[1]),
        median(&loads[0]) / median(&loads[1])
    );
    println!(
        "ratio {:.3} (streamed warm, raw, against in memory)",
        median(&warm[0]) / median(&memory)
    );
    // Loaded episodes are the same arrays from either store, so the device-resident path (and the
    // host-fed one) sees no difference once the store is loaded: only the load time above.
    device_resident(bench, &in_memory, &specs, device)
}

/// Batches reaching the device, host-fed (sampled on the host, every array copied) against
/// device-resident (the store uploaded once, row indices copied, the batch gathered there), and
/// the index draw alone: the sampling thread's share on the device-resident path. Skipped when no
/// exported gather fits the store (configs/pick_place_single_env.yaml exports one for the defaults).
fn device_resident(
    bench: &SamplerBench,
    episodes: &Vec<Episode>,
    specs: &[TensorSpec],
    device: Device,
) -> Result<()> {
    let sampler = TransitionSampler::new(episodes)?;
    let observations: usize = episodes.iter().map(|e| e.len() + 1).sum();
    let artifacts = Artifacts::open(&Artifacts::default_dir())?;
    let (action_dim, target_dim) = (episodes[0].action_dim, episodes[0].target_dim);
    let fits = |k: &ShapeKey| {
        k.objective == "gather"
            && (k.image_size, k.action_dim, k.target_dim, k.nstep)
                == (
                    bench.image_size as u32,
                    action_dim as u32,
                    target_dim as u32,
                    1,
                )
            && k.batch as usize == bench.batch
            && k.frames as usize >= observations
    };
    let Some(set) = artifacts
        .manifest
        .shape_sets
        .values()
        .filter(|s| fits(&s.shape))
        .min_by_key(|s| s.shape.frames)
    else {
        println!(
            "device-resident: skipped, no exported gather holds {observations} observations of \
             {0}x{0} px at batch {1} (see pretrain.device_frames)",
            bench.image_size, bench.batch
        );
        return Ok(());
    };
    let client = Client::open(device)?;
    let dataset = DeviceDataset::upload(&client, set, episodes, &set.shape.key())?;
    let gather = Gather::new(&artifacts, &client, set, &dataset, specs)?;
    let timed = |f: &mut dyn FnMut(u64) -> Result<()>| -> Result<f64> {
        let start = Instant::now();
        for b in 0..bench.batches as u64 {
            f(b)?;
        }
        Ok(bench.batches as f64 / start.elapsed().as_secs_f64())
    };
    let (mut host_fed, mut resident, mut draws) = (Vec::new(), Vec::new(), Vec::new());
    for pair in 0..bench.pairs as u64 {
        let rng = |b: u64| SplitMix64::new(pair * 1_000_000 + b);
        host_fed.push(timed(&mut |b| {
            let batch = sampler.sample(specs, &mut rng(b))?;
            std::hint::black_box(batch.upload(&client)?);
            Ok(())
        })?);
        resident.push(timed(&mut |b| {
            let indices = gather.sample(&dataset.rows, &sampler, &mut rng(b))?;
            std::hint::black_box(gather.batch(&client, &dataset, &indices)?);
            Ok(())
        })?);
        draws.push(timed(&mut |b| {
            std::hint::black_box(gather.sample(&dataset.rows, &sampler, &mut rng(b))?);
            Ok(())
        })?);
        println!(
            "pair {}: host-fed {:.1}, device-resident {:.1} batches/s on {}",
            pair + 1,
            host_fed[pair as usize],
            resident[pair as usize],
            client.device.name()
        );
    }
    println!(
        "device-resident ({}, {:.2} GB uploaded once): median {:.1} batches/s vs host-fed {:.1}; \
         its sampling thread only draws indices, {:.0} batches/s of them",
        set.shape.key(),
        (set.shape.frames as usize * bench.image_size.pow(2) * 3) as f64 / 1e9,
        median(&resident),
        median(&host_fed),
        median(&draws)
    );
    println!(
        "device-resident ratio {:.3} (device-resident / host-fed)",
        median(&resident) / median(&host_fed)
    );
    Ok(())
}
