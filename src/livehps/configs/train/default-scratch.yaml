# The paper's five stages from scratch at the earlier default's budget (76,800 windows: 4,600
# steps x batch 16 and fine-tuning's 100 x 32; ~90 min on this 2-core CPU): how the earlier default
# was trained, and the recipe the LiveHPS baseline's schedule matches.
# Learning rate: the earlier 1e-3 at batch 8 kept for batch 16 (Adam; no linear or sqrt scaling; the loss
# curves in TensorBoard show no instability). Validation: every 400 steps on 48 noisemotion val windows.
# Since 2026-12-25 (issue 15; docs/model.md "Fine-tuning at batch 32 on every 16th vertex"): the
# vertex loss on every 16th vertex (was 8th) and the fine-tuning stage at batch 32 with half the
# steps (was 200 x 16: the same windows), its learning rate kept (Adam; no scaling rule, as above).
model: small
batch_size: 16
vertex_stride: 16
warmup_steps: 100
checkpoint_every: 200
keep_every: 800
validate_every: 400
val_windows: 48
threads: 2
stages:
  - {name: guidance, steps: 600, losses: [guidance], train: [guidance], lr: 0.001}
  - {name: tbt, steps: 2400, losses: [distill, tbt], train: [tracker], lr: 0.001}
  - {name: nvp_kpo, steps: 600, losses: [nvp, kpo], train: [velocity, optimizer, translation], lr: 0.001}
  - {name: solver, steps: 1000, losses: [smpl], train: [rotation, shape], lr: 0.001}
  - {name: finetune, steps: 100, batch_size: 32, losses: [distill, tbt, nvp, kpo, smpl], train: [tracker, velocity, optimizer, translation, rotation, shape], lr: 0.0002}
