# The point mass at 48 px with the paper's data sizes, for the pretraining-steps study
# (sweeps/point_mass_steps.yaml, docs/results/point_mass_steps.md): 1000 pretraining episodes, and the
# paper's finetuning protocol of 5 seeds x 2 demonstrations x 50 evaluation rollouts. Reduced from
# configs/point_mass.yaml so that 2 CPU cores can run it: 48 px images (not 84), batch 64 (not 256),
# thousands of pretraining steps (not 100k) and 1000 finetuning steps (not 10k).
name: point_mass_48
seed: 0
env:
  name: point_mass
  image_size: 48
  action_dim: 2
  target_dim: 2
  state_dim: 2
data:
  pretrain_episodes: 1000
  finetune_episodes: 2
  finetune_seeds: 5
pretrain:
  objectives: [id, bc]
  nsteps: [1]
  steps: 4000
  batch_size: 64
  # Scaled by batch / 256, as in the reference: a peak of 1e-3, the paper's.
  lr: 4.0e-3
  checkpoint_every: 500
finetune:
  representations: [id, bc, pixels_aug, states]
  episodes: 2
  steps: 1000
  batch_size: 64
  lr: 8.0e-3
  checkpoint_every: 500
  head_batches: [5]
eval:
  num_envs: 10
  episodes: 50
probe:
  episodes: 200
  steps: 2000
  batch_size: 64
  lr: 4.0e-3
# Drawn the fast way (no shadows, reflections or multisampling), as the study's published rows were;
# sweeps/point_mass_reference_render.yaml draws its decisive setting the reference's way
# (render.fast: false) beside them (docs/deviations.md, Rendering).
render:
  fast: true
