# What `make demo` runs on a 2-core CPU: ID on a small synthetic batch through the Rust runtime.
name: demo
seed: 0
env:
  name: synthetic
  image_size: 48
  action_dim: 2
  target_dim: 2
  state_dim: 2
pretrain:
  objectives: [id]
  nsteps: [1]
  steps: 300
  batch_size: 32
  lr: 1.0e-2
eval:
  num_envs: 4
