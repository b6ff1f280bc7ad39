"""Range of motion of SMPL's local joint rotations, as intrinsic XYZ Euler angles (degrees).

SMPL's canonical axes: x to the body's left, y up, z forward. So for the left side: hip and
knee flexion are about x (knee bends with positive x), the arm is raised/lowered about z and
swung forward (negative) / back about y, the left elbow bends with negative y. Right-side ranges
are the mirror images ((x, y, z) -> (x, -y, -z)). Generous, documented bounds: they flag
implausible poses, not athletic ones. The pelvis (global orientation) is unlimited.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from livehps.body.skeleton import JOINT_NAMES, MIRROR

_LEFT_AND_CENTRE = {
    "left_hip": ((-130, 40), (-50, 50), (-30, 75)),
    "left_knee": ((-10, 155), (-25, 25), (-25, 25)),  # hyperextension to 10 degrees is normal
    "left_ankle": ((-45, 45), (-35, 35), (-35, 35)),
    "left_foot": ((-35, 45), (-20, 20), (-20, 20)),
    "spine1": ((-35, 50), (-35, 35), (-30, 30)),
    "spine2": ((-35, 50), (-35, 35), (-30, 30)),
    "spine3": ((-35, 50), (-35, 35), (-30, 30)),
    "neck": ((-50, 50), (-65, 65), (-40, 40)),
    "head": ((-40, 40), (-50, 50), (-35, 35)),
    "left_collar": ((-25, 25), (-35, 35), (-25, 35)),
    "left_shoulder": ((-100, 100), (-125, 65), (-100, 95)),
    "left_elbow": ((-95, 95), (-155, 5), (-25, 25)),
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


def euler_xyz(poses: np.ndarray) -> np.ndarray:
    """(T, 24, 3) axis-angle -> (T, 24, 3) intrinsic XYZ Euler angles, degrees."""
    return Rotation.from_rotvec(poses.reshape(-1, 3)).as_euler("XYZ", degrees=True).reshape(poses.shape)


def violations(poses: np.ndarray, margin_deg: float = 0.0) -> np.ndarray:
    """(T, 24) bool: the joint's local rotation leaves the table by more than ``margin_deg``.

    A rotation has two XYZ Euler solutions, ``(x, y, z)`` with ``|y| <= 90`` (scipy's) and
    ``(x + 180, 180 - y, z + 180)``; it is inside when either is (an elbow bent 110 degrees about
    y only has the second)."""

    def outside(angles: np.ndarray) -> np.ndarray:
        low, high = LIMITS_DEG[None, :, :, 0] - margin_deg, LIMITS_DEG[None, :, :, 1] + margin_deg
        return ((angles < low) | (angles > high)).any(-1)

    angles = euler_xyz(poses)
    other = angles + np.array([180.0, 0.0, 180.0])
    other[..., 1] = 180.0 - angles[..., 1]
    other = (other + 180.0) % 360.0 - 180.0
    result = outside(angles) & outside(other)
    result[:, 0] = False
    return result


def clamp_to_limits(poses: np.ndarray) -> np.ndarray:
    """(T, 24, 3) axis-angle with every local (non-root) rotation clipped into the table."""
    angles = euler_xyz(poses)
    clipped = np.clip(angles, LIMITS_DEG[None, :, :, 0], LIMITS_DEG[None, :, :, 1])
    out = Rotation.from_euler("XYZ", clipped.reshape(-1, 3), degrees=True).as_rotvec().reshape(poses.shape)
    out[:, 0] = poses[:, 0]
    return out
