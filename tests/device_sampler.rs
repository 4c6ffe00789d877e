//! Device-resident sampling (`pretrain.device_frames`): the exported gather builds, on the device,
//! exactly the batch the host sampler builds from the same draws (o, o', the clamped n-step action
//! stack and the target, byte for byte), for every pretraining batch layout, from a set moved to
//! the device (the host's episodes keep no frames); a dataset larger than
//! the device arrays is refused with the size it needs. `tests/run.rs` checks that a whole
//! pretraining stage trains identically on both paths.

use idx::artifacts::{Artifacts, ShapeKey};
use idx::config::Config;
use idx::data::{DeviceDataset, Episode, Gather, TransitionSampler};
use idx::runtime::{Client, Device};
use idx::seeded::SplitMix64;

mod common;
use common::root;

/// An episode of `len` transitions whose every pixel, action and target is distinct.
fn episode(e: usize, len: usize) -> Episode {
    let frame = 48 * 48 * 3;
    Episode {
        image_size: 48,
        action_dim: 2,
        target_dim: 2,
        state_dim: 2,
        frames: (0..(len + 1) * frame)
            .map(|i| ((i / frame) * 7 + e * 31 + i % 5) as u8)
            .collect(),
        actions: (0..len)
            .flat_map(|t| [(e * 1000 + t) as f32, -(t as f32) - 0.5])
            .collect(),
        targets: (0..=len)
            .flat_map(|t| [(e * 100 + t) as f32, 0.25])
            .collect(),
        states: vec![0.0; (len + 1) * 2],
        successes: vec![false; len + 1],
    }
}

/// Every pretraining stage of `config`: host and device batches from the same seeds agree.
fn check_config(config: &str, episodes: Vec<Episode>) {
    let config = Config::load(&root().join(config)).unwrap();
    let artifacts = Artifacts::open(&root().join("artifacts")).unwrap();
    let client = Client::open(Device::Cpu).unwrap();
    let sampler = TransitionSampler::new(&episodes).unwrap();
    let objectives: Vec<&str> = config
        .pretrain
        .as_ref()
        .unwrap()
        .objectives
        .iter()
        .map(|o| o.name())
        .collect();
    let stages: Vec<ShapeKey> = config
        .shape_keys()
        .into_iter()
        .filter(|k| objectives.contains(&k.objective.as_str()))
        .collect();
    assert!(!stages.is_empty());
    let first = artifacts
        .shape_set(&config.gather_key(&stages[0]).unwrap())
        .unwrap();
    // Moved to the device: the host copy keeps no frames, and its lengths still draw the picks.
    let mut moved = episodes.clone();
    let dataset =
        DeviceDataset::upload_moving(&client, first, &mut moved, "device_frames").unwrap();
    assert!(moved.iter().all(|e| e.frames.is_empty()));
    let moved_sampler = TransitionSampler::new(&moved).unwrap();
    for key in &stages {
        let set = artifacts.shape_set(key).unwrap();
        let gather_set = artifacts
            .shape_set(&config.gather_key(key).unwrap())
            .unwrap();
        let gather = Gather::new(&artifacts, &client, gather_set, &dataset, &set.batch).unwrap();
        for seed in 0..5 {
            let host = sampler
                .sample(&set.batch, &mut SplitMix64::new(seed))
                .unwrap();
            let indices = gather
                .sample(&dataset.rows, &moved_sampler, &mut SplitMix64::new(seed))
                .unwrap();
            let device = gather.batch(&client, &dataset, &indices).unwrap();
            assert_eq!(device.len(), host.0.len());
            for (array, buffer) in host.0.iter().zip(&device) {
                assert!(
                    buffer.to_bytes().unwrap() == array.bytes,
                    "{}: {} differs between the host and the device gather (seed {seed})",
                    key.key(),
                    array.spec.name
                );
            }
        }
    }
}

#[test]
fn the_device_gather_equals_the_host_sampler() {
    // Lengths that put transitions at both ends of the array, and short episodes whose n-step
    // stacks and o' clamp at the end.
    let lengths = [100, 1, 3, 250, 2, 97];
    let episodes: Vec<Episode> = lengths
        .iter()
        .enumerate()
        .map(|(e, &l)| episode(e, l))
        .collect();
    // 459 observations fit smoke.yaml's 808 rows (n = 1: ID with o', BC and Cont without).
    check_config("configs/smoke.yaml", episodes.clone());
    // n = 2, in smoke_nstep.yaml's 400 rows.
    check_config("configs/smoke_nstep.yaml", episodes[1..5].to_vec());
}

#[test]
fn a_dataset_larger_than_the_device_arrays_is_refused() {
    let config = Config::load(&root().join("configs/smoke.yaml")).unwrap();
    let artifacts = Artifacts::open(&root().join("artifacts")).unwrap();
    let client = Client::open(Device::Cpu).unwrap();
    let key = config
        .shape_keys()
        .into_iter()
        .find(|k| k.objective == "gather")
        .unwrap();
    let set = artifacts.shape_set(&key).unwrap();
    let episodes: Vec<Episode> = (0..9).map(|e| episode(e, 100)).collect();
    let error = DeviceDataset::upload(
        &client,
        set,
        &episodes,
        "pretrain.device_frames of smoke.yaml",
    )
    .err()
    .expect("909 observations do not fit 808 rows");
    let message = format!("{error:#}");
    assert!(
        message.contains("909 observations")
            && message.contains("pretrain.device_frames of smoke.yaml = 808")
            && message.contains("make export"),
        "{message}"
    );
}
