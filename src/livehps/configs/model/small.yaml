# Reduced LiveHPS++ that trains on a 2-core CPU (the point MLP dominates the cost: it runs on
# every one of the 32 x 256 points of a window, for the learner and again for the guidance net).
name: small
feature_dim: 128
point_dims: [32, 64]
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
# beyond the paper (docs/model.md "Frames"): predict in the sensor-relative frame, solve in the torso frame
frame: sensor
solver_frame: torso
