"""Evaluate a model on a synthesis split: per-sequence metrics and a summary.

Each sequence is cut into consecutive windows of the model's length (the last window is aligned
to the sequence's end, so every frame is predicted; overlapping frames keep the earlier window's
prediction). Ground truth: the stored SMPL parameters posed on the same body model.
"""

from __future__ import annotations

import numpy as np
import torch

from livehps.body import BodyModel
from livehps.data.imu import simulate_imus
from livehps.data.preprocess import fill_missing_loc
from livehps.data.storage import SynthSplit
from livehps.eval.metrics import SequenceMetrics, sequence_metrics, summarise
from livehps.rotations import axis_angle_to_matrix

GT_KEYS = ("points", "loc", "poses", "betas", "trans", "joints")


def window_starts(n_frames: int, length: int) -> list[int]:
    """Starts of consecutive windows covering every frame (the last one ends at the end)."""
    if n_frames < length:
        return []
    starts = list(range(0, n_frames - length + 1, length))
    if starts[-1] + length < n_frames:
        starts.append(n_frames - length)
    return starts


def posed(body: BodyModel, poses: np.ndarray, betas: np.ndarray, trans: np.ndarray) -> dict[str, np.ndarray]:
    """Joints, vertices, global and local rotations of (T, 24, 3) poses on (T, 10) betas."""
    with torch.no_grad():
        local = axis_angle_to_matrix(torch.as_tensor(poses, dtype=torch.float32))
        out = body(local, torch.as_tensor(betas, dtype=torch.float32), torch.as_tensor(trans, dtype=torch.float32))
    return {"joints": out.joints.numpy().astype(np.float64), "vertices": out.vertices.numpy().astype(np.float64),
            "rotations": out.joint_rotations.numpy().astype(np.float64),
            "local_rotations": local.numpy().astype(np.float64)}  # fmt: skip


@torch.no_grad()
def predict_sequence(model, split: SynthSplit, sequence: int) -> dict[str, np.ndarray] | None:
    """Per-frame predictions of one sequence (None when it is shorter than a window)."""
    length = model.config.window
    n_frames = split.sequence_length(sequence)
    starts = window_starts(n_frames, length)
    if not starts:
        return None
    poses = np.zeros((n_frames, 24, 3))
    betas = np.zeros((n_frames, model.body.n_betas))
    trans = np.zeros((n_frames, 3))
    filled = np.zeros(n_frames, dtype=bool)
    for start in starts:
        window = split.window(sequence, start, length, ("points", "loc", "valid", "poses", "joints"))
        loc = fill_missing_loc(window["loc"], window["valid"])
        inputs = {}
        if getattr(model, "uses_imu", False):  # LIP: IMU readings simulated from the ground truth
            imu = simulate_imus(window["poses"], window["joints"], float(window["fps"]), sequence * 10_007 + start)
            inputs["imu"] = torch.as_tensor(imu)[None]
        out = model.infer(torch.as_tensor(window["points"])[None], torch.as_tensor(loc)[None], **inputs)
        new = ~filled[start : start + length]
        frames = np.arange(start, start + length)[new]
        poses[frames] = out["pose_axis_angle"][0].numpy()[new]
        betas[frames] = out["betas"][0].numpy()
        trans[frames] = out["trans"][0].numpy()[new]
        filled[start : start + length] = True
    return {"poses": poses, "betas": betas, "trans": trans}


def evaluate_split(model, split: SynthSplit, paper_compatible: bool = False) -> tuple[list[SequenceMetrics], dict]:
    """Metrics of every sequence of ``split`` and their frame-weighted summary."""
    body = model.body
    per_sequence = []
    for sequence in range(split.n_sequences):
        prediction = predict_sequence(model, split, sequence)
        if prediction is None:
            continue
        gt = split.window(sequence, 0, split.sequence_length(sequence), ("poses", "betas", "trans"))
        pred_posed = posed(body, prediction["poses"], prediction["betas"], prediction["trans"])
        gt_posed = posed(body, gt["poses"], gt["betas"], gt["trans"])
        per_sequence.append(sequence_metrics(pred_posed, gt_posed, float(gt["fps"]), paper_compatible))
    if not per_sequence:
        raise ValueError(f"{split.path}: no sequence is as long as the model's window ({model.config.window})")
    return per_sequence, summarise(per_sequence)
