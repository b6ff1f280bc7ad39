# The LiveHPS baseline at the default model's budget (76,800 windows: 4,600 steps x 16 and fine-tuning's 100 x 32, as
# configs/train/default.yaml; in the same sensor-relative and torso frames, configs/model/livehps-small.yaml):
# tracker -> refinement + translation -> solver -> end-to-end.
# Since 2026-12-25, as default-scratch (the same recipe): the vertex loss on every 16th vertex and
# fine-tuning at batch 32 with half the steps (was 200 x 16: the same windows).
architecture: livehps
model: livehps-small
batch_size: 16
vertex_stride: 16
warmup_steps: 100
checkpoint_every: 200
keep_every: 800
validate_every: 400
val_windows: 48
threads: 2
stages:
  - {name: tracker, steps: 3000, losses: [tbt], train: [tracker], lr: 0.001}
  - {name: refine, steps: 600, losses: [kpo], train: [optimizer, translation], lr: 0.001}
  - {name: solver, steps: 1000, losses: [smpl], train: [rotation, shape], lr: 0.001}
  - {name: finetune, steps: 100, batch_size: 32, losses: [tbt, kpo, smpl], train: [tracker, optimizer, translation, rotation, shape], lr: 0.0002}
