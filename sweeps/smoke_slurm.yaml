# tests/slurm.rs submits this to a one-node SLURM cluster as a 2-task job array: ID and States,
# 2 seeds each, on the real point mass at 48 px.
name: smoke_slurm
grids:
  - base: [../configs/smoke_sweep.yaml]
    representation: [id, states]
    seed: [0, 1]
