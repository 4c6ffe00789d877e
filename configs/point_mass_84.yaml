# configs/point_mass_48.yaml at the paper's 84 px, for the resolution arm of the pretraining-steps
# study (sweeps/point_mass_steps.yaml, docs/results/point_mass_steps.md): the same data sizes,
# batch, lr and finetuning protocol, so that only the image size differs. At 84 px the mass is
# 2.7 px across (1.5 px at 48) and the reference's 8 px crop pad is 10% of the frame (17% at 48).
name: point_mass_84
seed: 0
env:
  name: point_mass
  image_size: 84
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
