# The shipped default's parts 4 and 5 (docs/model_card.md): part 3 (`default.yaml`) continued on the inputs
# that the shipped human segmenter keeps (`segmenter: shipped`, models/segmenter.py): the points
# that capture and eval give the network with --segment (objects and passers-by mostly removed,
# Loc the mean of the kept points). Same stages and learning rates as part 3; the solver stage
# shorter (its inputs, the refined joints, change least). Part 5: this schedule again from part 4.
model: small
batch_size: 16
vertex_stride: 8
warmup_steps: 200
checkpoint_every: 200
keep_every: 1000
validate_every: 500
val_windows: 48
threads: 2
segmenter: shipped
stages:
  - {name: tbt, steps: 1200, losses: [tbt], train: [tracker], lr: 0.0005}
  - {name: nvp_kpo, steps: 600, losses: [nvp, kpo], train: [velocity, optimizer, translation], lr: 0.0005}
  - {name: solver, steps: 1000, losses: [smpl], train: [rotation, shape], lr: 0.001}
  - {name: finetune, steps: 800, losses: [tbt, nvp, kpo, smpl], train: [tracker, velocity, optimizer, translation, rotation, shape], lr: 0.0002}
