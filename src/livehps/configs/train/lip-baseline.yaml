# The LIP baseline (LiDAR + 4 simulated IMUs) at the default model's budget (1,600 steps x batch 8):
# tracker (joints + translation, IMU fusion) -> solver -> end-to-end.
architecture: lip
model: lip-small
batch_size: 8
vertex_stride: 4
warmup_steps: 100
checkpoint_every: 100
keep_every: 400
validate_every: 400
val_windows: 48
threads: 2
stages:
  - {name: tracker, steps: 800, losses: [tbt], train: [tracker, imu], lr: 0.001}
  - {name: solver, steps: 500, losses: [smpl], train: [rotation, shape], lr: 0.001}
  - {name: finetune, steps: 300, losses: [tbt, smpl], train: [tracker, imu, rotation, shape], lr: 0.0002}
