# The point-mass study's decisive setting (docs/results/point_mass_steps.md) on frames drawn as the
# reference draws them (render.fast: false, MuJoCo's defaults: shadows, reflections, 4x
# multisampling; configs/point_mass_48.yaml draws the fast way, as the study did): the 48 px,
# 1000-episode data regenerated, ID at 4000 steps with the reference's crop, and the Pixels+Aug and
# States baselines on the same five finetuning sets (5 seeds x 2 demos x 50 rollouts). On 2 CPU
# cores about 2 hours with --workers 2; a rerun resumes.
name: point_mass_reference_render
grids:
  - base: [../configs/point_mass_48.yaml]
    representation: [pixels_aug, states]
    seed: [0, 1, 2, 3, 4]
    set:
      render.fast: [false]
  - base: [../configs/point_mass_48.yaml]
    representation: [id]
    pretrain_steps: [4000]
    seed: [0, 1, 2, 3, 4]
    set:
      render.fast: [false]
