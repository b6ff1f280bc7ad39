# The published sizes: 1024-d features, L = 32, 256 points; the SMPL solver as LiveHPS's
# (temporal 2 x d1024/8 heads/ff2048, 24 x 256 joint share, spatial 2 x d512/8 heads/ff1024).
name: paper
feature_dim: 1024
point_dims: [64, 128]
input_transforms: true
trajectory_dim: 128
attention_dim: 128
attention_heads: 8
temporal_dim: 1024
temporal_ff: 2048
joint_embed: 256
spatial_dim: 512
spatial_ff: 1024
solver_layers: 2
solver_heads: 8
