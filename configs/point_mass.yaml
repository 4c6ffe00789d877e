# Point mass (docs/reference.md §1.1), the paper's defaults (§6).
name: point_mass
seed: 0
env:
  name: point_mass
  image_size: 84
  action_dim: 2
  target_dim: 2
  state_dim: 2
data:
  pretrain_episodes: 1000
  finetune_episodes: 10
  finetune_seeds: 5
pretrain:
  objectives: [id, bc, fd_i, fd_e, cont]
  nsteps: [1]
  steps: 100000
  batch_size: 256
  batch_overrides: {fd_e: 128}
  lr: 1.0e-3
  # The pretraining set on the device (1000 episodes x 101 observations, 2.1 GB of pixels).
  device_frames: 101000
finetune:
  representations: [id, bc, fd_i, fd_e, cont, pixels_aug, states]
  episodes: 2
  steps: 10000
  batch_size: 256
  lr: 1.0e-3
eval:
  num_envs: 20
  episodes: 100
