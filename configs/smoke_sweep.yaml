# The base of sweeps/smoke.yaml: smoke.yaml's shapes (no extra graphs to export) with fewer steps,
# so that the test suite's sweep of 8 runs stays short.
name: smoke_sweep
seed: 0
env:
  name: point_mass
  image_size: 48
  action_dim: 2
  target_dim: 2
  state_dim: 2
data:
  pretrain_episodes: 8
  finetune_episodes: 2
  finetune_seeds: 2
  eval_contexts: 4
pretrain:
  objectives: [id]
  steps: 60
  batch_size: 16
  lr: 3.0e-2
  checkpoint_every: 20
finetune:
  representations: [id, pixels_aug]
  # The sweep's four ID runs (2 sizes x 2 seeds) share one process and, where measurement says
  # it pays, one vmapped learner of 4 heads (exported for smoke.yaml).
  head_batches: [4]
  episodes: 2
  steps: 60
  batch_size: 16
  lr: 3.0e-2
  checkpoint_every: 20
eval:
  num_envs: 4
  episodes: 4
# The representation probes, tiny: state and ID features regressed each way (4 probes, shared by
# the sweep's ID runs).
probe:
  episodes: 8
  steps: 60
  batch_size: 16
  lr: 3.0e-2
  checkpoint_every: 20
# Drawn the fast way (no shadows, reflections or multisampling): not the paper's pixels, but a
# tenth to a thirtieth of the render time on a CPU's llvmpipe (docs/deviations.md, Rendering).
render:
  fast: true
