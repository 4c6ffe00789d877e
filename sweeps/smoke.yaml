# The test suite's sweep (tests/sweep.rs): 2 representations x 2 finetuning sizes x 2 seeds on the
# real point mass at 48 px; one ID pretraining serves its four runs.
name: smoke
grids:
  - base: [../configs/smoke_sweep.yaml]
    representation: [id, pixels_aug]
    finetune_episodes: [1, 2]
    seed: [0, 1]
