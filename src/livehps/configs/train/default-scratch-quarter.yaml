# default-scratch at a quarter of its budget (19,200 windows: 1,150 steps x 16 and fine-tuning's
# 25 x 32, ~12 min on this 2-core CPU): the LiveHPS++ side of the equal-budget comparison with livehps-baseline-quarter
# that fits one session here (docs/results.md).
# Since 2026-12-25 (issue 15; docs/model.md "Fine-tuning at batch 32 on every 16th vertex"): the
# vertex loss on every 16th vertex (was 8th) and the fine-tuning stage at batch 32 with half the
# steps (was 50 x 16: the same windows), its learning rate kept (Adam; no scaling rule, as above).
model: small
batch_size: 16
vertex_stride: 16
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
  - {name: finetune, steps: 25, batch_size: 32, losses: [distill, tbt, nvp, kpo, smpl], train: [tracker, velocity, optimizer, translation, rotation, shape], lr: 0.0002}
