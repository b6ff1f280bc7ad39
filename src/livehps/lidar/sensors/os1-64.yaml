# Ouster OS1-64 (uniform beam spacing variant): 45 degrees vertical FOV, 64 beams.
name: os1-64
kind: spinning
beams: {count: 64, up_deg: 22.5, down_deg: -22.5}
columns: 1024
rate_hz: 10
range_noise_m: 0.01
dropout: 0.02
max_range_m: 120.0
mounting_height_m: 1.5
