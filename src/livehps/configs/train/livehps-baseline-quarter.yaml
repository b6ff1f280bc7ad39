# livehps-baseline at a quarter of its budget (19,200 windows: 1,150 steps x 16 and fine-tuning's
# 25 x 32), the LiveHPS side of the equal-budget comparison with default-scratch-quarter
# (docs/results.md).
# Since 2026-12-25, as default-scratch (the same recipe): the vertex loss on every 16th vertex and
# fine-tuning at batch 32 with half the steps (was 50 x 16: the same windows).
architecture: livehps
model: livehps-small
batch_size: 16
vertex_stride: 16
warmup_steps: 25
checkpoint_every: 200
validate_every: 300
val_windows: 48
threads: 1
stages:
  - {name: tracker, steps: 750, losses: [tbt], train: [tracker], lr: 0.001}
  - {name: refine, steps: 150, losses: [kpo], train: [optimizer, translation], lr: 0.001}
  - {name: solver, steps: 250, losses: [smpl], train: [rotation, shape], lr: 0.001}
  - {name: finetune, steps: 25, batch_size: 32, losses: [tbt, kpo, smpl], train: [tracker, optimizer, translation, rotation, shape], lr: 0.0002}
