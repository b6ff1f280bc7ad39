# `default-wide-mirror-finetune` at half its learning rate (1e-4 at batch 16, cosine to 1e-5), for
# later continuation parts. Why (measured, docs/model.md "Fine-tuning alone"): each part of the full
# rate starts ~4-5 mm above where the part before ended (73.9 / 74.6 mm at step 400 against 71.5 /
# 69.9 on the 48 validation windows) and wins it back only in its last third.
model: small-wide
batch_size: 16
vertex_stride: 8
warmup_steps: 200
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
  - {name: finetune, steps: 2400, losses: [tbt, nvp, kpo, smpl], train: [tracker, velocity, optimizer, translation, rotation, shape], lr: 0.0001}
