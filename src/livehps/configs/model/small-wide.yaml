# The small network with a wider body tracker (issue 14: the small tracker underfits, its training
# error as high as its validation error). Wider per-point layers (48-96 instead of 32-64), GRU
# (256 units per direction instead of 64) and joints decoder (256-128 instead of 64-32: the 72
# joint coordinates came out of 32 units); the frame feature F stays 128, so the NVP, KPO and
# solver keep their sizes. `train --init` of a `small` checkpoint widens it function-preservingly
# (models/widen.py). Tracker training step 1.1-1.3x the small one's; inference the same.
name: small-wide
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
