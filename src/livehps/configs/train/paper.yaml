# The paper's setting (GPU): batch 64, L = 32, lr 1e-3, AdamW; the staged schedule (the paper is
# silent on stage lengths: about 200 epochs over the stages for a NoiseMotion-sized set).
model: paper
batch_size: 64
warmup_steps: 500
checkpoint_every: 1000
validate_every: 2000
bf16: true
stages:
  - {name: guidance, steps: 20000, losses: [guidance], train: [guidance], lr: 0.001}
  - {name: tbt, steps: 20000, losses: [distill, tbt], train: [tracker], lr: 0.001}
  - {name: nvp_kpo, steps: 15000, losses: [nvp, kpo], train: [velocity, optimizer, translation], lr: 0.001}
  - {name: solver, steps: 15000, losses: [smpl], train: [rotation, shape], lr: 0.001}
  - {name: finetune, steps: 30000, losses: [distill, tbt, nvp, kpo, smpl], train: [tracker, velocity, optimizer, translation, rotation, shape], lr: 0.0002}
