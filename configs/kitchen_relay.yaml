# The Franka kitchen on the paper's data: the relay-policy-learning demonstrations as
# play-to-policy preprocessed them, imported first with
#   idx import kitchen --from <dir with observations_seq.npy ...> --out data/kitchen-relay
# `idx run` then draws its datasets from the import (docs/reference.md §1.3): 450 pretraining episodes of
# the 21 contexts that are not evaluation orderings, and 15 finetuning episodes of split 0's
# ordering (m-k-s-sl) per finetuning seed; the rest of each pool, at most 50, is validation.
# Evaluation runs idx's kitchen env (D4RL's rules, noise on) on that ordering.
name: kitchen_relay
seed: 0
env:
  name: kitchen
  image_size: 120
  action_dim: 9
  target_dim: 30
  state_dim: 30
data:
  import: data/kitchen-relay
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
  # The reference finetunes the kitchen's scratch baselines for 30k steps (docs/reference.md §10).
  steps_overrides: {pixels_aug: 30000, states: 30000}
  batch_size: 256
  lr: 1.0e-3
eval:
  num_envs: 25
  episodes: 50
