# When does ID pay off on the point mass? (docs/results/point_mass_steps.md) configs/point_mass_48.yaml
# at 48 px and 1000 pretraining episodes: the peak lr for ID at 1000 steps, ID and BC encoders at
# 1k, 4k and 16k pretraining steps and three crop ablations of ID, beside Pixels+Aug and States on
# the same five finetuning sets (5 seeds x 2 demos x 50 rollouts); then ID at 84 px and 1k steps
# (configs/point_mass_84.yaml). Grids run in file order; on 2 CPU cores the 48 px grids take 4 to 5
# hours (--workers 2) and the 84 px arm about an hour, and a rerun resumes the sweep.
name: point_mass_steps
grids:
  # The learning rate: ID at 1000 steps, three peaks (0.5e-3, 1e-3 and 2.5e-3 after batch scaling).
  - base: [../configs/point_mass_48.yaml]
    representation: [id]
    pretrain_steps: [1000]
    pretrain_lr: [2.0e-3, 4.0e-3, 1.0e-2]
    seed: [0, 1, 2, 3, 4]
  # The scratch baselines, trained on the same finetuning sets.
  - base: [../configs/point_mass_48.yaml]
    representation: [pixels_aug, states]
    seed: [0, 1, 2, 3, 4]
  - base: [../configs/point_mass_48.yaml]
    representation: [id]
    pretrain_steps: [4000]
    seed: [0, 1, 2, 3, 4]
  # The crops, on ID at 4000 steps: o and o' cropped independently after an 8 px pad (the
  # reference's, above), no crop, one crop shared by o and o', and a pad scaled to 48 px.
  - base: [../configs/point_mass_48.yaml]
    representation: [id]
    pretrain_steps: [4000]
    crop: [{pad: 0}, {pad: 8, shared: true}]
    seed: [0, 1, 2, 3, 4]
  # The curve's longest point (1000 and 4000 steps are above).
  - base: [../configs/point_mass_48.yaml]
    representation: [id]
    pretrain_steps: [16000]
    seed: [0, 1, 2, 3, 4]
  - base: [../configs/point_mass_48.yaml]
    representation: [bc]
    pretrain_steps: [1000, 4000]
    seed: [0, 1, 2, 3, 4]
  - base: [../configs/point_mass_48.yaml]
    representation: [id]
    pretrain_steps: [4000]
    crop: [{pad: 4}]
    seed: [0, 1, 2, 3, 4]
  - base: [../configs/point_mass_48.yaml]
    representation: [bc]
    pretrain_steps: [16000]
    seed: [0, 1, 2, 3, 4]
  # Resolution: ID at the paper's 84 px against ID at 48 px, both at 1k steps (the most an 84 px
  # encoder's pretraining fits beside the rest on 2 cores: ~0.4 steps/s).
  - base: [../configs/point_mass_84.yaml]
    representation: [id]
    pretrain_steps: [1000]
    seed: [0, 1, 2, 3, 4]
