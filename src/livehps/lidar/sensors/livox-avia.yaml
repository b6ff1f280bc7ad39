# Livox-Avia-like non-repetitive rosette scan (as in Sloper4D): 70.4 x 77.2 degree FOV,
# 240,000 points/s; the rosette is a sum of two counter-rotating circles (pattern.rosette_*).
name: livox-avia
kind: rosette
fov_deg: {horizontal: 70.4, vertical: 77.2}
points_per_second: 240000
rosette: {fast_hz: 1370.0, slow_hz: 1071.0}
rate_hz: 10
range_noise_m: 0.02
dropout: 0.0
max_range_m: 190.0
mounting_height_m: 1.5
