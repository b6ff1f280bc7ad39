# LiveHPS baseline at the CPU size of LiveHPS++ small (same tracker, solver block and widths).
name: livehps-small
feature_dim: 128
point_dims: [32, 64]
input_transforms: false
attention_dim: 32
attention_heads: 4
temporal_dim: 64
temporal_ff: 128
joint_embed: 16
spatial_dim: 32
spatial_ff: 64
solver_layers: 1
solver_heads: 4
normalisation: frame
optimizer: none
use_guidance: false
# the same frames as LiveHPS++ small (docs/model.md "Frames"), so the comparison is of the methods
frame: sensor
solver_frame: torso
