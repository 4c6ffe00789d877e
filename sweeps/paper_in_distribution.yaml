# The paper's in-distribution ablation (docs/reference.md §7 `pretrain_sweep_data_all`): pretraining
# with and without the evaluation contexts, on the datasets that hold them out. Both arms use the
# default pretraining sizes; the reference's door-all pretrained on 100 episodes instead.
name: paper_in_distribution
grids:
  - base: [../configs/door.yaml]
    representation: [id, bc, fd_i, fd_e, cont]
    in_distribution: [false, true]
    seed: [0, 1, 2, 3, 4]
  - base: [../configs/metaworld_ml45.yaml, ../configs/metaworld_r3m.yaml]
    representation: [id, bc, fd_i, fd_e, cont]
    in_distribution: [false, true]
    context: [0, 1, 2, 3, 4]
    seed: [0, 1, 2, 3, 4]
  - base: [../configs/kitchen.yaml]
    representation: [id, bc, fd_i, fd_e, cont]
    in_distribution: [false, true]
    context: [0, 1, 2]
    seed: [0, 1, 2, 3, 4]
