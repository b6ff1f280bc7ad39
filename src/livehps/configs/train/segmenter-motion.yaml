# The human segmenter with motion features (segmenter-small-motion), segmenter-long.yaml's schedule (docs/model.md).
model: segmenter-small-motion
batch_size: 16
steps: 7200
lr: 0.002
weight_decay: 0.0001
warmup_steps: 50
val_every: 250
checkpoint_every: 250
seed: 0
