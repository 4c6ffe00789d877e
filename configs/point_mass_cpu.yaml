# CPU-scale point mass: every representation, at most an hour on 2 cores. Smaller than
# configs/point_mass.yaml, and says how: 48 px images (not 84), 200 pretraining episodes (not 1000),
# 1000 pretraining and finetuning steps at batch 64 (not 100k / 10k at 256, with the peak lr raised
# to 2e-3 so that 1000 steps can learn), 50 evaluation rollouts per policy (not 100).
# Finetuning follows the paper: 2 demos per seed, 5 seeds.
name: point_mass_cpu
seed: 0
env:
  name: point_mass
  image_size: 48
  action_dim: 2
  target_dim: 2
  state_dim: 2
data:
  pretrain_episodes: 200
  finetune_episodes: 10
  finetune_seeds: 5
pretrain:
  objectives: [id, bc, fd_i, fd_e, cont]
  nsteps: [1]
  steps: 1000
  batch_size: 64
  # Scaled by batch / 256, as in the reference: a peak of 2e-3.
  lr: 8.0e-3
  checkpoint_every: 250
finetune:
  representations: [id, bc, fd_i, fd_e, cont, pixels_aug, states]
  episodes: 2
  steps: 1000
  batch_size: 64
  lr: 8.0e-3
  checkpoint_every: 250
eval:
  num_envs: 10
  episodes: 50
# Drawn the fast way (no shadows, reflections or multisampling): not the paper's pixels, but a
# tenth to a thirtieth of the render time on a CPU's llvmpipe (docs/deviations.md, Rendering).
render:
  fast: true
