# The LiDARCap baseline at the default model's budget (1,600 steps x batch 8): tracker, then end to end.
architecture: lidarcap
model: lidarcap-small
batch_size: 8
vertex_stride: 4
warmup_steps: 100
checkpoint_every: 100
keep_every: 400
validate_every: 400
val_windows: 48
threads: 1
stages:
  - {name: tracker, steps: 600, losses: [tbt], train: [tracker], lr: 0.001}
  - {name: end_to_end, steps: 1000, losses: [tbt, smpl], train: [tracker, rotation], lr: 0.001}
