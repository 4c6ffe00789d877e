# The Franka kitchen (docs/reference.md §1.3), the paper's defaults (§6), on data idx makes itself:
# its scripted demonstrator (src/envs/kitchen/demonstrator.rs) on the 24 relay task sets, 21 of them
# for pretraining and split 0's ordering (m-k-s-sl) for finetuning and evaluation. These are NOT
# the paper's human demonstrations, so its numbers are not the paper's; configs/kitchen_relay.yaml
# runs on the imported relay data instead. The demonstrator completes all four subtasks in 480 of
# 480 seeded episodes (docs/kitchen.md); any failed episode would be kept and flagged.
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
  # The pretraining set on the device: at most 450 episodes x 281 observations (5.5 GB).
  device_frames: 126450
finetune:
  representations: [id, bc, fd_i, fd_e, cont, pixels_aug, states]
  episodes: 10
  steps: 10000
  # The reference finetunes the kitchen's scratch baselines for 30k steps (docs/reference.md §10).
  steps_overrides: {pixels_aug: 30000, states: 30000}
  batch_size: 256
  lr: 1.0e-3
eval:
  num_envs: 25
  episodes: 50
