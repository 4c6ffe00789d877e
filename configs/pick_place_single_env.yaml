# The pick-place encoder and policy head exported at inference batch 1: the baseline of one policy
# call per environment per step for `idx bench eval --config configs/pick_place.yaml
# --single-config configs/pick_place_single_env.yaml`, and the gather of `idx bench sampler`'s
# device-resident case (its default store: 100 episodes x 251 observations). Not a run config.
name: pick_place_single_env
seed: 0
env:
  name: pick_place
  image_size: 120
  action_dim: 4
  target_dim: 18
  state_dim: 18
pretrain:
  objectives: [id]
  nsteps: [1]
  steps: 1
  batch_size: 256
  lr: 1.0e-3
  device_frames: 25100
finetune:
  representations: [id]
  episodes: 1
  steps: 1
  batch_size: 256
  lr: 1.0e-3
eval:
  num_envs: 1
