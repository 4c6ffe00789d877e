# The n-step shapes of the smoke run (n = 2) for the parity tests, fed synthetic batches, and the
# n = 2 device-resident gather (tests/device_sampler.rs).
name: smoke_nstep
seed: 0
env:
  name: synthetic
  image_size: 48
  action_dim: 2
  target_dim: 2
  state_dim: 2
pretrain:
  objectives: [id, fd_i]
  nsteps: [2]
  steps: 300
  batch_size: 16
  lr: 3.0e-2
  device_frames: 400
eval:
  num_envs: 4
