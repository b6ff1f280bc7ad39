"""Evaluate a model on a synthesis split: per-sequence metrics and a summary.

Each sequence is predicted the way capture predicts it (``models/windowing.py``: overlapping
windows, Hann-blended, one betas per sequence).
Ground truth: the stored SMPL parameters posed on the same body model. Frames
without a single human point are not scored (``metrics.sequence_metrics``: their share and
their J Err (PST) are reported apart).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from livehps.body import posed
from livehps.data.imu import simulate_imus
from livehps.eval.metrics import SequenceMetrics, sequence_metrics, summarise
from livehps.models.segmenter import segment_inputs
from livehps.models.windowing import run_windows
from livehps.preprocess import fill_missing_loc
from livehps.rotations import matrix_to_axis_angle
from livehps.synth.storage import SynthSplit

GT_KEYS = ("points", "loc", "poses", "betas", "trans", "joints")


@torch.no_grad()
def predict_sequence(model, split: SynthSplit, sequence: int) -> dict[str, np.ndarray] | None:
    """Per-frame predictions of one sequence (None when it is shorter than a window), through the
    windowing that capture ships (``models/windowing.py``: overlapping windows, Hann blend, one
    betas per sequence); a model that predicts whole sequences itself (``eval/trivial.py``) is
    asked directly."""
    if hasattr(model, "predict_sequence"):
        return model.predict_sequence(split, sequence)
    length = model.config.window
    n_frames = split.sequence_length(sequence)
    if n_frames < length:
        return None
    window = split.window(sequence, 0, n_frames, ("points", "loc", "valid", "poses", "joints"))
    loc = fill_missing_loc(window["loc"], window["valid"])
    extra = None
    if model.uses_imu:  # LIP: IMU readings simulated from the ground truth
        imu = simulate_imus(window["poses"], window["joints"], float(window["fps"]), sequence * 10_007)

        def extra(starts: list[int]) -> dict[str, torch.Tensor]:
            return {"imu": torch.as_tensor(np.stack([imu[s : s + length] for s in starts]))}

    points, loc, _ = segment_inputs(model, window["points"], loc, window["valid"])
    blended = run_windows(model, points, loc, extra=extra)
    betas = torch.as_tensor(blended["betas"], dtype=torch.float32)
    rest_pelvis = model.body.rest_joints(betas[None])[0, 0].double().numpy()
    poses = matrix_to_axis_angle(torch.as_tensor(blended["rotmat"])).numpy()
    return {"poses": poses, "betas": np.repeat(blended["betas"][None], n_frames, 0),
            "trans": blended["pelvis"] - rest_pelvis}  # fmt: skip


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
    predictions: list[dict[str, np.ndarray]] = field(default_factory=list)  # PREDICTION_KEYS per sequence


# what ``livehps eval --save-predictions`` writes per sequence (eval/report.write_predictions)
PREDICTION_KEYS = {
    "pred_poses": "(T, 24, 3) predicted SMPL pose, axis-angle (rad), global orientation first",
    "pred_betas": "(T, 10) predicted shape (one per sequence, repeated)",
    "pred_trans": "(T, 3) predicted SMPL translation (m)",
    "pred_joints": "(T, 24, 3) predicted joints, world frame (m)",
    "gt_poses": "(T, 24, 3) ground-truth pose, axis-angle (rad)",
    "gt_betas": "(T, 10) ground-truth shape",
    "gt_trans": "(T, 3) ground-truth translation (m)",
    "gt_joints": "(T, 24, 3) ground-truth joints, world frame (m)",
    "seen": "(T,) bool: the frame holds at least one human point (only these are scored)",
    "fps": "() frame rate (Hz)",
    "sequence": "() index of the sequence in its split",
}


def evaluate_detailed(model, split: SynthSplit, paper_compatible: bool = False) -> SplitResult:
    """Every sequence of ``split``: metrics plus the per-frame data of the plots."""
    body = model.body
    result = SplitResult({}, [])
    for sequence in range(split.n_sequences):
        prediction = predict_sequence(model, split, sequence)
        if prediction is None:
            continue
        n_frames = split.sequence_length(sequence)
        gt = split.window(sequence, 0, n_frames, ("poses", "betas", "trans", "noise_ratio", "distance", "n_human"))
        pred_posed = posed(body, prediction["poses"], prediction["betas"], prediction["trans"])
        gt_posed = posed(body, gt["poses"], gt["betas"], gt["trans"])
        metrics = sequence_metrics(pred_posed, gt_posed, float(gt["fps"]), paper_compatible, seen=gt["n_human"] > 0)
        result.metrics.append(metrics)
        result.sequences.append({"sequence": sequence, **metrics.as_dict(),
                                 "noise_ratio": float(gt["noise_ratio"].mean()),
                                 "distance_m": float(gt["distance"].mean())})  # fmt: skip
        result.pelvis.append((pred_posed["joints"][:, 0], gt_posed["joints"][:, 0]))
        result.frame_error_mm.append(1000 * np.linalg.norm(pred_posed["joints"] - gt_posed["joints"], axis=-1).mean(1))
        result.noise_ratio.append(np.asarray(gt["noise_ratio"], dtype=np.float64))
        result.distance.append(np.asarray(gt["distance"], dtype=np.float64))
        result.predictions.append({
            "pred_poses": prediction["poses"], "pred_betas": prediction["betas"], "pred_trans": prediction["trans"],
            "pred_joints": pred_posed["joints"], "gt_poses": gt["poses"], "gt_betas": gt["betas"],
            "gt_trans": gt["trans"], "gt_joints": gt_posed["joints"], "seen": gt["n_human"] > 0,
            "fps": np.float64(gt["fps"]), "sequence": np.int64(sequence)})  # fmt: skip
    if not result.metrics:
        raise ValueError(f"{split.path}: no sequence is as long as the model's window ({model.config.window})")
    result.summary = summarise(result.metrics)
    return result


def evaluate_split(model, split: SynthSplit, paper_compatible: bool = False) -> tuple[list[SequenceMetrics], dict]:
    """Metrics of every sequence of ``split`` and their frame-weighted summary."""
    result = evaluate_detailed(model, split, paper_compatible)
    return result.metrics, result.summary


def render_sequences(model, split: SynthSplit, sequences: list[int], out, label: str) -> list:
    """Predicted mesh over the ground truth for ``sequences`` of ``split`` (``viz/compare.py``);
    returns the PNG paths (``out/<label>_<split>_<sequence>.png``)."""
    from pathlib import Path

    from livehps.viz.compare import render_comparison

    written = []
    for sequence in (s for s in sequences if s < split.n_sequences):
        prediction = predict_sequence(model, split, sequence)
        if prediction is None:
            continue
        n_frames = split.sequence_length(sequence)
        gt = split.window(sequence, 0, n_frames, ("poses", "betas", "trans"))
        pred_posed = posed(model.body, prediction["poses"], prediction["betas"], prediction["trans"])
        gt_posed = posed(model.body, gt["poses"], gt["betas"], gt["trans"])
        points = [split.raw_frame(sequence, k)[0] for k in range(n_frames)]
        name = f"{label}_{split.path.parent.name}_{split.path.stem}_{sequence}".replace(" ", "_").replace(",", "")
        title = f"{label}: {split.path.parent.name}/{split.path.stem} sequence {sequence} ({split.seq_clip[sequence]})"
        written.append(render_comparison(gt_posed["vertices"], pred_posed["vertices"], model.body.faces.numpy(),
                                         Path(out) / f"{name}.png", points, title=title))  # fmt: skip
    return written
