# `small-wide` with a 256-wide max-pooled frame feature (`global_dim`; issue 14: the tracker fits
# its own training windows no better than validation, and its pooled feature is 128 wide against
# the paper's 1024). `train --init` of a `small-wide` checkpoint widens it function-preservingly
# (models/widen.py). Inference 25 -> 30 ms per window (docs/model.md "A wider tracker").
name: small-wide-g256
feature_dim: 128
point_dims: [48, 96]
tracker_hidden: 256
decoder_dims: [256, 128]
input_transforms: false
trajectory_dim: 32
attention_dim: 32
attention_heads: 4
temporal_dim: 64
temporal_ff: 128
joint_embed: 16
spatial_dim: 32
spatial_ff: 64
solver_layers: 1
solver_heads: 4
frame: sensor
solver_frame: torso
global_dim: 256
