"""SMPL's 24-joint kinematic tree: names, parents, left/right pairs."""

from __future__ import annotations

JOINT_NAMES: tuple[str, ...] = (
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hand",
    "right_hand",
)
N_JOINTS = len(JOINT_NAMES)

# parent of each joint; -1 for the root (SMPL's kintree_table[0]).
PARENTS: tuple[int, ...] = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21)

# index of each joint's mirror image (left <-> right), for mirroring augmentation.
MIRROR: tuple[int, ...] = tuple(
    JOINT_NAMES.index(name.replace("left_", "@").replace("right_", "left_").replace("@", "right_"))
    for name in JOINT_NAMES
)


def children(joint: int) -> list[int]:
    """Direct children of ``joint`` in the tree."""
    return [j for j, p in enumerate(PARENTS) if p == joint]
