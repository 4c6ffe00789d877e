# The paper's representation probes (docs/reference.md §6 `rep_compare_direct`): on each dataset, every
# pretrained representation and the state regressed from each other (the cross-representation
# matrix, representation -> state, state -> representation), on the first 200 pretraining episodes
# for 10k steps; the default finetuning runs of the same bases give the action-prediction probe.
name: paper_probes
grids:
  - base:
      - ../configs/point_mass.yaml
      - ../configs/pick_place.yaml
      - ../configs/door.yaml
      - ../configs/metaworld_ml45.yaml
      - ../configs/metaworld_r3m.yaml
      - ../configs/kitchen.yaml
    probe: {episodes: 200, steps: 10000, batch_size: 256, lr: 1.0e-3}
