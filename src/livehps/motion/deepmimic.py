"""DeepMimic humanoid clips (shipped in ``pybullet_data/data/motions/humanoid3d_*.txt``).

Format: JSON ``{"Loop": ..., "Frames": [[44 floats], ...]}``; per frame: duration (s), root
position (3, metres), then quaternions (w, x, y, z) for root (global), chest, neck, right hip,
[right knee: 1 angle], right ankle, right shoulder, [right elbow: 1 angle], left hip, [left knee],
left ankle, left shoulder, [left elbow]; Y up, the humanoid faces +X. The skeleton's rest offsets
are read from pybullet_data's ``humanoid/humanoid.urdf`` at the 0.25 scale that DeepMimic's
pybullet environment loads it with. Revolute joints (knees, elbows) turn about their local Z.

Joints the source lacks: spine1/spine2 share the chest rotation with spine3 equally, collars,
wrists, hands, feet (toes) and head keep identity local rotations (the head follows the neck).
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from livehps.body import BodyModel
from livehps.motion.clip import MotionClip, MotionFileError
from livehps.motion.retarget import Y_UP_TO_Z_UP, ImportOptions, SourceMotion, retarget

URDF_SCALE = 0.25
# (name, parent, number of values in a frame: 4 = quaternion, 1 = revolute angle)
JOINTS = [
    ("chest", "root", 4), ("neck", "chest", 4), ("right_hip", "root", 4), ("right_knee", "right_hip", 1),
    ("right_ankle", "right_knee", 4), ("right_shoulder", "chest", 4), ("right_elbow", "right_shoulder", 1),
    ("left_hip", "root", 4), ("left_knee", "left_hip", 1), ("left_ankle", "left_knee", 4),
    ("left_shoulder", "chest", 4), ("left_elbow", "left_shoulder", 1),
]  # fmt: skip
# fixed end points (parent, offset in the parent's rest frame, URDF units): they give bone directions.
END_POINTS = {
    "right_wrist": ("right_elbow", None), "left_wrist": ("left_elbow", None),
    "right_toe": ("right_ankle", (0.18, -0.09, 0.0)), "left_toe": ("left_ankle", (0.18, -0.09, 0.0)),
    "head_top": ("neck", (0.0, 0.7, 0.0)),
}  # fmt: skip
MAPPING = {0: "root", 1: "left_hip", 2: "right_hip", 4: "left_knee", 5: "right_knee", 7: "left_ankle",
           8: "right_ankle", 9: "chest", 10: "left_toe", 11: "right_toe", 12: "neck", 15: "head_top",
           16: "left_shoulder", 17: "right_shoulder", 18: "left_elbow", 19: "right_elbow", 20: "left_wrist",
           21: "right_wrist"}  # fmt: skip
LICENCE = "DeepMimic motion data via pybullet_data (zlib licence)"
N_VALUES = 44


def motions_dir() -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath()) / "data" / "motions"


def clip_paths() -> list[Path]:
    """The 15 humanoid clips shipped with pybullet, sorted by name."""
    return sorted(motions_dir().glob("humanoid3d_*.txt"))


def urdf_offsets(path: Path | None = None) -> dict[str, np.ndarray]:
    """Joint name -> origin offset from its parent link (metres), from humanoid.urdf."""
    import pybullet_data

    path = path or Path(pybullet_data.getDataPath()) / "humanoid" / "humanoid.urdf"
    text = path.read_bytes().decode("latin-1")
    offsets = {}
    for name, body in re.findall(r'<joint\s+name\s*=\s*"([^"]+)"(.*?)</joint>', text, flags=re.S):
        xyz = re.search(r'<origin[^>]*xyz\s*=\s*"([^"]+)"', body)
        if xyz:
            offsets[name] = np.array([float(v) for v in xyz.group(1).split()]) * URDF_SCALE
    return offsets


def read_frames(path: Path) -> np.ndarray:
    """(T, 44) frame values; errors name the file and frame."""
    try:
        frames = json.loads(path.read_text())["Frames"]
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise MotionFileError(f"{path}: not a DeepMimic motion file ({error})") from error
    for index, frame in enumerate(frames):
        if len(frame) != N_VALUES:
            raise MotionFileError(f"{path}: frame {index} has {len(frame)} values, expected {N_VALUES}")
    values = np.asarray(frames, dtype=np.float64)
    bad = ~np.isfinite(values).all(1)
    if bad.any():
        raise MotionFileError(f"{path}: frame {int(np.flatnonzero(bad)[0])} holds non-finite values")
    if len(values) < 2:
        raise MotionFileError(f"{path}: fewer than 2 frames")
    return values


def source_motion(path: Path) -> SourceMotion:
    """Parse a clip into a SourceMotion in the Z-up world frame."""
    values = read_frames(path)
    offsets = urdf_offsets()
    names = ["root"] + [name for name, _, _ in JOINTS]
    parents = [-1] + [names.index(parent) for _, parent, _ in JOINTS]
    local = [Rotation.from_quat(values[:, 4:8], scalar_first=True).as_matrix()]  # root, global
    column = 8
    for _, _, size in JOINTS:
        if size == 4:
            local.append(Rotation.from_quat(values[:, column : column + 4], scalar_first=True).as_matrix())
        else:
            local.append(Rotation.from_rotvec(values[:, column, None] * np.array([0.0, 0.0, 1.0])).as_matrix())
        column += size
    rest = [np.zeros(3)] + [offsets[name] for name in names[1:]]
    for end, (parent, offset) in END_POINTS.items():
        names.append(end)
        parents.append(names.index(parent))
        rest.append(offsets[end] if offset is None else np.asarray(offset) * URDF_SCALE)
        local.append(np.tile(np.eye(3), (len(values), 1, 1)))
    rest_positions = np.zeros((len(names), 3))
    world = [None] * len(names)
    for joint, parent in enumerate(parents):
        if parent >= 0:
            rest_positions[joint] = rest_positions[parent] + rest[joint]
        world[joint] = local[joint] if parent < 0 else world[parent] @ local[joint]
    rotations = np.stack(world, axis=1)
    return SourceMotion(
        names=names,
        parents=parents,
        rest_positions=rest_positions @ Y_UP_TO_Z_UP.T,
        rotations=Y_UP_TO_Z_UP @ rotations @ Y_UP_TO_Z_UP.T,
        root_positions=values[:, 1:4] @ Y_UP_TO_Z_UP.T,
        fps=float(1.0 / np.median(values[:, 0])),
    )


# DeepMimic's rig composes rotations (no twist left open): retargeted as ever, untouched by the BVH
# import versions' twist resolution and clamping, so every split made from these clips stays as it was
OPTIONS = ImportOptions(twist_to_limits=False, clamp_to_limits=False)


def import_deepmimic(path: str | os.PathLike, body: BodyModel) -> MotionClip:
    """One DeepMimic clip retargeted onto ``body``."""
    path = Path(path)
    name = path.stem.removeprefix("humanoid3d_")
    return retarget(source_motion(path), MAPPING, body, f"deepmimic_{name}", "DeepMimic (pybullet_data)", LICENCE,
                    options=OPTIONS)  # fmt: skip


def pybullet_available() -> bool:
    """Whether the optional ``pybullet`` package (which ships the clips) is installed."""
    import importlib.util

    return importlib.util.find_spec("pybullet_data") is not None
