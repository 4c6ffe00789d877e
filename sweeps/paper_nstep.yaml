# The paper's n-step ablation (docs/reference.md §7 `pretrain_sweep_nstep`): ID and FD-i with horizons
# 1, 2, 5 and 10 on 100 pretraining episodes. The reference merged n = 1 encoders trained on 1000
# episodes into this figure (docs/reference.md §8.5); here every horizon uses the same 100.
name: paper_nstep
grids:
  - base: [../configs/point_mass.yaml, ../configs/pick_place.yaml, ../configs/door.yaml]
    representation: [id, fd_i]
    pretrain_episodes: [100]
    nstep: [1, 2, 5, 10]
    seed: [0, 1, 2, 3, 4]
