//! The manifest serves every shipped config and sweep: Rust derives the same shape keys from
//! configs/*.yaml and the runs of sweeps/*.yaml as the exporter did, and every graph's module is on
//! disk.

use idx::artifacts::Artifacts;
use idx::config::Config;
use std::collections::BTreeSet;
use std::path::Path;

#[test]
fn rust_and_exporter_derive_the_same_shape_sets() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let artifacts = Artifacts::open(&root.join("artifacts")).unwrap();
    let mut configs = Vec::new();
    for entry in std::fs::read_dir(root.join("configs")).unwrap() {
        configs.push(Config::load(&entry.unwrap().path()).unwrap());
    }
    for entry in std::fs::read_dir(root.join("sweeps")).unwrap() {
        let sweep = idx::sweep::Sweep::load(&entry.unwrap().path()).unwrap();
        configs.extend(sweep.runs.into_iter().map(|run| run.config));
    }
    let mut needed = BTreeSet::new();
    for config in configs {
        for key in config.shape_keys() {
            let set = artifacts.shape_set(&key).unwrap();
            for (graph, spec) in &set.graphs {
                for platform in ["cpu", "cuda"] {
                    let file = &spec.files[platform].file;
                    assert!(
                        artifacts.dir.join(file).is_file(),
                        "{} {graph}: {file} missing",
                        key.key()
                    );
                }
            }
            needed.insert(key.key());
        }
    }
    let exported: BTreeSet<String> = artifacts.manifest.shape_sets.keys().cloned().collect();
    assert_eq!(
        needed, exported,
        "Rust's and jax_export/shapes.py's shape sets differ"
    );
}

#[test]
fn reference_parameter_counts_reach_the_manifest() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let artifacts = Artifacts::open(&root.join("artifacts")).unwrap();
    let sets = &artifacts.manifest.shape_sets;
    // docs/reference.md §9 at 84 px, A = 2, t = 2 (FD-i without the reference's untrained second encoder).
    assert_eq!(sets["id-px84-a2-t2-s0-n1-b256-k20"].total_params(), 590_788);
    assert_eq!(sets["bc-px84-a2-t2-s0-n1-b256-k20"].total_params(), 574_404);
    assert_eq!(
        sets["fd_e-px84-a2-t2-s0-n1-b128-k20"].total_params(),
        1_116_135
    );
    assert_eq!(
        sets["fd_i-px84-a2-t2-s0-n1-b256-k20"].total_params(),
        1_358_852 - 487_168
    );
    assert_eq!(
        sets["id-px120-a4-t18-s0-n1-b256-k20"].param_counts["encoder"],
        487_168
    );
    assert_eq!(
        sets["pixels_aug-px120-a4-t0-s0-n1-b256-k20"].total_params(),
        570_628
    );
}
