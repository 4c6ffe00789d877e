//! `idx bench sampler`: transition batches per second (o, o', action, target) from an episode store,
//! streamed from disk with the page cache warm and with it evicted, against the same batches from
//! episodes held in memory. The cold case evicts every pixel file from the page cache
//! (`posix_fadvise(DONTNEED)`) before it is timed, which is what a store larger than memory sees.

use super::median;
use crate::artifacts::TensorSpec;
use crate::data::{DatasetInfo, Episode, EpisodeSource, Store, StreamedStore, TransitionSampler};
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
        let path = store.dir.join(&entry.dir).join("pixels.npy");
        let file = std::fs::File::open(&path)?;
        // SAFETY: a valid descriptor; the advice only drops clean cached pages.
        let rc = unsafe { libc::posix_fadvise(file.as_raw_fd(), 0, 0, libc::POSIX_FADV_DONTNEED) };
        ensure!(rc == 0, "posix_fadvise on {} failed ({rc})", path.display());
    }
    Ok(())
}

pub fn sampler(dir: &Path, bench: &SamplerBench) -> Result<()> {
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
    };
    let store = Store::create(dir, info)?;
    let written = store.written()?.len();
    for e in written..bench.episodes {
        store.write(
            e,
            0,
            &[],
            e as u64,
            &synthetic_episode(image, bench.length, e),
        )?;
    }
    let index = store.finish()?;
    let gigabytes = (bench.episodes * (bench.length + 1) * image * image * 3) as f64 / 1e9;
    println!(
        "store: {} episodes x {} steps of {image}x{image}x3 = {gigabytes:.2} GB of pixels in {}",
        bench.episodes,
        bench.length,
        dir.display()
    );
    let streamed = StreamedStore::open(&store, &index.episodes)?;
    let in_memory = store
        .load_all(&index.episodes)
        .context("loading the store into memory")?;
    let spec = |name: &str, shape: Vec<i64>, dtype: &str| TensorSpec {
        name: name.into(),
        shape,
        dtype: dtype.into(),
    };
    let (b, s) = (bench.batch as i64, image as i64);
    let specs = vec![
        spec("obs", vec![b, s, s, 3], "uint8"),
        spec("next_obs", vec![b, s, s, 3], "uint8"),
        spec("action", vec![b, 4, 1], "float32"),
        spec("target", vec![b, 18], "float32"),
    ];
    let (mut memory, mut warm, mut cold) = (Vec::new(), Vec::new(), Vec::new());
    let mut shares = [Vec::new(), Vec::new(), Vec::new()];
    for pair in 0..bench.pairs {
        let seed = 100 + pair as u64;
        let (rate, share) = time_sampling(&in_memory, &specs, bench.batches, seed)?;
        memory.push(rate);
        shares[0].push(share);
        // Warm: the same batches' frames were just read, so the page cache holds them.
        time_sampling(&streamed, &specs, bench.batches, seed)?;
        let (rate, share) = time_sampling(&streamed, &specs, bench.batches, seed)?;
        warm.push(rate);
        shares[1].push(share);
        evict(&store, &index.episodes)?;
        let (rate, share) = time_sampling(&streamed, &specs, bench.batches, seed + 1000)?;
        cold.push(rate);
        shares[2].push(share);
        println!(
            "pair {}: in memory {:.1}, streamed warm {:.1}, streamed cold {:.1} batches/s",
            pair + 1,
            memory[pair],
            warm[pair],
            cold[pair]
        );
    }
    for (name, rates, share) in [
        ("in memory", &memory, &shares[0]),
        ("streamed, page cache warm", &warm, &shares[1]),
        ("streamed, page cache evicted", &cold, &shares[2]),
    ] {
        println!(
            "{name:<30} median {:>7.1} batches/s of {} (o and o'), {:.0}% of one core",
            median(rates),
            bench.batch,
            100.0 * median(share)
        );
    }
    println!(
        "one sampling thread keeps a device fed at up to {:.0} train steps/s (cold: {:.0})",
        median(&warm),
        median(&cold)
    );
    println!("ratio {:.3}", median(&warm) / median(&memory));
    Ok(())
}
