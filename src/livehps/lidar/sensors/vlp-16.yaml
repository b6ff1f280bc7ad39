# Velodyne VLP-16: 16 beams from -15 to +15 degrees every 2 degrees; 0.2 deg azimuth at 10 Hz.
name: vlp-16
kind: spinning
beams: {angles_deg: [-15, -13, -11, -9, -7, -5, -3, -1, 1, 3, 5, 7, 9, 11, 13, 15]}
columns: 1800
rate_hz: 10
range_noise_m: 0.03
dropout: 0.02
max_range_m: 100.0
mounting_height_m: 1.5
