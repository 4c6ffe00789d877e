# Meta-World ML45: pretrain on 45 tasks, finetune on 5 held-out ones (docs/reference.md §1.2), the paper's defaults (§6).
name: metaworld_ml45
seed: 0
env:
  name: metaworld_ml45
  image_size: 120
  action_dim: 4
  target_dim: 18
  state_dim: 21
  finetune_task: 0        # which of the split's five evaluation tasks finetunes (0-4)
  in_distribution: false  # true adds the evaluation tasks to pretraining (the ablation)
data:
  pretrain_episodes: 10000
  finetune_episodes: 20
  finetune_contexts: 20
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
  batch_size: 256
  lr: 1.0e-3
eval:
  num_envs: 20
  episodes: 100
