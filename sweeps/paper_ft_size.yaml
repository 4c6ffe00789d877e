# The paper's finetuning-size sweep (docs/reference.md §7 `finetune_sweep_ft_data_size` and the scratch
# baselines): every representation, Table 2's finetuning sizes per dataset, 5 seeds, every
# evaluation context, at the default pretraining sizes. One encoder per representation and dataset
# serves all of its sizes, seeds and contexts. GPU-scale: 7 x (4x5 x 3 + 4x5x5 x 2 + 4x5x3) runs.
name: paper_ft_size
grids:
  - base: [../configs/point_mass.yaml]
    representation: [id, bc, fd_i, fd_e, cont, pixels_aug, states]
    finetune_episodes: [1, 2, 5, 10]
    seed: [0, 1, 2, 3, 4]
  - base: [../configs/pick_place.yaml, ../configs/door.yaml]
    representation: [id, bc, fd_i, fd_e, cont, pixels_aug, states]
    finetune_episodes: [2, 5, 10, 20]
    seed: [0, 1, 2, 3, 4]
  - base: [../configs/metaworld_ml45.yaml, ../configs/metaworld_r3m.yaml]
    representation: [id, bc, fd_i, fd_e, cont, pixels_aug, states]
    finetune_episodes: [2, 5, 10, 20]
    context: [0, 1, 2, 3, 4]
    seed: [0, 1, 2, 3, 4]
  - base: [../configs/kitchen.yaml]
    representation: [id, bc, fd_i, fd_e, cont, pixels_aug, states]
    finetune_episodes: [2, 5, 10, 15]
    context: [0, 1, 2]
    seed: [0, 1, 2, 3, 4]
