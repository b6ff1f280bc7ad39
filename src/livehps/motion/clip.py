"""The motion clip type and its AMASS-style ``.npz`` file.

World frame: Z up, metres, as AMASS. A body posed with ``poses[t]`` (global orientation first)
and ``trans[t]`` stands upright in that frame; the body model's own canonical frame is SMPL's
(Y up), so an upright body's global orientation includes +90 degrees about X.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from livehps.body.skeleton import N_JOINTS


class MotionFileError(ValueError):
    """A motion file is unreadable or inconsistent; the message names file, key/line and frame."""


@dataclass
class MotionClip:
    """Per-frame SMPL parameters.

    poses (T, 24, 3) axis-angle radians, global orientation first; trans (T, 3) metres;
    betas (10,); fps in Hz; name, source, licence and gender as metadata.
    """

    poses: np.ndarray
    trans: np.ndarray
    fps: float
    betas: np.ndarray = field(default_factory=lambda: np.zeros(10))
    name: str = "clip"
    source: str = "unknown"
    licence: str = "unknown"
    gender: str = "neutral"

    def __post_init__(self) -> None:
        self.poses = np.asarray(self.poses, dtype=np.float64)
        self.trans = np.asarray(self.trans, dtype=np.float64)
        self.betas = np.asarray(self.betas, dtype=np.float64)
        self.validate()

    @property
    def n_frames(self) -> int:
        return self.poses.shape[0]

    @property
    def duration(self) -> float:
        """Seconds."""
        return self.n_frames / self.fps

    def validate(self, where: str = "") -> None:
        """Raise MotionFileError on wrong shapes or non-finite values, naming the frame."""
        where = where or self.name
        if self.poses.ndim != 3 or self.poses.shape[1:] != (N_JOINTS, 3):
            raise MotionFileError(f"{where}: poses has shape {self.poses.shape}, expected (T, 24, 3)")
        if self.trans.shape != (self.n_frames, 3):
            raise MotionFileError(f"{where}: trans has shape {self.trans.shape}, expected ({self.n_frames}, 3)")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise MotionFileError(f"{where}: frame rate {self.fps} is not a positive number")
        for key, array in (("poses", self.poses), ("trans", self.trans)):
            bad = ~np.isfinite(array.reshape(self.n_frames, -1)).all(1)
            if bad.any():
                raise MotionFileError(f"{where}: {key} is non-finite at frame {int(np.flatnonzero(bad)[0])}")

    def slice(self, start: int, stop: int) -> MotionClip:
        return replace(self, poses=self.poses[start:stop], trans=self.trans[start:stop])


def save_clip(clip: MotionClip, path: str | os.PathLike) -> Path:
    """Write an AMASS-style npz (poses flattened to (T, 72), plus our metadata keys)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(
        path,
        poses=clip.poses.reshape(clip.n_frames, -1),
        trans=clip.trans,
        betas=clip.betas,
        mocap_framerate=np.float64(clip.fps),
        gender=np.array(clip.gender),
        name=np.array(clip.name),
        source=np.array(clip.source),
        licence=np.array(clip.licence),
    )
    return path


def load_clip(path: str | os.PathLike) -> MotionClip:
    """Read a clip written by :func:`save_clip` or an AMASS SMPL-H npz (22 body joints used)."""
    path = Path(path)
    from livehps.files import ArrayFileError, npz_arrays

    try:
        arrays = npz_arrays(path)
    except ArrayFileError as error:
        raise MotionFileError(f"cannot read motion file: {error}") from None
    return clip_from_amass_arrays(arrays, str(path))


def _require(arrays: dict, key: str, where: str) -> np.ndarray:
    if key not in arrays:
        raise MotionFileError(f"{where}: missing key {key!r}")
    return np.asarray(arrays[key])


def clip_from_amass_arrays(arrays: dict, where: str) -> MotionClip:
    """AMASS layout: poses (T, 156) SMPL-H or (T, 72) SMPL; the first 22 body joints are kept,
    SMPL's two hand joints are zero for SMPL-H (their hands are separate finger joints)."""
    poses = _require(arrays, "poses", where).astype(np.float64)
    if poses.ndim != 2 or poses.shape[1] not in (72, 156, 165):
        raise MotionFileError(f"{where}: poses has shape {poses.shape}, expected (T, 72), (T, 156) or (T, 165)")
    n_frames = poses.shape[0]
    body = np.zeros((n_frames, 24, 3))
    if poses.shape[1] == 72:
        body[:] = poses.reshape(n_frames, 24, 3)
    else:
        body[:, :22] = poses[:, :66].reshape(n_frames, 22, 3)
    fps_key = "mocap_framerate" if "mocap_framerate" in arrays else "mocap_frame_rate"
    betas = np.zeros(10)
    if "betas" in arrays:
        raw = np.asarray(arrays["betas"], dtype=np.float64).reshape(-1)[:10]
        betas[: raw.size] = raw

    def text(key: str, default: str) -> str:
        return str(arrays[key]) if key in arrays else default

    return MotionClip(
        poses=body,
        trans=_require(arrays, "trans", where).astype(np.float64),
        fps=float(_require(arrays, fps_key, where)),
        betas=betas,
        name=text("name", Path(where).stem),
        source=text("source", "AMASS"),
        licence=text("licence", "AMASS licence (non-commercial research)"),
        gender=text("gender", "neutral"),
    )
