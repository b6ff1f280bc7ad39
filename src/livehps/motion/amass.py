"""AMASS ``.npz`` and SURREAL ``.mat`` importers (for users who have those datasets)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from livehps.motion.clip import MotionClip, MotionFileError, _require


def import_surreal(path: str | os.PathLike) -> MotionClip:
    """SURREAL ``*_info.mat``: pose (72, T), shape (10, T), trans (3, T), zrot; 30 fps.

    SURREAL bodies are rotated by ``zrot`` about the vertical axis and need a 90-degree
    rotation about X to stand upright; both are folded into the global orientation here, and
    the translation is rotated alike (about the origin) so the body stays on its path.
    """
    from scipy.io import loadmat

    path = Path(path)
    try:
        mat = loadmat(path)
    except (OSError, ValueError) as error:
        raise MotionFileError(f"{path}: cannot read SURREAL .mat ({error})") from error
    pose = _require(mat, "pose", str(path)).astype(np.float64)
    if pose.ndim != 2 or pose.shape[0] != 72:
        raise MotionFileError(f"{path}: key 'pose' has shape {pose.shape}, expected (72, T)")
    n_frames = pose.shape[1]
    trans = _require(mat, "trans", str(path)).astype(np.float64).reshape(3, n_frames).T
    shape = _require(mat, "shape", str(path)).astype(np.float64).reshape(10, -1)
    zrot = float(np.asarray(mat.get("zrot", [[0.0]])).reshape(-1)[0])
    poses = pose.T.reshape(n_frames, 24, 3).copy()
    upright = Rotation.from_euler("z", zrot) * Rotation.from_euler("x", np.pi / 2)
    poses[:, 0] = (upright * Rotation.from_rotvec(poses[:, 0])).as_rotvec()
    return MotionClip(
        poses=poses,
        trans=upright.apply(trans),
        fps=30.0,
        betas=shape[:, 0],
        name=path.stem,
        source="SURREAL",
        licence="SURREAL licence (non-commercial research)",
    )
