# LiDARCap reduced for the CPU: two SA levels (64 and 32 centroids), bi-GRU 2 x 64, two ST-GCN blocks.
name: lidarcap-small
sa: [[64, 0.2, 16, [16, 16, 32]], [32, 0.4, 16, [32, 32, 64]]]
global_mlp: [64, 128, 128]
gru_hidden: 64
gru_layers: 2
gcn_dims: [32, 32]
temporal_kernel: 3
