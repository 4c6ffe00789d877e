# Tiny shapes on an imported dataset (`idx import lerobot` or `idx import robomimic`): every
# pretraining objective, the baselines and the offline evaluation (no simulator), at the smoke
# config's shapes; the tests import their own small datasets. Task 0 is held out for finetuning;
# the other tasks pretrain.
name: smoke_imported
seed: 0
env:
  name: imported
  image_size: 48
  action_dim: 2
  target_dim: 2
  state_dim: 2
  finetune_task: 0
data:
  import: data/imported
  pretrain_episodes: 8
  finetune_episodes: 2
  finetune_seeds: 2
pretrain:
  objectives: [id, bc, fd_i, fd_e, cont]
  nsteps: [1]
  steps: 150
  batch_size: 16
  # The reference scales lr by batch / 256; at batch 16 that would crawl, so the smoke run raises it.
  lr: 3.0e-2
finetune:
  representations: [id, bc, fd_i, fd_e, cont, pixels_aug, states]
  episodes: 2
  steps: 150
  batch_size: 16
  lr: 3.0e-2
eval:
  # The offline evaluation's batch (the policy's exported batch), as the rollouts' would be.
  num_envs: 4
