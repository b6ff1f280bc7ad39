# default-scratch at a quarter of its budget (1,200 steps x batch 16 = 19,200 windows, ~12 min on
# this 2-core CPU): the LiveHPS++ side of the equal-budget comparison with livehps-baseline-quarter
# that fits one session here (docs/results.md).
model: small
batch_size: 16
vertex_stride: 8
warmup_steps: 25
checkpoint_every: 200
validate_every: 300
val_windows: 48
threads: 1
stages:
  - {name: guidance, steps: 150, losses: [guidance], train: [guidance], lr: 0.001}
  - {name: tbt, steps: 600, losses: [distill, tbt], train: [tracker], lr: 0.001}
  - {name: nvp_kpo, steps: 150, losses: [nvp, kpo], train: [velocity, optimizer, translation], lr: 0.001}
  - {name: solver, steps: 250, losses: [smpl], train: [rotation, shape], lr: 0.001}
  - {name: finetune, steps: 50, losses: [distill, tbt, nvp, kpo, smpl], train: [tracker, velocity, optimizer, translation, rotation, shape], lr: 0.0002}
