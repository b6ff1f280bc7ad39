# FreeMotion-like capture: OS1-128 at 10 Hz, moderate noise (an object now and then).
name: freemotion-like
seed: 2
sensor: os1-128
frames_per_sequence: 64
sequences: {train: 48, val: 6, test: 6, ood: 6}
distance_m: [5.0, 15.0]
static: {count: [0, 1], contact_prob: 0.3}
dynamic: {count: [0, 1]}
occluder_prob: 0.1
