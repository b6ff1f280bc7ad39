"""Range of motion of SMPL's local joint rotations, as intrinsic XYZ Euler angles (degrees).

SMPL's canonical axes: x to the body's left, y up, z forward. So for the left side: hip and
knee flexion are about x (knee bends with positive x), the arm is raised/lowered about z and
swung forward (negative) / back about y, the left elbow bends with negative y. Right-side ranges
are the mirror images ((x, y, z) -> (x, -y, -z)). Generous, documented bounds: they flag
implausible poses, not athletic ones. The pelvis (global orientation) is unlimited.

The shoulder is a ball joint, which an Euler box describes badly: an arm lowered and brought in
front of the body (a sword held low, a dribble) leaves the box while the arm is where arms go.
A shoulder rotation is also accepted when its swing-twist decomposition about the upper arm's
rest axis is inside ``SHOULDER_SWING_TWIST_DEG``: the arm points anywhere but through the chest
(swing <= 150 degrees from the T-pose) with the humerus turned by at most 100 degrees.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from livehps.body.skeleton import JOINT_NAMES, MIRROR

_LEFT_AND_CENTRE = {
    "left_hip": ((-130, 40), (-50, 50), (-30, 75)),
    "left_knee": ((-10, 155), (-25, 25), (-25, 25)),  # hyperextension to 10 degrees is normal
    "left_ankle": ((-45, 65), (-50, 50), (-35, 35)),  # a dancer's pointed foot; turnout (the knee is a hinge here)
    "left_foot": ((-35, 45), (-20, 20), (-20, 20)),
    "spine1": ((-35, 50), (-35, 35), (-30, 30)),
    "spine2": ((-35, 50), (-35, 35), (-30, 30)),
    "spine3": ((-35, 50), (-35, 35), (-30, 30)),
    "neck": ((-50, 50), (-65, 65), (-40, 40)),
    "head": ((-40, 40), (-50, 50), (-35, 35)),
    "left_collar": ((-25, 25), (-35, 35), (-25, 35)),
    "left_shoulder": ((-100, 100), (-125, 65), (-100, 95)),
    "left_elbow": ((-95, 95), (-155, 10), (-25, 25)),  # hyperextension to 10 degrees, as the knee
    "left_wrist": ((-70, 70), (-45, 45), (-80, 80)),
    "left_hand": ((-25, 25), (-25, 25), (-35, 35)),
}  # fmt: skip


def _table() -> np.ndarray:
    table = np.full((24, 3, 2), [-180.0, 180.0])
    for name, ranges in _LEFT_AND_CENTRE.items():
        joint = JOINT_NAMES.index(name)
        table[joint] = ranges
        mirror = MIRROR[joint]
        if mirror != joint:
            table[mirror, 0] = ranges[0]
            table[mirror, 1] = (-ranges[1][1], -ranges[1][0])
            table[mirror, 2] = (-ranges[2][1], -ranges[2][0])
    return table


LIMITS_DEG = _table()  # (24, 3 axes, [low, high])
# what generated motion is clamped into: the table, with the feet in an everyday range (no pointe, no turnout)
GENERATION_LIMITS_DEG = LIMITS_DEG.copy()
GENERATION_LIMITS_DEG[[JOINT_NAMES.index("left_ankle"), JOINT_NAMES.index("right_ankle")], :2] = [[-45, 45], [-35, 35]]
SHOULDER_SWING_TWIST_DEG = (150.0, 100.0)  # max swing from the T-pose, max |twist| about the upper arm
SHOULDER_AXES = {JOINT_NAMES.index("left_shoulder"): np.array([1.0, 0.0, 0.0]),
                 JOINT_NAMES.index("right_shoulder"): np.array([-1.0, 0.0, 0.0])}  # fmt: skip


def swing_twist_deg(rotvecs: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) axis-angle -> swing (angle between the rotated and the rest ``axis``) and twist
    (about ``axis``, in (-180, 180]) of R = swing * twist, degrees."""
    rotation = Rotation.from_rotvec(rotvecs)
    quat = rotation.as_quat()  # x, y, z, w
    twist = np.degrees(2 * np.arctan2(quat[:, :3] @ axis, quat[:, 3]))
    swing = np.degrees(np.arccos(np.clip(rotation.apply(axis) @ axis, -1.0, 1.0)))
    return swing, (twist + 180.0) % 360.0 - 180.0


def euler_xyz(poses: np.ndarray) -> np.ndarray:
    """(T, 24, 3) axis-angle -> (T, 24, 3) intrinsic XYZ Euler angles, degrees."""
    return Rotation.from_rotvec(poses.reshape(-1, 3)).as_euler("XYZ", degrees=True).reshape(poses.shape)


def other_solution(angles: np.ndarray) -> np.ndarray:
    """The second XYZ Euler solution ``(x + 180, 180 - y, z + 180)`` of (..., 3) degrees, wrapped
    into [-180, 180): the same rotation (an elbow bent 110 degrees about y has only this one inside)."""
    other = angles + np.array([180.0, 0.0, 180.0])
    other[..., 1] = 180.0 - angles[..., 1]
    return (other + 180.0) % 360.0 - 180.0


def joint_excess_deg(rotvecs: np.ndarray, joint: int) -> np.ndarray:
    """(N, 3) axis-angle local rotations of one ``joint`` -> (N,) degrees by which each leaves the
    table (0 inside; the root 0). A rotation has two XYZ Euler solutions, ``(x, y, z)`` with
    ``|y| <= 90`` (scipy's) and ``other_solution``: the excess is the smaller of the two solutions'
    largest per-axis excess; a shoulder takes the smaller of that and its swing-twist excess."""
    if joint == 0:
        return np.zeros(len(rotvecs))
    low, high = LIMITS_DEG[joint, :, 0], LIMITS_DEG[joint, :, 1]

    def outside(angles: np.ndarray) -> np.ndarray:
        return np.maximum(np.maximum(low - angles, angles - high), 0.0).max(-1)

    angles = Rotation.from_rotvec(rotvecs).as_euler("XYZ", degrees=True)
    excess = np.minimum(outside(angles), outside(other_solution(angles)))
    if joint in SHOULDER_AXES:
        max_swing, max_twist = SHOULDER_SWING_TWIST_DEG
        swing, twist = swing_twist_deg(rotvecs, SHOULDER_AXES[joint])
        excess = np.minimum(excess, np.maximum(np.maximum(swing - max_swing, np.abs(twist) - max_twist), 0.0))
    return excess


def excess_deg(poses: np.ndarray) -> np.ndarray:
    """(T, 24, 3) axis-angle -> (T, 24) degrees by which each local rotation leaves the table
    (``joint_excess_deg``; the root 0)."""
    return np.stack([joint_excess_deg(poses[:, joint], joint) for joint in range(poses.shape[1])], axis=1)


def violations(poses: np.ndarray, margin_deg: float = 0.0) -> np.ndarray:
    """(T, 24) bool: the joint's local rotation leaves the table by more than ``margin_deg``
    (``excess_deg``; either Euler solution inside, or a shoulder's swing-twist, counts as inside)."""
    return excess_deg(poses) > margin_deg


def nearest_inside(angles: np.ndarray, table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, 24, 3) XYZ Euler degrees -> each rotation's angles clipped into ``table`` (24, 3, 2), of
    its two solutions the one that needs the least clipping (the first of equal ones), and that
    clipping (T, 24), degrees summed over the axes (0: inside)."""
    low, high = table[None, :, :, 0], table[None, :, :, 1]
    first, second = angles, other_solution(angles)
    first_clipped, second_clipped = np.clip(first, low, high), np.clip(second, low, high)
    first_moved, second_moved = np.abs(first_clipped - first).sum(-1), np.abs(second_clipped - second).sum(-1)
    use_second = second_moved < first_moved
    return np.where(use_second[..., None], second_clipped, first_clipped), np.minimum(first_moved, second_moved)


def clamp_to_limits(poses: np.ndarray, table: np.ndarray = GENERATION_LIMITS_DEG) -> np.ndarray:
    """(T, 24, 3) axis-angle with every local (non-root) rotation clipped into ``table`` ((24, 3,
    2) degrees; by default ``GENERATION_LIMITS_DEG``): of the two Euler solutions, the one that
    needs the least clipping (an elbow bent past 90 degrees keeps its bend instead of being
    clipped in scipy's solution)."""
    clipped, _ = nearest_inside(euler_xyz(poses), table)
    out = Rotation.from_euler("XYZ", clipped.reshape(-1, 3), degrees=True).as_rotvec().reshape(poses.shape)
    out[:, 0] = poses[:, 0]
    return out


def project_into_limits(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, 24, 3) axis-angle with every joint-frame that leaves the table (``excess_deg`` > 0)
    clipped into ``LIMITS_DEG`` (``clamp_to_limits``; the rest as they are, so a shoulder inside
    its swing-twist cone keeps its rotation). Returns the poses and the (T, 24) excess (degrees)
    that was clipped away."""
    excess = excess_deg(poses)
    outside = excess > 0
    inside = LIMITS_DEG + np.array([1e-9, -1e-9])  # on the bound to float rounding is inside
    return np.where(outside[..., None], clamp_to_limits(poses, inside), poses), excess
