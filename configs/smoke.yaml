# Tiny shapes that still run every real component: `idx run` on the real point mass (48 px), every
# stage and representation; the learning and parity tests also use its shapes with synthetic batches
# (smoke_nstep.yaml adds the n-step ones).
name: smoke
seed: 0
env:
  name: point_mass
  image_size: 48
  action_dim: 2
  target_dim: 2
  state_dim: 2
data:
  pretrain_episodes: 8
  finetune_episodes: 4
  finetune_seeds: 2
  eval_contexts: 4
pretrain:
  objectives: [id, bc, fd_i, fd_e, cont]
  nsteps: [1]
  steps: 150
  batch_size: 16
  # The reference scales lr by batch / 256; at batch 16 that would crawl, so the smoke run raises it.
  lr: 3.0e-2
  checkpoint_every: 50
  # Device-resident sampling (8 episodes x 101 observations): the run tests exercise it, and
  # tests/run.rs checks it trains exactly as host sampling does.
  device_frames: 808
finetune:
  representations: [id, bc, fd_i, fd_e, cont, pixels_aug, states]
  # The head also exported vmapped over 4 heads (tests/heads.rs) and 80 (`idx bench heads`).
  head_batches: [4, 80]
  episodes: 2
  steps: 150
  batch_size: 16
  lr: 3.0e-2
  checkpoint_every: 50
eval:
  num_envs: 4
  episodes: 4
# Drawn the fast way (no shadows, reflections or multisampling): not the paper's pixels, but a
# tenth to a thirtieth of the render time on a CPU's llvmpipe (docs/deviations.md, Rendering).
render:
  fast: true
