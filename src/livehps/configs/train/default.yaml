# The shipped default model (docs/model_card.md): the small network, the paper's stages, a budget
# that trains on a 2-core CPU in under an hour (2,400 steps x batch 8 = 19,200 windows,
# guidance steps included; the baselines of docs/results.md get the same 2,400 x 8).
model: small
window: 32
batch_size: 8
vertex_stride: 4
warmup_steps: 100
checkpoint_every: 200
validate_every: 400
val_windows: 48
threads: 2
stages:
  - {name: guidance, steps: 600, losses: [guidance], train: [guidance], lr: 0.001}
  - {name: tbt, steps: 600, losses: [distill, tbt], train: [tracker], lr: 0.001}
  - {name: nvp_kpo, steps: 400, losses: [nvp, kpo], train: [velocity, optimizer], lr: 0.001}
  - {name: solver, steps: 400, losses: [smpl], train: [rotation, shape], lr: 0.001}
  - {name: finetune, steps: 400, losses: [distill, tbt, nvp, kpo, smpl], train: [tracker, velocity, optimizer, rotation, shape], lr: 0.0002}
