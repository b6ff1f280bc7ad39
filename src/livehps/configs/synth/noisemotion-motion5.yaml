# The paper's NoiseMotion setting: heavy object noise around the person, static (touching or
# near) and dynamic (another person, balls, carts), occluders, random rotation and scaling.
name: noisemotion-motion5
seed: 20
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
# The motion of issue 16 (docs/model.md "Part 24 on issue 16's motion", tried, not kept): BVH import
# version 8 (the excess past the joint limits spread over the neighbours), everyday generator
# version 5, feet grounded on their contacts, and two train-only augmentations of the captured
# training clips: 600 layered clips (one clip's legs, another's upper body) and 600 arm
# variants. New scenes (seed), the same clip split (split_seed 0): val, test and ood hold the same
# clips as the shipped configs'.
import_version: 8
everyday_version: 5
grounding: contacts
layered_clips: 600
arm_variants: 600
