# The point-mass encoder and policy head exported at inference batch 1, for `idx bench eval`'s
# baseline of one policy call per environment per step. Not a run config.
name: point_mass_single_env
seed: 0
env:
  name: point_mass
  image_size: 84
  action_dim: 2
  target_dim: 2
  state_dim: 2
pretrain:
  objectives: [id]
  nsteps: [1]
  steps: 1
  batch_size: 256
  lr: 1.0e-3
finetune:
  representations: [id]
  episodes: 1
  steps: 1
  batch_size: 256
  lr: 1.0e-3
eval:
  num_envs: 1
