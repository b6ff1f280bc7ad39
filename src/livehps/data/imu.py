"""Simulated IMUs for the LIP baseline (LiDAR + 4 IMUs), from ground-truth motion.

Four sensors as LIP's: left/right forearm and left/right lower leg. Each reads
- orientation: the global rotation of its segment (the elbow / knee joint's frame) in the world
  frame, with a per-window bias (a random rotation, 3 degrees sigma per axis, as a residual
  calibration error) and per-frame jitter (1 degree sigma);
- acceleration: the free acceleration of the segment's midpoint (elbow-wrist, knee-ankle), world
  frame, gravity removed (as calibrated DIP/TotalCapture readings), second differences over the
  frame period (end frames repeat their neighbours'), plus white noise of 0.3 m/s^2 per axis.
Readings per frame: 4 x (9 rotation-matrix entries + 3 acceleration) = 48 values.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from livehps.body.skeleton import PARENTS

SEGMENTS = ((18, 20), (19, 21), (4, 7), (5, 8))  # (segment joint, its child): forearms, lower legs
ORIENTATION_BIAS_DEG = 3.0
ORIENTATION_JITTER_DEG = 1.0
ACCELERATION_NOISE = 0.3  # m/s^2


def global_rotations(poses: np.ndarray) -> np.ndarray:
    """(T, 24, 3) axis-angle local poses -> (T, 24, 3, 3) global joint rotations."""
    local = Rotation.from_rotvec(poses.reshape(-1, 3)).as_matrix().reshape(*poses.shape[:2], 3, 3)
    world = np.zeros_like(local)
    for joint, parent in enumerate(PARENTS):
        world[:, joint] = local[:, joint] if parent < 0 else world[:, parent] @ local[:, joint]
    return world


def simulate_imus(poses: np.ndarray, joints: np.ndarray, fps: float, seed: int | None = 0) -> np.ndarray:
    """(T, 24, 3) poses and (T, 24, 3) global joints (m) -> (T, 4, 12) IMU readings; ``seed``
    None gives noise-free readings."""
    rotations = global_rotations(poses)[:, [s for s, _ in SEGMENTS]]  # (T, 4, 3, 3)
    midpoints = np.stack([(joints[:, a] + joints[:, b]) / 2 for a, b in SEGMENTS], 1)  # (T, 4, 3)
    acceleration = np.zeros_like(midpoints)
    if len(midpoints) >= 3:
        acceleration[1:-1] = (midpoints[2:] - 2 * midpoints[1:-1] + midpoints[:-2]) * fps**2
        acceleration[0], acceleration[-1] = acceleration[1], acceleration[-2]
    if seed is not None:
        rng = np.random.default_rng(seed)
        n_frames = len(poses)
        bias = Rotation.from_rotvec(np.radians(ORIENTATION_BIAS_DEG) * rng.standard_normal((4, 3))).as_matrix()
        jitter = Rotation.from_rotvec(np.radians(ORIENTATION_JITTER_DEG) * rng.standard_normal((n_frames * 4, 3)))
        rotations = jitter.as_matrix().reshape(n_frames, 4, 3, 3) @ bias[None] @ rotations
        acceleration = acceleration + ACCELERATION_NOISE * rng.standard_normal(acceleration.shape)
    return np.concatenate([rotations.reshape(*rotations.shape[:2], 9), acceleration], -1).astype(np.float32)
