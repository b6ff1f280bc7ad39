"""Evaluate a model on a synthesis split: per-sequence metrics and a summary.

Each sequence is cut into consecutive windows of the model's length (the last window is aligned
to the sequence's end, so every frame is predicted; overlapping frames keep the earlier window's
prediction). Ground truth: the stored SMPL parameters posed on the same body model.
"""

from __future__ import annotations

from dataclasses import dataclass, field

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


@dataclass
class SplitResult:
    """One method on one split: summary, per-sequence metrics, and per-frame details for plots."""

    summary: dict
    sequences: list[dict]  # per-sequence rows: metrics, noise ratio, distance
    metrics: list[SequenceMetrics] = field(default_factory=list)
    pelvis: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # (pred, gt) (T, 3) per sequence
    frame_error_mm: list[np.ndarray] = field(default_factory=list)  # (T,) global joint error
    noise_ratio: list[np.ndarray] = field(default_factory=list)
    distance: list[np.ndarray] = field(default_factory=list)


def evaluate_detailed(model, split: SynthSplit, paper_compatible: bool = False) -> SplitResult:
    """Every sequence of ``split``: metrics plus the per-frame data of the plots."""
    body = model.body
    result = SplitResult({}, [])
    for sequence in range(split.n_sequences):
        prediction = predict_sequence(model, split, sequence)
        if prediction is None:
            continue
        n_frames = split.sequence_length(sequence)
        gt = split.window(sequence, 0, n_frames, ("poses", "betas", "trans", "noise_ratio", "distance"))
        pred_posed = posed(body, prediction["poses"], prediction["betas"], prediction["trans"])
        gt_posed = posed(body, gt["poses"], gt["betas"], gt["trans"])
        metrics = sequence_metrics(pred_posed, gt_posed, float(gt["fps"]), paper_compatible)
        result.metrics.append(metrics)
        result.sequences.append({"sequence": sequence, **metrics.as_dict(),
                                 "noise_ratio": float(gt["noise_ratio"].mean()),
                                 "distance_m": float(gt["distance"].mean())})  # fmt: skip
        result.pelvis.append((pred_posed["joints"][:, 0], gt_posed["joints"][:, 0]))
        result.frame_error_mm.append(1000 * np.linalg.norm(pred_posed["joints"] - gt_posed["joints"], axis=-1).mean(1))
        result.noise_ratio.append(np.asarray(gt["noise_ratio"], dtype=np.float64))
        result.distance.append(np.asarray(gt["distance"], dtype=np.float64))
    if not result.metrics:
        raise ValueError(f"{split.path}: no sequence is as long as the model's window ({model.config.window})")
    result.summary = summarise(result.metrics)
    return result


def evaluate_split(model, split: SynthSplit, paper_compatible: bool = False) -> tuple[list[SequenceMetrics], dict]:
    """Metrics of every sequence of ``split`` and their frame-weighted summary."""
    result = evaluate_detailed(model, split, paper_compatible)
    return result.metrics, result.summary
