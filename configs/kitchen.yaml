# The Franka kitchen (REFERENCE.md §1.3), the paper's defaults (§6).
name: kitchen
seed: 0
env:
  name: kitchen
  image_size: 120
  action_dim: 9
  target_dim: 30
  state_dim: 30
data:
  pretrain_episodes: 450
  finetune_episodes: 15
  finetune_seeds: 5
pretrain:
  objectives: [id, bc, fd_i, fd_e, cont]
  nsteps: [1]
  steps: 200000
  batch_size: 256
  batch_overrides: {fd_e: 128}
  lr: 1.0e-3
finetune:
  representations: [id, bc, fd_i, fd_e, cont, pixels_aug, states]
  episodes: 10
  steps: 10000
  batch_size: 256
  lr: 1.0e-3
eval:
  num_envs: 25
  episodes: 50
