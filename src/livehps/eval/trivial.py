"""Trivial baselines that every results table shows: a model that does not beat them has learned
nothing.

- ``mean pose, true heading``: the mean training pose (chordal mean of each joint's local rotation
  over the training frames) and mean training shape, with the GT global orientation, its pelvis
  at the GT pelvis (an oracle for the root: only the articulation is trivial);
- ``mean pose, upright``: the same pose standing upright with one fixed heading (facing -Y),
  its pelvis at the frame's point mean ``Loc`` (what a detector alone gives).

Both answer ``predict_sequence`` like a network (``eval.evaluate.predict_sequence``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from livehps.body import BodyModel
from livehps.motion.retarget import Y_UP_TO_Z_UP
from livehps.preprocess import fill_missing_loc
from livehps.synth.storage import SynthSplit

TRUE_HEADING = "mean pose, true heading"
UPRIGHT = "mean pose, upright"


def mean_rotations(poses: np.ndarray) -> np.ndarray:
    """(N, 24, 3) axis-angle -> (24, 3) axis-angle chordal mean per joint (the SO(3) projection of
    the mean matrix)."""
    matrices = Rotation.from_rotvec(poses.reshape(-1, 3)).as_matrix().reshape(len(poses), -1, 3, 3).mean(0)
    u, _, vh = np.linalg.svd(matrices)
    fix = np.where(np.linalg.det(u @ vh) < 0, -1.0, 1.0)
    u[..., :, 2] *= fix[:, None]
    return Rotation.from_matrix(u @ vh).as_rotvec()


@dataclass
class _Config:
    window: int = 1


@dataclass
class MeanPose:
    """One trivial baseline (``mode`` = TRUE_HEADING or UPRIGHT) fitted on training splits."""

    body: BodyModel
    pose: np.ndarray  # (24, 3) axis-angle, joint 0 unused
    betas: np.ndarray  # (S,)
    mode: str = TRUE_HEADING
    config: _Config = field(default_factory=_Config)

    @classmethod
    def fit(cls, train_paths: list[str], body: BodyModel, mode: str = TRUE_HEADING) -> MeanPose:
        """The mean pose and shape of every frame of the given training splits."""
        poses, betas = [], []
        for path in train_paths:
            split = SynthSplit(path)
            poses.append(split.h5["poses"][:])
            betas.append(split.h5["betas"][:])
            split.close()
        return cls(body, mean_rotations(np.concatenate(poses)), np.concatenate(betas).mean(0), mode)

    def predict_sequence(self, split: SynthSplit, sequence: int) -> dict[str, np.ndarray]:
        n_frames = split.sequence_length(sequence)
        gt = split.window(sequence, 0, n_frames, ("poses", "joints", "loc", "valid"))
        poses = np.repeat(self.pose[None], n_frames, axis=0)
        betas = np.repeat(self.betas[None], n_frames, axis=0)
        if self.mode == TRUE_HEADING:
            poses[:, 0] = gt["poses"][:, 0]
            pelvis = gt["joints"][:, 0]
        else:
            poses[:, 0] = Rotation.from_matrix(Y_UP_TO_Z_UP).as_rotvec()
            pelvis = fill_missing_loc(gt["loc"], gt["valid"]).astype(np.float64)
        with torch.no_grad():
            rest_pelvis = self.body.rest_joints(torch.as_tensor(self.betas[None], dtype=torch.float32))[0, 0].numpy()
        return {"poses": poses, "betas": betas, "trans": pelvis - rest_pelvis}


def trivial_baselines(train_paths: list[str], body: BodyModel) -> dict[str, MeanPose]:
    """Both trivial baselines, named for a results table."""
    fitted = MeanPose.fit(train_paths, body)
    return {TRUE_HEADING: fitted, UPRIGHT: MeanPose(body, fitted.pose, fitted.betas, UPRIGHT)}
