# What `make demo` runs on a 2-core CPU (a few minutes after set-up): the whole pipeline on the real
# point mass at 48 px — 100 expert episodes, 250 steps of ID pretraining, then ID, Pixels+Aug and
# States policies finetuned 400 steps on 5 demonstrations for each of 2 seeds, and 20 evaluation
# rollouts each. A CPU-scale taste of configs/point_mass.yaml, not the paper's numbers.
name: demo
seed: 0
env:
  name: point_mass
  image_size: 48
  action_dim: 2
  target_dim: 2
  state_dim: 2
data:
  pretrain_episodes: 100
  finetune_episodes: 10
  finetune_seeds: 2
  eval_contexts: 10
pretrain:
  objectives: [id]
  nsteps: [1]
  steps: 250
  batch_size: 64
  lr: 1.0e-2
  checkpoint_every: 250
finetune:
  representations: [id, pixels_aug, states]
  episodes: 5
  steps: 400
  batch_size: 64
  lr: 1.0e-2
  checkpoint_every: 200
eval:
  num_envs: 10
  episodes: 20
# Drawn the fast way (no shadows, reflections or multisampling): not the paper's pixels, but a
# tenth to a thirtieth of the render time on a CPU's llvmpipe (docs/deviations.md, Rendering).
render:
  fast: true
