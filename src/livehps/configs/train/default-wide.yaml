# The shipped default's part 6 (docs/model_card.md): part 5 (`small`) widened to `small-wide`
# (`--init` of the part-5 file: Net2WiderNet, the same outputs at step 0, models/widen.py) and
# trained on the segmented inputs as parts 4 and 5, with a longer tracker stage (the widened part)
# and fine-tuning. Learning rates as parts 3-5.
model: small-wide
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
  - {name: tbt, steps: 2400, losses: [tbt], train: [tracker], lr: 0.0005}
  - {name: nvp_kpo, steps: 600, losses: [nvp, kpo], train: [velocity, optimizer, translation], lr: 0.0005}
  - {name: solver, steps: 800, losses: [smpl], train: [rotation, shape], lr: 0.001}
  - {name: finetune, steps: 1200, losses: [tbt, nvp, kpo, smpl], train: [tracker, velocity, optimizer, translation, rotation, shape], lr: 0.0002}
