# The LiDARCap baseline at the default model's budget (2,400 steps x batch 8): tracker, then end to end.
architecture: lidarcap
model: lidarcap-small
window: 32
batch_size: 8
vertex_stride: 4
warmup_steps: 100
checkpoint_every: 200
validate_every: 400
val_windows: 48
threads: 1
stages:
  - {name: tracker, steps: 1000, losses: [tbt], train: [tracker], lr: 0.001}
  - {name: end_to_end, steps: 1400, losses: [tbt, smpl], train: [tracker, rotation], lr: 0.001}
