# The shipped default model (docs/model_card.md): the small network in the sensor-relative and
# torso frames. Continued training (`--init` the earlier default, 4,800 steps x batch 16 = 76,800
# windows of the paper's five stages on the earlier data) on the data with CMU motion: 4,600 steps
# x batch 16 = 73,600 windows more, 150,400 in all (fine-tuning, at 6 windows/s the dearest stage,
# cut from 1,500 to 800 steps during the run to fit the session). The earlier default's file is slim (no guidance
# network), so the continued schedule has no guidance stage and no distillation term: a freshly
# trained teacher's features would pull the trained tracker's to an unrelated space
# (`default-scratch.yaml` is the paper's five stages from scratch). Learning rates as before
# (1e-3 at batch 16, fine-tuning 2e-4; Adam, no scaling rule), with a longer warm-up.
model: small
batch_size: 16
vertex_stride: 8
warmup_steps: 200
checkpoint_every: 200
keep_every: 1000
validate_every: 500
val_windows: 48
threads: 2
stages:
  - {name: tbt, steps: 1200, losses: [tbt], train: [tracker], lr: 0.0005}
  - {name: nvp_kpo, steps: 600, losses: [nvp, kpo], train: [velocity, optimizer, translation], lr: 0.0005}
  - {name: solver, steps: 2000, losses: [smpl], train: [rotation, shape], lr: 0.001}
  - {name: finetune, steps: 800, losses: [tbt, nvp, kpo, smpl], train: [tracker, velocity, optimizer, translation, rotation, shape], lr: 0.0002}
