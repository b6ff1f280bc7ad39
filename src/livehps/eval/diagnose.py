"""Where a model loses the heading (issue 14's diagnosis, as a tool): the heading error of the
refined joints (the hip line, before the SMPL solver), of the SMPL joints and of the SMPL root
orientation, the tilt of the predicted "up", and how spread the predicted headings are (the
resultant length of the headings over all frames: 1 = one constant heading for everybody)."""

from __future__ import annotations

import numpy as np
import torch

from livehps.body import posed
from livehps.models.segmenter import segment_inputs
from livehps.models.windowing import window_starts
from livehps.preprocess import fill_missing_loc
from livehps.synth.storage import SynthSplit


def hip_heading(joints: np.ndarray) -> np.ndarray:
    """(..., 24, 3) Z-up joints -> (...) azimuth (radians) of the right-to-left hip line."""
    line = joints[..., 1, :] - joints[..., 2, :]
    return np.arctan2(line[..., 1], line[..., 0])


def root_axes(rotations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(..., 3, 3) SMPL root rotations -> (heading (...) radians of the body's forward +Z, tilt (...)
    degrees of its up +Y from the world's +Z)."""
    forward, up = rotations[..., :, 2], rotations[..., :, 1]
    tilt = np.degrees(np.arccos(np.clip(up[..., 2] / np.linalg.norm(up, axis=-1), -1.0, 1.0)))
    return np.arctan2(forward[..., 1], forward[..., 0]), tilt


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b| wrapped to [0, 180] degrees."""
    return np.degrees(np.abs(np.angle(np.exp(1j * (a - b)))))


@torch.no_grad()
def heading_report(model, split: SynthSplit) -> dict[str, float]:
    """Median heading errors (degrees) of the refined joints, the SMPL joints and the SMPL root;
    mean tilt of the predicted up; resultant length of predicted and GT root headings. Consecutive
    windows, frames with a human point only."""
    length = model.config.window
    rows: dict[str, list[np.ndarray]] = {key: [] for key in ("kpo", "smpl", "root", "tilt", "pred", "gt")}
    for sequence in range(split.n_sequences):
        n_frames = split.sequence_length(sequence)
        for start in window_starts(n_frames, length, length) if n_frames >= length else []:
            window = split.window(sequence, start, length, ("points", "loc", "valid", "poses", "betas", "trans",
                                                            "n_human"))  # fmt: skip
            loc = fill_missing_loc(window["loc"], window["valid"])
            points, loc, _ = segment_inputs(model, window["points"], loc, window["valid"])
            out = model(torch.as_tensor(points)[None], torch.as_tensor(loc, dtype=torch.float32)[None],
                        torch.zeros(0, dtype=torch.long))  # fmt: skip
            truth = posed(model.body, window["poses"], window["betas"], window["trans"])
            seen = window["n_human"] > 0
            gt_heading, _ = root_axes(truth["rotations"][:, 0])
            pred_heading, tilt = root_axes(out["rotmat"][0, :, 0].double().numpy())
            gt_hips = hip_heading(truth["joints"])
            rows["kpo"].append(angle_between(hip_heading(out["joints_kpo"][0].double().numpy()), gt_hips)[seen])
            rows["smpl"].append(angle_between(hip_heading(out["smpl_joints"][0].double().numpy()), gt_hips)[seen])
            rows["root"].append(angle_between(pred_heading, gt_heading)[seen])
            rows["tilt"].append(tilt[seen])
            rows["pred"].append(pred_heading[seen])
            rows["gt"].append(gt_heading[seen])
    values = {key: np.concatenate(parts) for key, parts in rows.items()}
    return {
        "kpo_hip_heading_median_deg": float(np.median(values["kpo"])),
        "smpl_hip_heading_median_deg": float(np.median(values["smpl"])),
        "root_heading_median_deg": float(np.median(values["root"])),
        "root_heading_flipped_share": float((values["root"] > 90).mean()),
        "up_tilt_mean_deg": float(values["tilt"].mean()),
        "pred_heading_resultant": float(np.abs(np.exp(1j * values["pred"]).mean())),
        "gt_heading_resultant": float(np.abs(np.exp(1j * values["gt"]).mean())),
        "frames": int(len(values["root"])),
    }
