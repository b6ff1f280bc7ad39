# Human only, like earlier synthetic LiDAR data: no objects, no occluders (ground stays).
name: clean
seed: 1
sensor: os1-128
frames_per_sequence: 64
sequences: {train: 48, val: 6, test: 6, ood: 6}
distance_m: [5.0, 25.0]
static: {count: [0, 0]}
dynamic: {count: [0, 0]}
occluder_prob: 0.0
# random joint motion covers poses for training; it is no activity a test should score (issue 14)
train_only_clips: ["procedural_joints_*"]
# CMU subjects 60 and 61 dance salsa together: the same trial of both partners shares a split
same_split: ["cmu_6[01]_(\\d+)"]
# BVH retargeting as the shipped model's training motion was made (5 fixes folded limbs and
# flat feet: docs/motion.md); the next regeneration of the default's data moves to 5
import_version: 4
# the everyday generator as the shipped model's --everyday clips were made (motion/everyday.VERSIONS)
everyday_version: 4
