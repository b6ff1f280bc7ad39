# The human segmenter, three times the steps of segmenter.yaml (the shipped one since part 9; docs/model.md).
model: segmenter-small
batch_size: 16
steps: 7200
lr: 0.002
weight_decay: 0.0001
warmup_steps: 50
val_every: 250
checkpoint_every: 250
seed: 0
