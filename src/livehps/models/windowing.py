"""One windowing path for every user of a model over a sequence (capture, evaluation, validation
of a whole split): overlapping windows of the model's length L, ``stride`` apart (default L/2),
run in batches; each frame's outputs are blended over the windows that cover it with a Hann-shaped
weight that vanishes towards window borders, so no seam appears where windows meet. Rotations are
blended as weighted means of rotation matrices projected back onto SO(3) (chordal mean);
translations linearly; betas are one weighted mean for the whole sequence. Sequences shorter than
L are padded by repeating their last frame. A model with a ``refinement`` (``--refine``) has the
blended sequence refined once, every frame in one fit (``models/refine.refine_sequence``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from livehps.body.skeleton import MIRROR

NO_VERTICES = torch.zeros(0, dtype=torch.long)  # the blending needs rotations and joints only
REFLECT = np.diag([-1.0, 1.0, 1.0])  # --mirror: the sensor frame's x = 0 plane
# on: more accurate on every validation split (docs/model.md "Mirror averaging") at twice the
# network's work, which the faster segmenter (2026-12-18) keeps above 300 frames/s offline here
MIRROR_BY_DEFAULT = True


def default_stride(length: int) -> int:
    """L/2: Hann weights at half overlap sum to ~1 (seamless), twice the frames per second of L/4."""
    return max(1, length // 2)


def window_weights(length: int, blend: str = "hann") -> np.ndarray:
    """(L,) blending weight: ``hann``, a Hann window raised so that every frame keeps a little
    weight; ``none``, flat (with ``stride = L`` that is plain concatenation, for comparison)."""
    if blend == "none":
        return np.ones(length)
    return 0.02 + np.sin(np.pi * (np.arange(length) + 0.5) / length) ** 2


def window_starts(n_frames: int, length: int, stride: int) -> list[int]:
    """Starts of windows with ``stride`` covering all frames; the last ends at the sequence end."""
    starts = list(range(0, max(n_frames - length, 0) + 1, stride))
    if starts[-1] + length < n_frames:
        starts.append(n_frames - length)
    return starts


def project_to_rotation(matrices: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> nearest rotation matrices (SVD; the chordal mean of a weighted sum)."""
    u, _, vt = np.linalg.svd(matrices)
    det = np.linalg.det(u @ vt)
    u[..., :, -1] *= det[..., None]
    return u @ vt


@torch.no_grad()
def run_windows(model, points: np.ndarray, loc: np.ndarray, stride: int | None = None, batch: int = 16,
                blend: str = "hann", extra: Callable[[list[int]], dict] | None = None,
                mirror: bool | None = None, refine: bool = True) -> dict[str, np.ndarray]:  # fmt: skip
    """Blend the model over overlapping windows of points (T, P, 3) centred per frame and loc (T, 3):
    rotation matrices (T, 24, 3, 3), translation (T, 3) of the pelvis, betas (10,), per-frame
    agreement spread between windows (T,) metres. ``extra(starts)``: a model's extra inputs for
    the windows starting at ``starts`` (LIP: ``imu`` (B, L, 4, 12)). ``mirror`` (default: the
    model's ``mirror``, ``--mirror``): every window also runs on the scene mirrored across the
    sensor's x = 0 plane, its answer mirrored back (left and right swapped) and blended in with the
    same weight: twice the network's work (docs/model.md "Mirror averaging"). ``refine=False``:
    without the model's ``refinement`` even where one is attached (the body gate's passes)."""
    length = model.config.window
    stride = stride or default_stride(length)
    n_frames = len(points)
    if n_frames < length:  # pad by holding the last frame
        pad = length - n_frames
        points = np.concatenate([points, np.repeat(points[-1:], pad, 0)])
        loc = np.concatenate([loc, np.repeat(loc[-1:], pad, 0)])
    total = len(points)
    starts = window_starts(total, length, stride)
    flips = [False] * len(starts)
    if getattr(model, "mirror", False) if mirror is None else mirror:
        if extra is not None:
            raise ValueError("--mirror needs a model whose only inputs are the points (LIP's IMUs are not mirrored)")
        starts, flips = starts + starts, flips + [True] * len(starts)
    weight = window_weights(length, blend)
    rot_sum = np.zeros((total, 24, 3, 3))
    pelvis_sum = np.zeros((total, 3))
    refining = refine and getattr(model, "refinement", None) is not None
    target_sum = np.zeros((total, 24, 3)) if refining else None  # the KPO's joints: what --refine fits to
    pelvis_sq = np.zeros(total)
    weight_sum = np.zeros(total)
    betas_sum = np.zeros(model.body.n_betas)
    for first in range(0, len(starts), batch):
        chunk = starts[first : first + batch]
        flipped = np.array(flips[first : first + batch])
        sign = np.where(flipped[:, None], REFLECT.diagonal(), 1.0)  # (W, 3)
        window_points = np.stack([points[s : s + length] for s in chunk]) * sign[:, None, None].astype(np.float32)
        window_points = torch.as_tensor(window_points)
        window_loc = np.stack([loc[s : s + length] for s in chunk]) * sign[:, None]
        window_loc = torch.as_tensor(window_loc, dtype=torch.float32)
        out = model.infer(window_points, window_loc, NO_VERTICES, **(extra(chunk) if extra else {}))
        rotmat = out["rotmat"].double().numpy()
        pelvis = out["translation"].double().numpy() * sign[:, None]
        target = out["joints_kpo"].double().numpy() if refining else None
        if flipped.any():  # back from the mirrored scene: left and right swapped, x reflected (motion/ops.mirror)
            rotmat[flipped] = REFLECT @ rotmat[flipped][:, :, list(MIRROR)] @ REFLECT
            if refining:
                target[flipped] = target[flipped][:, :, list(MIRROR)] * REFLECT.diagonal()
        for k, start in enumerate(chunk):
            span = slice(start, start + length)
            rot_sum[span] += weight[:, None, None, None] * rotmat[k]
            pelvis_sum[span] += weight[:, None] * pelvis[k]
            if refining:
                target_sum[span] += weight[:, None, None] * target[k]
            pelvis_sq[span] += weight * (pelvis[k] ** 2).sum(-1)
            weight_sum[span] += weight
            betas_sum += weight.sum() * out["betas"][k].double().numpy()
    mean_pelvis = pelvis_sum / weight_sum[:, None]
    spread = np.sqrt(np.maximum(pelvis_sq / weight_sum - (mean_pelvis**2).sum(-1), 0.0))
    blended = {
        "rotmat": project_to_rotation(rot_sum / weight_sum[:, None, None, None])[:n_frames],
        "pelvis": mean_pelvis[:n_frames],
        "betas": betas_sum / (weight.sum() * len(starts)),
        "spread": spread[:n_frames],
    }
    if refining:  # --refine: the blended sequence, every frame once
        from livehps.models.refine import refine_sequence

        blended["rotmat"], blended["pelvis"], blended["betas"] = refine_sequence(
            model.body, blended["rotmat"], blended["pelvis"], blended["betas"],
            target_sum[:n_frames] / weight_sum[:n_frames, None, None], (points + loc[:, None])[:n_frames],
            model.refinement,
        )  # fmt: skip
    return blended


POSE_CHUNK = 256  # frames posed on the body model at once (bounded memory for long sequences)


@torch.no_grad()
def blended_joints(body, blended: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """``run_windows``' answer posed on ``body``: SMPL translation (T, 3) and joints (T, 24, 3),
    metres, world frame; joints only (no vertex skinned), ``POSE_CHUNK`` frames at a time."""
    betas = torch.as_tensor(blended["betas"], dtype=torch.float32)
    trans = blended["pelvis"] - body.rest_joints(betas[None])[0, 0].double().numpy()
    rotmat = torch.as_tensor(blended["rotmat"], dtype=torch.float32)
    translation = torch.as_tensor(trans, dtype=torch.float32)
    chunks = [slice(start, start + POSE_CHUNK) for start in range(0, len(rotmat), POSE_CHUNK)]
    joints = np.concatenate([body(rotmat[part], betas[None].expand(len(rotmat[part]), -1), translation[part],
                                  NO_VERTICES).joints.double().numpy() for part in chunks])  # fmt: skip
    return trans, joints
