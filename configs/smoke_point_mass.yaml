# Tiny pretraining on real point-mass expert data (MuJoCo physics and rendering); used by the tests.
name: smoke_point_mass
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
  steps: 200
  batch_size: 16
  # The reference scales lr by batch / 256; at batch 16 that would crawl, so the smoke run raises it.
  lr: 3.0e-2
eval:
  num_envs: 4
finetune:
  representations: [id]
  episodes: 2
  steps: 300
  batch_size: 16
  lr: 3.0e-2
# Drawn the fast way (no shadows, reflections or multisampling): not the paper's pixels, but a
# tenth to a thirtieth of the render time on a CPU's llvmpipe (docs/deviations.md, Rendering).
render:
  fast: true
