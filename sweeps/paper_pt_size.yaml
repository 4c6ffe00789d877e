# The paper's pretraining-size sweep (docs/reference.md §7 `pretrain_sweep_data_size` and
# `finetune_sweep_pt_data_size`): the five pretrained representations at three pretraining sizes per
# dataset, default finetuning sizes, 5 seeds, every evaluation context.
name: paper_pt_size
grids:
  - base: [../configs/point_mass.yaml, ../configs/pick_place.yaml, ../configs/door.yaml]
    representation: [id, bc, fd_i, fd_e, cont]
    pretrain_episodes: [10, 100, 1000]
    seed: [0, 1, 2, 3, 4]
  - base: [../configs/metaworld_ml45.yaml, ../configs/metaworld_r3m.yaml]
    representation: [id, bc, fd_i, fd_e, cont]
    pretrain_episodes: [100, 1000, 10000]
    context: [0, 1, 2, 3, 4]
    seed: [0, 1, 2, 3, 4]
  - base: [../configs/kitchen.yaml]
    representation: [id, bc, fd_i, fd_e, cont]
    pretrain_episodes: [50, 150, 450]
    context: [0, 1, 2]
    seed: [0, 1, 2, 3, 4]
