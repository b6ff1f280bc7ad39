# Part 11's candidate (issue 14): `default-wide-g256-fresh`, and the tracker's units that are
# still copies of another (part 6's Net2WiderNet widening, never parted under Adam: 134 units
# within 10 % of another in part 10) redrawn fresh (`widen: refresh`, models/widen.refresh_duplicates).
model: small-wide-g256
batch_size: 16
vertex_stride: 8
warmup_steps: 200
checkpoint_every: 200
keep_every: 1000
validate_every: 500
val_windows: 48
threads: 2
segmenter: shipped
widen: refresh
joint_loss: euclidean
accel_loss: 0.5
stages:
  - {name: tbt, steps: 1600, losses: [tbt], train: [tracker], lr: 0.0005}
  - {name: nvp_kpo, steps: 400, losses: [nvp, kpo], train: [velocity, optimizer, translation], lr: 0.0005}
  - {name: solver, steps: 600, losses: [smpl], train: [rotation, shape], lr: 0.001}
  - {name: finetune, steps: 1200, losses: [tbt, nvp, kpo, smpl], train: [tracker, velocity, optimizer, translation, rotation, shape], lr: 0.0002}
