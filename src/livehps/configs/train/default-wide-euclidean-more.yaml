# The shipped default's part 8 (docs/model_card.md): part 7 trained once more on its recipe, shorter.
# Part 7 (default-wide-euclidean.yaml): part 6 (`default-wide`) trained on with the
# joint terms scored by distance instead of squared distance (`joint_loss: euclidean`, beyond the
# paper: train/losses.joint_distance): under a front/back doubt the squared error's optimum is a
# collapsed body between both sides, the distance's the likelier side, which is what J Err scores.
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
stages:
  - {name: tbt, steps: 1000, losses: [tbt], train: [tracker], lr: 0.0005}
  - {name: nvp_kpo, steps: 300, losses: [nvp, kpo], train: [velocity, optimizer, translation], lr: 0.0005}
  - {name: solver, steps: 500, losses: [smpl], train: [rotation, shape], lr: 0.001}
  - {name: finetune, steps: 700, losses: [tbt, nvp, kpo, smpl], train: [tracker, velocity, optimizer, translation, rotation, shape], lr: 0.0002}
