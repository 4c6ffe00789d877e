# The frozen ResNet-18 baselines (ImageNet, R3M) on brought weights, tiny, for tests/weights.rs: it
# writes random weights in torchvision's layout and points these paths at them. With real weights
# (README: Bring your own weights), the same keys run the paper's baselines.
name: smoke_weights
seed: 0
env:
  name: point_mass
  image_size: 48
  action_dim: 2
  target_dim: 2
  state_dim: 2
data:
  pretrain_episodes: 2
  finetune_episodes: 1
  finetune_seeds: 1
  eval_contexts: 2
finetune:
  representations: [imagenet, r3m]
  weights:
    imagenet: weights/resnet18_imagenet.safetensors
    r3m: weights/r3m_resnet18.safetensors
  episodes: 1
  steps: 60
  batch_size: 16
  lr: 3.0e-2
  checkpoint_every: 20
eval:
  num_envs: 4
  episodes: 4
# Drawn the fast way (no shadows, reflections or multisampling): not the paper's pixels, but a
# tenth to a thirtieth of the render time on a CPU's llvmpipe (docs/deviations.md, Rendering).
render:
  fast: true
