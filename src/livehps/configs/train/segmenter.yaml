# The human segmenter (train/segmenter.py): per-point labels of the simulator's hits.
model: segmenter-small
batch_size: 16
steps: 2400
lr: 0.002
weight_decay: 0.0001
warmup_steps: 50
val_every: 250
checkpoint_every: 250
seed: 0
