//! The runtime keeps the training state on the device: train_step's state inputs are donated (XLA
//! reuses their memory for the new state), while the batch, rng and hparams are only borrowed.

use idx::artifacts::Artifacts;
use idx::compile_cache::Origin;
use idx::config::{Config, Objective};
use idx::runtime::{Client, Device};
use idx::seeded::jax_key_data;
use idx::train::synthetic_batch;
use std::path::Path;

#[test]
fn train_step_donates_state_and_borrows_the_batch() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = Config::load(&root.join("configs/smoke.yaml")).unwrap();
    let artifacts = Artifacts::open(&root.join("artifacts")).unwrap();
    let set = artifacts
        .shape_set(&config.pretrain_key(Objective::Id).unwrap())
        .unwrap();
    let client = Client::open(Device::Cpu).unwrap();
    let init = artifacts.compile(&client, set, "init").unwrap();
    let train = artifacts.compile(&client, set, "train_step").unwrap();

    let rng = client.upload_u32(&jax_key_data(3), &[2]).unwrap();
    let hparams = client.upload_f32(&[1e-3, 100.0], &[2]).unwrap();
    let state = init.execute(Vec::new(), &[&rng]).unwrap();
    assert_eq!(state.len(), set.num_state);
    assert_eq!(
        set.graph("train_step").unwrap().donated.len(),
        set.num_state
    );

    let host = synthetic_batch(&set.batch, 5).unwrap();
    let batch = host.upload(&client).unwrap();
    let mut borrowed: Vec<_> = batch.iter().collect();
    borrowed.push(&rng);
    borrowed.push(&hparams);
    let (outputs, consumed) = train.execute_counting_donations(state, &borrowed).unwrap();
    assert_eq!(
        consumed, set.num_state,
        "every state buffer should be donated"
    );
    assert_eq!(outputs.len(), set.num_state + 1);
    for (device, array) in batch.iter().zip(&host.0) {
        assert!(!device.is_deleted());
        assert_eq!(
            device.to_bytes().unwrap(),
            array.bytes,
            "{} changed",
            array.spec.name
        );
    }
    // The step counter, the state's last array, advanced from 0 to 1.
    let step = outputs[set.num_state - 1].to_bytes().unwrap();
    assert_eq!(i32::from_le_bytes(step[..4].try_into().unwrap()), 1);
}

/// Trains the smoke config's States set for 5 steps with graphs from `cache`; returns the losses
/// and how each graph was obtained.
fn train_states(cache: &Path) -> (Vec<f32>, std::collections::BTreeMap<Origin, usize>) {
    use idx::train::{Learner, Schedule};
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = Config::load(&root.join("configs/smoke.yaml")).unwrap();
    let mut artifacts = Artifacts::open(&root.join("artifacts")).unwrap();
    artifacts.cache = idx::compile_cache::CompileCache::at(cache);
    let key = config
        .shape_keys()
        .into_iter()
        .find(|k| k.objective == "states")
        .unwrap();
    let set = artifacts.shape_set(&key).unwrap();
    let client = Client::open(Device::Cpu).unwrap();
    let schedule = Schedule {
        lr: 1e-3,
        total_steps: 5,
    };
    let mut learner = Learner::new(&artifacts, &client, set, 0, schedule).unwrap();
    let losses = (0..5)
        .map(|step| {
            let batch = synthetic_batch(&set.batch, step).unwrap();
            learner
                .step(&batch.upload(&client).unwrap())
                .unwrap()
                .loss()
        })
        .collect();
    (losses, artifacts.compile_origins())
}

fn cache_entries(cache: &Path) -> Vec<std::path::PathBuf> {
    let mut entries: Vec<_> = std::fs::read_dir(cache.join("executables"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    entries
}

#[test]
fn the_compile_cache_reloads_what_it_stored_and_replaces_bad_entries() {
    let cache = tempfile::tempdir().unwrap();
    let (compiled, origins) = train_states(cache.path());
    assert_eq!(origins.get(&Origin::Compiled), Some(&3), "{origins:?}");
    let entries = cache_entries(cache.path());
    assert_eq!(entries.len(), 3, "one entry per graph");

    let (cached, origins) = train_states(cache.path());
    assert_eq!(origins.get(&Origin::Cached), Some(&3), "{origins:?}");
    assert_eq!(
        cached, compiled,
        "a cached executable trains bit for bit the same"
    );

    // A flipped byte in one entry: that graph is compiled again and its entry rewritten.
    let mut bytes = std::fs::read(&entries[0]).unwrap();
    let middle = bytes.len() / 2;
    bytes[middle] ^= 0xff;
    std::fs::write(&entries[0], &bytes).unwrap();
    let (losses, origins) = train_states(cache.path());
    assert_eq!(losses, compiled);
    assert_eq!(
        (origins.get(&Origin::Cached), origins.get(&Origin::Replaced)),
        (Some(&2), Some(&1)),
        "{origins:?}"
    );
    // Another graph's whole entry under this graph's name is refused too.
    std::fs::copy(&entries[1], &entries[0]).unwrap();
    let (losses, origins) = train_states(cache.path());
    assert_eq!(losses, compiled);
    assert_eq!(origins.get(&Origin::Replaced), Some(&1), "{origins:?}");
    // The rewritten entries are trusted again.
    let (_, origins) = train_states(cache.path());
    assert_eq!(origins.get(&Origin::Cached), Some(&3), "{origins:?}");
}
