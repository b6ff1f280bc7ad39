"""Pose coverage: how far each frame of some clips is from the nearest frame of a motion library.

The distance between two poses is the mean per-joint distance (mm) of their 24 joints on the
default body (zero betas) after removing the pelvis position and the heading (the yaw of the
body's facing direction): a pose is covered when the library holds the same articulation and tilt,
wherever and whichever way the person stood. ``leave_one_out`` judges a library by clips that it
holds: each clip against all the others except its own group (its mirror, its speed variants).
``part`` restricts the distance to the joints of one half of the body (``BODY_PARTS``), so that a
gap shows where it lies; ``"halves"`` takes each half from its own nearest frame, roughly what
layering one clip's upper body over another clip's lower body could cover.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from livehps.body import BodyModel
from livehps.motion.clip import MotionClip
from livehps.motion.ops import resample

CANDIDATES = 16  # nearest neighbours in the flat 72-d space, re-ranked by the mean per-joint distance
# SMPL joint indices: the pelvis, legs and feet; the spine, head, collars, arms and hands
LOWER_BODY = (0, 1, 2, 4, 5, 7, 8, 10, 11)
BODY_PARTS: dict[str, tuple[int, ...]] = {
    "all": tuple(range(24)),
    "lower": LOWER_BODY,
    "upper": tuple(j for j in range(24) if j not in LOWER_BODY),
}
PARTS = (*BODY_PARTS, "halves")


@dataclass
class Coverage:
    """Per-frame nearest-library distances (mm) of one clip and their summary."""

    name: str
    distances_mm: np.ndarray

    @property
    def median_mm(self) -> float:
        return float(np.median(self.distances_mm))

    @property
    def p90_mm(self) -> float:
        return float(np.percentile(self.distances_mm, 90))

    @property
    def share_over_100mm(self) -> float:
        return float((self.distances_mm > 100.0).mean())


def pose_features(clip: MotionClip, body: BodyModel, fps: float = 10.0) -> np.ndarray:
    """(T, 24, 3) joints (m) of ``clip`` at ``fps`` on the mean shape, pelvis at the origin, heading removed."""
    from livehps.rotations import axis_angle_to_matrix

    clip = resample(clip, fps)
    root = Rotation.from_rotvec(clip.poses[:, 0])
    facing = root.apply([0.0, 0.0, 1.0])  # the body's canonical forward axis in the world
    yaw = np.arctan2(facing[:, 1], facing[:, 0])
    poses = clip.poses.copy()
    poses[:, 0] = (Rotation.from_euler("z", -yaw[:, None]) * root).as_rotvec()
    joints = []
    with torch.no_grad():
        for start in range(0, clip.n_frames, 1024):
            chunk = torch.as_tensor(poses[start : start + 1024], dtype=torch.float32)
            count = len(chunk)
            out = body(axis_angle_to_matrix(chunk), torch.zeros(count, body.n_betas), torch.zeros(count, 3),
                       torch.empty(0, dtype=torch.long))  # fmt: skip
            joints.append(out.joints.double().numpy())
    joints = np.concatenate(joints)
    return joints - joints[:, :1]


class Library:
    """The pose features of a set of clips, searchable for each query frame's nearest pose over
    the joints of ``part`` (``BODY_PARTS``), or each half of the body on its own (``"halves"``)."""

    def __init__(self, features: list[np.ndarray], part: str = "all"):
        if part not in PARTS:
            raise ValueError(f"unknown body part {part!r}; one of {', '.join(PARTS)}")
        stacked = np.concatenate(features) if features else np.zeros((0, 24, 3))
        if not len(stacked):
            raise ValueError("an empty motion library covers nothing")
        self.halves = [Library([stacked], "lower"), Library([stacked], "upper")] if part == "halves" else None
        if self.halves is None:
            self.joints = list(BODY_PARTS[part])
            self.features = stacked[:, self.joints]
            self.tree = cKDTree(self.features.reshape(len(self.features), -1))

    def nearest_mm(self, query: np.ndarray) -> np.ndarray:
        """(T,) mean per-joint distance (mm) of each query frame (T, 24, 3) to its nearest library
        frame; for ``"halves"`` the mean over all 24 joints, each half matched on its own."""
        if self.halves is not None:
            return sum(len(half.joints) * half.nearest_mm(query) for half in self.halves) / 24
        query = query[:, self.joints]
        k = min(CANDIDATES, len(self.features))
        _, index = self.tree.query(query.reshape(len(query), -1), k=k)
        index = index.reshape(len(query), k)
        per_joint = np.linalg.norm(self.features[index] - query[:, None], axis=-1).mean(-1)  # (T, k)
        return 1000.0 * per_joint.min(1)


def coverage(library: list[MotionClip], clips: list[MotionClip], body: BodyModel, fps: float = 10.0,
             part: str = "all") -> list[Coverage]:  # fmt: skip
    """Each of ``clips`` against the whole ``library``."""
    index = Library([pose_features(clip, body, fps) for clip in library], part)
    return [Coverage(clip.name, index.nearest_mm(pose_features(clip, body, fps))) for clip in clips]


def leave_one_out(library: list[MotionClip], queries: list[str], body: BodyModel, group_of,
                  fps: float = 10.0, part: str = "all") -> list[Coverage]:  # fmt: skip
    """Each library clip named in ``queries`` against the library without its group
    (``group_of(name) -> group``: its mirror and speed variants) and without every clip made from
    it (a ``layered`` clip ``A+B`` belongs to A's group and B's); one result per group."""
    features = [pose_features(clip, body, fps) for clip in library]
    groups = [{group_of(part) for part in clip.name.split("+")} for clip in library]
    results, scored = [], set()
    for clip, clip_groups, feature in zip(library, groups, features, strict=True):
        if clip.name not in queries or len(clip_groups) > 1:
            continue
        (group,) = clip_groups
        if group in scored:
            continue
        scored.add(group)
        others = [f for f, g in zip(features, groups, strict=True) if group not in g]
        results.append(Coverage(clip.name, Library(others, part).nearest_mm(feature)))
    return results


def summary(results: list[Coverage]) -> dict[str, float]:
    """Median, 90th percentile and share over 100 mm over all frames of ``results``."""
    every = Coverage("all", np.concatenate([r.distances_mm for r in results]))
    return {"frames": len(every.distances_mm), "median_mm": every.median_mm, "p90_mm": every.p90_mm,
            "share_over_100mm": every.share_over_100mm}  # fmt: skip
