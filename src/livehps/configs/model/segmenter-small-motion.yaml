# The human segmenter with per-point motion features (models/segmenter.py `frame_motion`; beyond the paper).
point_dims: [32, 64]
feature_dim: 128
trajectory_dim: 16
hidden: 64
head_dim: 64
window: 32
threshold: 0.5
motion_features: true
