# LIP at LiveHPS-like published widths: PointNet with T-Nets to 1024, bi-GRU 2 x 512, solver blocks
# (temporal 2 x d1024/8/ff2048, 24 x 256, spatial 2 x d512/8/ff1024); the IMU embedding 48-1024-1024.
name: lip-paper
feature_dim: 1024
point_dims: [64, 128]
input_transforms: true
attention_dim: 128
attention_heads: 8
temporal_dim: 1024
temporal_ff: 2048
joint_embed: 256
spatial_dim: 512
spatial_ff: 1024
solver_layers: 2
solver_heads: 8
normalisation: frame
optimizer: none
use_guidance: false
