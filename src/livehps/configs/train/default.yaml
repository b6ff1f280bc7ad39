# The shipped default model (docs/model_card.md): the small network, the paper's stages, a budget
# that trains on a 2-core CPU in about an hour (4,000 steps x batch 8 = 32,000 windows).
model: small
window: 32
batch_size: 8
vertex_stride: 4
warmup_steps: 100
checkpoint_every: 200
validate_every: 500
val_windows: 48
threads: 2
stages:
  - {name: guidance, steps: 600, losses: [guidance], train: [guidance], lr: 0.001}
  - {name: tbt, steps: 1000, losses: [distill, tbt], train: [tracker], lr: 0.001}
  - {name: nvp_kpo, steps: 600, losses: [nvp, kpo], train: [velocity, optimizer], lr: 0.001}
  - {name: solver, steps: 800, losses: [smpl], train: [rotation, shape], lr: 0.001}
  - {name: finetune, steps: 1000, losses: [distill, tbt, nvp, kpo, smpl], train: [tracker, velocity, optimizer, rotation, shape], lr: 0.0002}
