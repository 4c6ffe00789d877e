//! Peak memory of a run, stage by stage: host RAM and device memory.
//!
//! A stage's peak is its largest part (stages train their shape sets one after another) plus what
//! the stage holds throughout: the pretraining set in host memory (or the streamed store's cache),
//! its device-resident copy, the demos being finetuned on. A part's device bytes are its graphs'
//! own by XLA's buffer assignment; its host bytes are the environments it steps and the frames in
//! flight. On the CPU the device is host memory, so both add up in the host figure. Every idx
//! process also holds its own resident bytes from the start (the XLA client and its plugin), and
//! after its first environments the heap keeps their bytes.

use super::rates::Rates;
use super::{Part, Work};
use crate::config::Config;
use crate::runtime::Device;
use anyhow::Result;

/// The peak memory of one stage, in bytes; NaN where a figure is not measured yet.
#[derive(Clone, Debug, PartialEq)]
pub struct StageMemory {
    pub stage: &'static str,
    pub host: f64,
    pub device: f64,
}

/// Every stage's peak memory for one run of `config` (its `parts`), in stage order.
pub fn of_run(
    config: &Config,
    parts: &[Part],
    device: Device,
    rates: &mut Rates,
) -> Result<Vec<StageMemory>> {
    let process = rates.process_memory()?;
    let frame = (config.env.image_size as f64).powi(2) * 3.0;
    let steps = crate::envs::setup(&config.env, (&config.render).into())?.max_steps as f64;
    let mut stages: Vec<StageMemory> = Vec::new();
    // The largest environments' bytes of each stage: the heap keeps them after the environments
    // are gone (their many small allocations are not handed back), so later stages hold them too.
    let mut envs: Vec<f64> = Vec::new();
    for part in parts {
        let (host, device_bytes) = part_memory(config, &part.work, frame, steps, rates)?;
        let env_bytes = match &part.work {
            Work::Generate { load, .. } | Work::Rollout { load, .. } => {
                rates.env_memory(config, load)?
            }
            _ => 0.0,
        };
        match stages.iter().position(|s| s.stage == part.stage) {
            Some(i) => {
                stages[i].host = largest(stages[i].host, host);
                stages[i].device = largest(stages[i].device, device_bytes);
                envs[i] = largest(envs[i], env_bytes);
            }
            None => {
                stages.push(StageMemory {
                    stage: part.stage,
                    host,
                    device: device_bytes,
                });
                envs.push(env_bytes);
            }
        }
    }
    let mut kept: f64 = 0.0;
    for (stage, env_bytes) in stages.iter_mut().zip(envs) {
        let (host, device_bytes) = held_by_stage(config, device, stage.stage, frame, steps);
        // A stage's own environments reuse what the heap kept.
        let reused = match kept.is_nan() {
            true => f64::NAN,
            false => (kept - env_bytes).max(0.0),
        };
        stage.host += process + host + reused;
        stage.device += device_bytes;
        if device == Device::Cpu {
            stage.host += stage.device;
        }
        kept = largest(kept, env_bytes);
    }
    Ok(stages)
}

/// The largest of stages' figures: (host, device).
pub fn peak(stages: &[StageMemory]) -> (f64, f64) {
    stages.iter().fold((0.0, 0.0), |(host, device), s| {
        (largest(host, s.host), largest(device, s.device))
    })
}

/// One part's (host, device) bytes while it runs.
fn part_memory(
    config: &Config,
    work: &Work,
    frame: f64,
    steps: f64,
    rates: &mut Rates,
) -> Result<(f64, f64)> {
    Ok(match work {
        // Two groups of episodes' frames in flight: one rendering, the last one being written.
        Work::Generate { load, .. } => (
            rates.env_memory(config, load)? + 2.0 * load.envs as f64 * (steps + 1.0) * frame,
            0.0,
        ),
        Work::Train { shape, .. } => (0.0, rates.graph_memory(shape, "train_step")?),
        Work::Encode { shape, .. } => (0.0, rates.graph_memory(shape, "encode")?),
        Work::Rollout { load, policy, .. } => {
            let mut device = 0.0;
            for (shape, graph) in policy {
                device += rates.graph_memory(shape, graph)?;
            }
            (rates.env_memory(config, load)?, device)
        }
    })
}

/// What a stage holds throughout, beside its largest part: (host, device) bytes.
fn held_by_stage(
    config: &Config,
    device: Device,
    stage: &str,
    frame: f64,
    steps: f64,
) -> (f64, f64) {
    let Some(data) = &config.data else {
        return (0.0, 0.0);
    };
    let episode = (steps + 1.0) * frame;
    match stage {
        "pretrain" => {
            let train = data.max_episodes.map_or(data.pretrain_episodes, |cap| {
                cap.min(data.pretrain_episodes)
            }) as f64
                * episode;
            let validation = super::validation_episodes(config) as f64 * episode;
            let in_memory = |bytes: f64| match bytes > data.in_memory_gb * 1e9 {
                true => crate::data::STREAM_CACHE_BYTES as f64,
                false => bytes,
            };
            let mut host = in_memory(train) + in_memory(validation);
            let mut device_bytes = 0.0;
            if let Some(rows) = config.pretrain.as_ref().and_then(|p| p.device_frames) {
                // The upload moves the frames into pages padded with untouched zero pages to the
                // gather's capacity, freeing each episode's as it goes. The CPU uses the pages in
                // place, so the set's frames are held once; a GPU allocates the whole capacity,
                // and the host's pages go once copied.
                let frames = train.min(rows as f64 * frame);
                match device {
                    Device::Cpu => {
                        // A streamed set's cache is not the set's frames, and stays.
                        if in_memory(train) == train {
                            host -= train;
                        }
                        device_bytes += frames;
                    }
                    _ => device_bytes += rows as f64 * frame,
                }
            }
            (host, device_bytes)
        }
        "probe" => {
            let episodes = config.probe.as_ref().map_or(0, |p| p.episodes)
                + super::validation_episodes(config);
            (episodes as f64 * episode, 0.0)
        }
        "finetune" => {
            let heads = config.finetune_seed_indices().len() as f64;
            let episodes = config.finetune.as_ref().map_or(0, |f| f.episodes) as f64;
            (heads * episodes * episode, 0.0)
        }
        _ => (0.0, 0.0),
    }
}

/// The larger of two figures, NaN (unknown) if either is.
fn largest(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unknown_figure_stays_unknown() {
        assert_eq!(largest(1.0, 2.0), 2.0);
        assert!(largest(f64::NAN, 2.0).is_nan());
        assert!(largest(1.0, f64::NAN).is_nan());
        let stages = [
            StageMemory {
                stage: "generate",
                host: 3.0,
                device: 0.0,
            },
            StageMemory {
                stage: "pretrain",
                host: 2.0,
                device: 5.0,
            },
        ];
        assert_eq!(peak(&stages), (3.0, 5.0));
    }
}
