# A continuation of the shipped default by end-to-end fine-tuning alone (beyond the paper's
# schedule, which fine-tunes once after the staged pre-training): every module and loss together,
# the shipped recipe's fine-tuning learning rate and cosine decay. Why (measured on part 20's own
# validation curve, docs/model.md "Fine-tuning alone"): each staged part of `default-wide-mirror`
# starts by training the tracker with the later modules frozen, and its validation J Err (PS)
# rises from ~72 to ~80 mm in the first 500 steps before the later stages win it back.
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
  - {name: finetune, steps: 2400, losses: [tbt, nvp, kpo, smpl], train: [tracker, velocity, optimizer, translation, rotation, shape], lr: 0.0002}
