# The second human segmenter: segmenter.yaml at three times the steps (docs/model.md "The second and third segmenters").
model: segmenter-small
batch_size: 16
steps: 7200
lr: 0.002
weight_decay: 0.0001
warmup_steps: 50
val_every: 250
checkpoint_every: 250
seed: 0
