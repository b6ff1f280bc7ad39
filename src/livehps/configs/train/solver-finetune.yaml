# The solver stage alone on scanned training windows (everything before it frozen, its outputs
# cached): how a solver pre-trained on body-model samples (scripts/solver_pretrain.py, a frame
# feature of zeros) learns to read the tracker's frame feature, and, from the shipped model, the
# control at the same budget (docs/model.md "The solver trained on body-model samples").
model: small-wide
batch_size: 16
vertex_stride: 8
warmup_steps: 100
checkpoint_every: 200
keep_every: 1000
validate_every: 400
val_windows: 48
threads: 2
segmenter: shipped
joint_loss: euclidean
accel_loss: 0.5
mirror_augment: true
stages:
  - {name: solver, steps: 1200, losses: [smpl], train: [rotation, shape], lr: 0.0005}
