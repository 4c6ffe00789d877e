# Tiny shapes that still run every real component; used by the tests.
name: smoke
seed: 0
env:
  name: synthetic
  image_size: 48
  action_dim: 2
  target_dim: 2
  state_dim: 2
pretrain:
  objectives: [id, bc, fd_i, fd_e, cont]
  nsteps: [1, 2]
  steps: 300
  batch_size: 16
  # The reference scales lr by batch / 256; at batch 16 that would crawl, so the smoke run raises it.
  lr: 3.0e-2
finetune:
  representations: [id, bc, fd_i, fd_e, cont, pixels_aug, states]
  steps: 300
  batch_size: 16
  lr: 3.0e-2
eval:
  num_envs: 4
