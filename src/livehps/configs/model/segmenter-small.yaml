# The human segmenter ahead of the network (models/segmenter.py; beyond the paper, `--segment`).
point_dims: [32, 64]
feature_dim: 128
trajectory_dim: 16
hidden: 64
head_dim: 64
window: 32
threshold: 0.5
