# The LiveHPS baseline at the default model's budget (1,600 steps x batch 8): tracker ->
# refinement + translation -> solver -> end-to-end.
architecture: livehps
model: livehps-small
window: 32
batch_size: 8
vertex_stride: 4
warmup_steps: 100
checkpoint_every: 100
keep_every: 400
validate_every: 400
val_windows: 48
threads: 1
stages:
  - {name: tracker, steps: 500, losses: [tbt], train: [tracker], lr: 0.001}
  - {name: refine, steps: 400, losses: [kpo], train: [optimizer, translation], lr: 0.001}
  - {name: solver, steps: 400, losses: [smpl], train: [rotation, shape], lr: 0.001}
  - {name: finetune, steps: 300, losses: [tbt, kpo, smpl], train: [tracker, optimizer, translation, rotation, shape], lr: 0.0002}
