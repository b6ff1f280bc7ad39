# The paper's NoiseMotion setting: heavy object noise around the person, static (touching or
# near) and dynamic (another person, balls, carts), occluders, random rotation and scaling.
name: noisemotion
seed: 0
sensor: os1-128
frames_per_sequence: 64
sequences: {train: 48, val: 6, test: 6, ood: 6}
distance_m: [5.0, 25.0]
static: {count: [1, 3], contact_prob: 0.5, near_m: [0.2, 1.0], scale: [0.7, 1.3]}
dynamic: {count: [1, 2], pass_m: [0.2, 1.2]}
occluder_prob: 0.3
# random joint motion covers poses for training; it is no activity a test should score (issue 14)
train_only_clips: ["procedural_joints_*"]
# CMU subjects 60 and 61 dance salsa together: the same trial of both partners shares a split
same_split: ["cmu_6[01]_(\\d+)"]
# BVH retargeting as the shipped model's training motion was made (5 fixes folded limbs and
# flat feet: docs/motion.md); the next regeneration of the default's data moves to 5
import_version: 4
# the everyday generator as the shipped model's --everyday clips were made (motion/everyday.VERSIONS)
everyday_version: 4
