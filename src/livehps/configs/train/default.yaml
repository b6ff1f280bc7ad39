# The shipped default model (docs/model_card.md): the small network, the paper's stages, a budget
# that trains on a 2-core CPU in about an hour (1,600 steps x batch 8 = 12,800 windows,
# the 600 guidance steps included; the baselines of docs/results.md get the same 1,600 x 8).
model: small
window: 32
batch_size: 8
vertex_stride: 4
warmup_steps: 100
checkpoint_every: 100
keep_every: 400
validate_every: 400
val_windows: 48
threads: 2
stages:
  - {name: guidance, steps: 600, losses: [guidance], train: [guidance], lr: 0.001}
  - {name: tbt, steps: 400, losses: [distill, tbt], train: [tracker], lr: 0.001}
  - {name: nvp_kpo, steps: 200, losses: [nvp, kpo], train: [velocity, optimizer, translation], lr: 0.001}
  - {name: solver, steps: 200, losses: [smpl], train: [rotation, shape], lr: 0.001}
  - {name: finetune, steps: 200, losses: [distill, tbt, nvp, kpo, smpl], train: [tracker, velocity, optimizer, translation, rotation, shape], lr: 0.0002}
