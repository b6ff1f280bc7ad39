# CPU-sized schedule for the small model: the paper's stages, fewer steps.
model: small
batch_size: 8
vertex_stride: 4  # the vertex loss on every 4th vertex: a CPU-cost estimate of lambda7 * L(V)
warmup_steps: 50
checkpoint_every: 100
validate_every: 200
stages:
  - {name: guidance, steps: 600, losses: [guidance], train: [guidance], lr: 0.001}
  - {name: tbt, steps: 600, losses: [distill, tbt], train: [tracker], lr: 0.001}
  - {name: nvp_kpo, steps: 400, losses: [nvp, kpo], train: [velocity, optimizer, translation], lr: 0.001}
  - {name: solver, steps: 400, losses: [smpl], train: [rotation, shape], lr: 0.001}
  - {name: finetune, steps: 600, losses: [distill, tbt, nvp, kpo, smpl], train: [tracker, velocity, optimizer, translation, rotation, shape], lr: 0.0002}
