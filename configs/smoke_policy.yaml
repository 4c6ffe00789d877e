# The learning test's run (tests/policy_success.rs): Pixels+Aug and States finetuned from scratch on
# real point-mass demonstrations at 48 px, then rolled out in MuJoCo. Their success must clear floors
# calibrated over run seeds 0-11 (docs/tests.md), so a broken learner, data path or evaluation fails.
# It has no pretraining: the one pretraining episode is only what every run's data section generates.
name: smoke_policy
seed: 0
env:
  name: point_mass
  image_size: 48
  action_dim: 2
  target_dim: 2
  state_dim: 2
data:
  pretrain_episodes: 1
  finetune_episodes: 10
  finetune_seeds: 1
  eval_contexts: 1
finetune:
  representations: [pixels_aug, states]
  episodes: 10
  steps: 800
  batch_size: 16
  lr: 1.0e-2
  checkpoint_every: 400
eval:
  num_envs: 4
  episodes: 48
# Drawn the fast way (no shadows, reflections or multisampling): not the paper's pixels, but a
# tenth to a thirtieth of the render time on a CPU's llvmpipe (docs/deviations.md, Rendering).
render:
  fast: true
