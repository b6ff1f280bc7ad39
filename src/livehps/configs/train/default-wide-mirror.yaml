# Part 17 on (docs/model.md "Mirror augmentation and three times the scenes"): the shipped
# default's recipe (`default-wide-smooth`) with every training window also seen mirrored across the
# sensor's x = 0 plane (`mirror_augment`, beyond the paper: train/data.mirror_window), on three times
# the training scenes. Measured why: the shipped part 16 scored J Err (PS) 59.0 mm on 40 of its
# training sequences and 78.0 on noisemotion/val, after seeing each training sequence ~760 times.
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
joint_loss: euclidean
accel_loss: 0.5
mirror_augment: true
stages:
  - {name: tbt, steps: 1600, losses: [tbt], train: [tracker], lr: 0.0005}
  - {name: nvp_kpo, steps: 400, losses: [nvp, kpo], train: [velocity, optimizer, translation], lr: 0.0005}
  - {name: solver, steps: 600, losses: [smpl], train: [rotation, shape], lr: 0.001}
  - {name: finetune, steps: 1200, losses: [tbt, nvp, kpo, smpl], train: [tracker, velocity, optimizer, translation, rotation, shape], lr: 0.0002}
