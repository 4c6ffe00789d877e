//! The manifest serves every shipped config and sweep: exactly the shape sets that `idx shapes`
//! derives from configs/*.yaml and the runs of sweeps/*.yaml, with every graph's module on disk.

use idx::artifacts::Artifacts;
use std::collections::BTreeSet;
use std::path::Path;

#[test]
fn the_manifest_holds_every_shape_set_the_shipped_configs_and_sweeps_need() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let artifacts = Artifacts::open(&root.join("artifacts")).unwrap();
    let files = |dir: &str| -> Vec<std::path::PathBuf> {
        let mut paths: Vec<_> = std::fs::read_dir(root.join(dir))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        paths.sort();
        paths
    };
    let needed = idx::commands::shapes_of(&files("configs"), &files("sweeps"), &[]).unwrap();
    for key in needed.values() {
        let set = artifacts.shape_set(key).unwrap();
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
    }
    let exported: BTreeSet<String> = artifacts.manifest.shape_sets.keys().cloned().collect();
    let needed: BTreeSet<String> = needed.into_keys().collect();
    assert_eq!(
        needed, exported,
        "the manifest is not the shipped configs' (make export)"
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

/// `idx shapes --set` derives a variant's shape sets: `make paper-smoke`'s paper configs with the
/// ImageNet and R3M baselines add the ResNet-18 and its 512-wide heads, and nothing else changes.
#[test]
fn overrides_give_the_shape_sets_of_a_variant() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let configs = [root.join("configs/point_mass.yaml")];
    let sets: Vec<idx::config::Override> = [
        "finetune.representations=[id, states, imagenet, r3m]",
        "finetune.weights={imagenet: w.safetensors, r3m: w.safetensors}",
    ]
    .iter()
    .map(|s| s.parse().unwrap())
    .collect();
    let plain: BTreeSet<String> = idx::commands::shapes_of(&configs, &[], &[])
        .unwrap()
        .into_keys()
        .collect();
    let variant: BTreeSet<String> = idx::commands::shapes_of(&configs, &[], &sets)
        .unwrap()
        .into_keys()
        .collect();
    let added: Vec<&String> = variant.difference(&plain).collect();
    assert_eq!(
        added,
        [
            "finetune_bc-px0-a2-t0-s512-n1-b256-k20",
            "resnet18-px84-a0-t0-s0-n1-b0-k20"
        ],
        "{variant:?}"
    );
    // The variant finetunes fewer of the paper's representations, but pretrains the same.
    assert!(variant.iter().any(|k| k.starts_with("fd_e-px84")));
    assert!(!variant.iter().any(|k| k.starts_with("pixels_aug")));
}
