# Meta-World door: pretrain on door-open, -close, -unlock; finetune on door-lock (docs/reference.md §1.2), the paper's defaults (§6).
name: door
seed: 0
env:
  name: door
  image_size: 120
  action_dim: 4
  target_dim: 18
  state_dim: 21
  in_distribution: false  # true adds the evaluation tasks to pretraining (the ablation)
data:
  pretrain_episodes: 1000
  finetune_episodes: 20
  finetune_contexts: 20
  finetune_seeds: 5
pretrain:
  objectives: [id, bc, fd_i, fd_e, cont]
  nsteps: [1]
  steps: 100000
  batch_size: 256
  batch_overrides: {fd_e: 128}
  lr: 1.0e-3
  # The pretraining set on the device: at most 1000 episodes x 251 observations (10.8 GB).
  device_frames: 251000
finetune:
  representations: [id, bc, fd_i, fd_e, cont, pixels_aug, states]
  episodes: 10
  steps: 10000
  batch_size: 256
  lr: 1.0e-3
eval:
  num_envs: 20
  episodes: 100
