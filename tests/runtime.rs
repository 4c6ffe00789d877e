//! The runtime keeps the training state on the device: train_step's state inputs are donated (XLA
//! reuses their memory for the new state), while the batch, rng and hparams are only borrowed.

use idx::artifacts::Artifacts;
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
