"""Per-clip quality measures: foot skating, ground penetration, joint-limit violations, jitter."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from livehps.body import BodyModel
from livehps.motion.clip import MotionClip
from livehps.motion.limits import violations
from livehps.motion.retarget import lowest_vertex_height

FEET = (7, 8, 10, 11)  # ankles and toes
CONTACT_HEIGHT = 0.05  # m above the clip's lowest foot joint height


@dataclass
class ClipQuality:
    frames: int
    seconds: float
    foot_skating: float  # m/s, mean horizontal speed of feet joints in contact
    penetration_mean: float  # m, mean depth of the lowest vertex below z = 0 over frames
    penetration_max: float  # m
    limit_violations: float  # share of (frame, joint) local rotations outside the ROM table
    jitter: float  # 10^2 m/s^3, mean third difference of global joints

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def global_joints(clip: MotionClip, body: BodyModel, batch: int = 512) -> np.ndarray:
    """(T, 24, 3) world joint positions, metres."""
    joints = []
    dtype = body.v_template.dtype
    with torch.no_grad():
        for start in range(0, clip.n_frames, batch):
            stop = min(start + batch, clip.n_frames)
            rotations = torch.as_tensor(
                Rotation.from_rotvec(clip.poses[start:stop].reshape(-1, 3)).as_matrix(), dtype=dtype
            ).reshape(stop - start, 24, 3, 3)
            rest = body.rest_joints(torch.as_tensor(clip.betas[None], dtype=dtype).expand(stop - start, -1))
            _, posed = body.forward_kinematics(rotations, rest)
            joints.append(posed.double().numpy() + clip.trans[start:stop, None])
    return np.concatenate(joints)


def jitter(joints: np.ndarray, fps: float) -> float:
    """Mean norm of the third finite difference of (T, J, 3) joints, in 10^2 m/s^3."""
    if len(joints) < 4:
        return 0.0
    jerk = np.diff(joints, n=3, axis=0) * fps**3
    return float(np.linalg.norm(jerk, axis=-1).mean() / 100.0)


def measure(clip: MotionClip, body: BodyModel) -> ClipQuality:
    joints = global_joints(clip, body)
    feet = joints[:, FEET]
    contact = feet[..., 2] < feet[..., 2].min() + CONTACT_HEIGHT
    speed = np.linalg.norm(np.diff(feet[..., :2], axis=0), axis=-1) * clip.fps
    in_contact = contact[1:] & contact[:-1]
    skating = float(speed[in_contact].mean()) if in_contact.any() else 0.0
    depth = np.clip(-lowest_vertex_height(clip, body), 0.0, None)
    return ClipQuality(
        frames=clip.n_frames,
        seconds=clip.duration,
        foot_skating=skating,
        penetration_mean=float(depth.mean()),
        penetration_max=float(depth.max()),
        limit_violations=float(violations(clip.poses).mean()),
        jitter=jitter(joints, clip.fps),
    )
