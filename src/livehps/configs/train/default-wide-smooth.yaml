# The shipped default's part 9 (docs/model_card.md): part 8 trained on with part 7's recipe
# (`default-wide-euclidean`: the joint terms scored by distance) and an acceleration term
# (`accel_loss`, beyond the paper: losses.joint_terms): the KPO's and the solver's joint terms also
# score the joints' second differences over time, at half their weight. The distance loss commits to
# one side frame by frame, which doubled the Jitter of parts 7-8 over the ground truth's.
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
stages:
  - {name: tbt, steps: 1600, losses: [tbt], train: [tracker], lr: 0.0005}
  - {name: nvp_kpo, steps: 400, losses: [nvp, kpo], train: [velocity, optimizer, translation], lr: 0.0005}
  - {name: solver, steps: 600, losses: [smpl], train: [rotation, shape], lr: 0.001}
  - {name: finetune, steps: 1200, losses: [tbt, nvp, kpo, smpl], train: [tracker, velocity, optimizer, translation, rotation, shape], lr: 0.0002}
