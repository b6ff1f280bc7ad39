# LiDARCap at its published sizes (REFERENCE section 2): SA 256/0.2/[64,64,128], 128/0.4/[128,128,256],
# group-all [256,512,1024]; 2-layer bi-GRU, hidden 1024; ST-GCN to 24 x 6D.
name: lidarcap-paper
sa: [[256, 0.2, 32, [64, 64, 128]], [128, 0.4, 32, [128, 128, 256]]]
global_mlp: [256, 512, 1024]
gru_hidden: 1024
gru_layers: 2
gcn_dims: [256, 256, 128]
temporal_kernel: 9
