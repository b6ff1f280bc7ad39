"""Which points are the person: a per-point human segmenter ahead of the network (beyond the paper).

Why (issue 14, measured): on `noisemotion/test` the shipped network scores J Err (PS) 190 mm with
31 % of frames flipped front to back; given only the simulator's human hits of the same frames it
scores 152 mm with 11 % flipped. Objects and passers-by in the crop, not the pose itself, cost
most of the heading. The paper leaves the noise to the network (the distilled tracker and the
NVP); this module removes what it can before the network sees it, and is a switch: off, the
pipeline is the paper's.

Shapes: B windows of L frames of P centred points (the network's own input, ``preprocess``).
Per frame a PointNet (per-point features and a max-pooled frame feature), the frame features and
the trajectory of Loc through a bidirectional GRU over the window (a person moves coherently, a
box does not; a passer-by comes and goes), then a per-point head on [point feature, window
context] -> one logit per point. Like the network it runs in the sensor frame (``frames.py``):
the window rotated about the vertical by minus the azimuth of its mean Loc. With
``motion_features`` (the shipped segmenter) each point also carries its distance to the nearest
point of the previous and the next frame (``frame_motion``): what stands still is not the person.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from livehps.body.skeleton import PARENTS
from livehps.config import CONFIG_ROOT, from_dict, load_config, named_yaml
from livehps.models.frames import rotate_points, sensor_yaw, yaw_matrix
from livehps.models.layers import PointNet, folded_batch_norm, linear, mlp, pointwise
from livehps.models.windowing import blended_joints, default_stride, run_windows, window_starts, window_weights
from livehps.preprocess import fill_missing_loc, normalise_frame

ARCHITECTURE = "segmenter"
SHIPPED_SEGMENTER = Path(__file__).resolve().parent / "weights" / "segmenter_small.pt"
SEGMENT_BY_DEFAULT = True  # capture, stream and eval without --segment / --no-segment (measured: docs/model.md)
# off: better on every validation split, but on noisemotion/test J Err (PST) +10.8 mm where the network's
# body stood on an object and the gate kept the object (docs/model.md "The body gate")
GATE_BY_DEFAULT = False


@dataclass
class SegmenterConfig:
    point_dims: tuple[int, ...] = (32, 64)  # per-point layers after the 3 input coordinates
    feature_dim: int = 128  # max-pooled frame feature
    trajectory_dim: int = 16
    hidden: int = 64  # GRU units per direction
    head_dim: int = 64
    window: int = 32  # frames per window (the network's L)
    threshold: float = 0.5  # human probability at or above which a point is kept
    # beyond xyz, each point's distance to the nearest point of the previous and of the next frame
    # (world frame): what stands still (boxes, walls, furniture) against what moves (``frame_motion``)
    motion_features: bool = False


def segmenter_config(name_or_path: str) -> SegmenterConfig:
    return load_config(SegmenterConfig, named_yaml(CONFIG_ROOT / "model", name_or_path, "segmenter config"))


class HumanSegmenter(nn.Module):
    def __init__(self, config: SegmenterConfig):
        super().__init__()
        self.config = config
        self.pointnet = PointNet(config.point_dims, config.feature_dim, in_dim=5 if config.motion_features else 3)
        self.trajectory = mlp([3, config.trajectory_dim, config.trajectory_dim], final_activation=True)
        self.temporal = nn.GRU(config.feature_dim + config.trajectory_dim, config.hidden, batch_first=True,
                               bidirectional=True)  # fmt: skip
        self.head = pointwise(self.pointnet.point_dim + 2 * config.hidden, config.head_dim)
        self.logit = nn.Linear(config.head_dim, 1)

    def forward(self, points: torch.Tensor, loc: torch.Tensor, frames: slice | None = None,
                motion: torch.Tensor | None = None) -> torch.Tensor:  # fmt: skip
        """points (B, L, P, 3) centred per frame, loc (B, L, 3) world metres -> logits (B, L, P);
        ``frames``: those frames' logits only (B, L', P) (every frame still informs the context);
        ``motion``: ``frame_motion(points, loc)`` computed beforehand (``human_probability``)."""
        batch, length, n_points, _ = points.shape
        rotation = yaw_matrix(-sensor_yaw(loc))
        inputs = rotate_points(points, rotation)
        if self.config.motion_features:
            inputs = torch.cat([inputs, frame_motion(points, loc) if motion is None else motion], -1)
        trajectory = rotate_points(loc - loc[:, :1], rotation)
        per_point, frame_feature = self.pointnet(inputs.reshape(batch * length, n_points, -1))
        context, _ = self.temporal(torch.cat([frame_feature.view(batch, length, -1), self.trajectory(trajectory)], -1))
        per_point = per_point.view(batch, length, n_points, -1)
        if frames is not None:
            per_point, context = per_point[:, frames], context[:, frames]
        return self.logit(self.head_hidden(per_point, context))[..., 0]

    def head_hidden(self, per_point: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        """The head's layer on [point feature, window context] (B, L, P, C + 2H) without building
        that tensor: its Linear splits into a per-point and a per-frame product (the context is one
        vector per frame), 3x fewer per-point multiply-adds and no (B, L, P, C + 2H) copy."""
        layer, norm, activation = self.head
        if self.training:
            weight, bias = layer.weight, layer.bias
        else:  # BatchNorm folded into the Linear (``layers.apply_pointwise``)
            weight, bias = folded_batch_norm(layer, norm)
        point_dim = per_point.shape[-1]
        rows = per_point.reshape(-1, point_dim)
        hidden = linear(rows, weight[:, :point_dim], bias).view(*per_point.shape[:-1], -1)
        hidden = hidden + F.linear(context, weight[:, point_dim:])[:, :, None]
        if self.training:
            hidden = norm(hidden.reshape(-1, hidden.shape[-1])).view(hidden.shape)
        return activation(hidden)


MOTION_CLAMP_M = 0.5  # farther than this counts as "moved"; the features are scaled to [0, 1]
MOTION_CHUNK = 64  # frame pairs at once: 64 x 256 x 256 distances, 16 MB


@torch.no_grad()
def frame_motion(points: torch.Tensor, loc: torch.Tensor) -> torch.Tensor:
    """points (B, L, P, 3) centred per frame, loc (B, L, 3) -> (B, L, P, 2): each point's distance
    (clamped at ``MOTION_CLAMP_M``, divided by it) to the nearest point of the previous frame and
    of the next, in the world (sensor) frame. A window's first frame takes its next frame's
    distance for the previous one, its last frame (the newest, when streaming) the reverse.
    A static object's points lie on the surface seen a frame earlier (a sample spacing away), a
    moving person's do not; a frame alone (L = 1) gets zeros."""
    batch, length, n_points, _ = points.shape
    if length == 1:
        return points.new_zeros(batch, 1, n_points, 2)
    return motion_from_pairs(*pair_distances(points, loc))


def pair_distances(points: torch.Tensor, loc: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """points (B, L, P, 3) centred per frame, loc (B, L, 3) -> (to_previous, to_next), each
    (B, L - 1, P) metres: frame t + 1's points to their nearest point of frame t, and frame t's
    to their nearest of frame t + 1."""
    batch, length, n_points, _ = points.shape
    # the earlier frame moved into the later one's centred frame: small coordinates keep the
    # matrix-product form of the distances within ~0.5 mm (world coordinates 20 m out: ~7 mm)
    shift = (loc[:, :-1] - loc[:, 1:])[:, :, None]
    later = points[:, 1:].reshape(-1, n_points, 3)
    earlier = (points[:, :-1] + shift).reshape(-1, n_points, 3)
    to_previous, to_next = [], []
    for first in range(0, len(later), MOTION_CHUNK):
        a, b = later[first : first + MOTION_CHUNK], earlier[first : first + MOTION_CHUNK]
        # squared distances |a|^2 + |b|^2 - 2 a.b (what cdist computes), square root taken only of
        # the minima: two passes over the (n, P, P) matrix instead of cdist's four
        squared = torch.baddbmm((a * a).sum(-1)[:, :, None], a, b.transpose(1, 2), alpha=-2.0)
        squared += (b * b).sum(-1)[:, None, :]
        to_previous.append(squared.amin(-1))  # each later point to the earlier frame
        to_next.append(squared.amin(-2))  # each earlier point to the later frame
    shape = (batch, length - 1, n_points)
    return tuple(torch.cat(part).clamp_min(0.0).sqrt().view(shape) for part in (to_previous, to_next))


def motion_from_pairs(to_previous: torch.Tensor, to_next: torch.Tensor) -> torch.Tensor:
    """``pair_distances`` of a window (B, L - 1, P) each -> its ``frame_motion`` (B, L, P, 2)."""
    previous = torch.cat([to_next[:, :1], to_previous], 1)  # the first frame borrows its next's
    following = torch.cat([to_next, to_previous[:, -1:]], 1)  # the last its previous'
    return torch.stack([previous, following], -1).clamp(max=MOTION_CLAMP_M) / MOTION_CLAMP_M


def save_segmenter(path: Path, segmenter: HumanSegmenter, extra: dict | None = None) -> Path:
    from livehps.models.checkpoint import code_version, write_atomic

    state = {"model": segmenter.state_dict(), "segmenter_config": asdict(segmenter.config),
             "architecture": ARCHITECTURE, "code_version": code_version(), **(extra or {})}  # fmt: skip
    write_atomic(Path(path), state)
    return Path(path)


def load_segmenter(path: str | Path | None = None) -> HumanSegmenter:
    """The segmenter of a checkpoint (default: the shipped one), in eval mode."""
    from livehps.models.checkpoint import CheckpointError, read_checkpoint

    path = Path(path) if path is not None else SHIPPED_SEGMENTER
    state = read_checkpoint(path, ("model", "segmenter_config", "architecture"))
    if state["architecture"] != ARCHITECTURE:
        raise CheckpointError(f"{path}: a {state['architecture']} checkpoint, not a segmenter")
    segmenter = HumanSegmenter(from_dict(SegmenterConfig, state["segmenter_config"], f"{path}: segmenter_config"))
    segmenter.load_state_dict(state["model"])
    return segmenter.eval()


@torch.no_grad()
def human_probability(segmenter: HumanSegmenter, points: np.ndarray, loc: np.ndarray, batch: int = 16) -> np.ndarray:
    """points (T, P, 3) centred per frame, loc (T, 3) -> (T, P) probability that each point is the
    person's, blended over overlapping windows (the network's windowing: stride L/2, Hann weights)."""
    length = segmenter.config.window
    n_frames = len(points)
    if n_frames < length:  # pad by holding the last frame
        points = np.concatenate([points, np.repeat(points[-1:], length - n_frames, 0)])
        loc = np.concatenate([loc, np.repeat(loc[-1:], length - n_frames, 0)])
    starts = window_starts(len(points), length, default_stride(length))
    weight = window_weights(length)
    total = np.zeros(points.shape[:2])
    weight_sum = np.zeros(len(points))
    pairs = None
    if segmenter.config.motion_features and length > 1:  # each frame pair once, not once per window
        pairs = pair_distances(torch.as_tensor(points, dtype=torch.float32)[None],
                               torch.as_tensor(loc, dtype=torch.float32)[None])  # fmt: skip
    for first in range(0, len(starts), batch):
        chunk = starts[first : first + batch]
        window_points = torch.as_tensor(np.stack([points[s : s + length] for s in chunk]), dtype=torch.float32)
        window_loc = torch.as_tensor(np.stack([loc[s : s + length] for s in chunk]), dtype=torch.float32)
        motion = None
        if pairs is not None:
            motion = motion_from_pairs(*(torch.cat([part[:, s : s + length - 1] for s in chunk]) for part in pairs))
        probability = torch.sigmoid(segmenter(window_points, window_loc, motion=motion)).double().numpy()
        for k, start in enumerate(chunk):
            total[start : start + length] += weight[:, None] * probability[k]
            weight_sum[start : start + length] += weight
    return (total / weight_sum[:, None])[:n_frames]


def first_occurrences(points: np.ndarray) -> np.ndarray:
    """(T, P, 3) -> (T, P) bool: each frame's points that no earlier point of that frame repeats
    exactly (``np.unique(points[t], axis=0, return_index=True)``, every frame in one sort)."""
    n_frames, n_points = points.shape[:2]
    rows = points.reshape(-1, 3)
    frame = np.repeat(np.arange(n_frames), n_points)
    order = np.lexsort((np.arange(len(rows)), rows[:, 2], rows[:, 1], rows[:, 0], frame))
    ordered = rows[order]
    repeat = (frame[order][1:] == frame[order][:-1]) & (ordered[1:] == ordered[:-1]).all(1)
    first = np.zeros(len(rows), dtype=bool)
    first[order[np.concatenate([[True], ~repeat])]] = True
    return first.reshape(n_frames, n_points)


def keep_human(points: np.ndarray, loc: np.ndarray, valid: np.ndarray, probability: np.ndarray,
               threshold: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """The network's inputs rebuilt from the points judged human: each frame's distinct points with
    ``probability >= threshold``, resampled and centred as ``preprocess`` does (tiled when fewer
    than P). A frame left without a point becomes empty (``valid`` False, Loc interpolated from
    its neighbours), as a frame the sensor missed. Returns points (T, P, 3) float32, loc (T, 3),
    valid (T,), kept (T,) the number of distinct points kept."""
    n_frames, n_points = points.shape[:2]
    out_points = np.zeros_like(points, dtype=np.float32)
    out_loc = np.array(loc, dtype=np.float64, copy=True)
    out_valid = np.zeros(n_frames, dtype=bool)
    kept = np.zeros(n_frames, dtype=np.int64)
    human_points = first_occurrences(points) & (probability >= threshold)  # tiled frames repeat their points
    for frame in np.flatnonzero(valid):
        human = np.flatnonzero(human_points[frame])
        kept[frame] = len(human)
        if len(human):
            world = points[frame, human].astype(np.float64) + loc[frame]
            out_points[frame], out_loc[frame], out_valid[frame] = normalise_frame(world, n_points)
    return out_points, fill_missing_loc(out_loc, out_valid), out_valid, kept


def segment_sequence(segmenter: HumanSegmenter, points: np.ndarray, loc: np.ndarray, valid: np.ndarray,
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """``keep_human`` on the segmenter's probabilities (training; capture and evaluation go
    through ``segment_for_model``, which adds the body gate)."""
    probability = human_probability(segmenter, points, loc)
    return keep_human(points, loc, valid, probability, segmenter.config.threshold)


@dataclass(frozen=True)
class BodyGate:
    """The segmentation checked against the network's own body (beyond the paper; ``--gate``).
    The network runs on the segmented points (unmirrored, unrefined), its skeleton is posed, and
    every point farther than ``radius_m`` from all 23 bones is dropped unless the segmenter gave it
    at least ``keep_above``; ``passes`` times, each pass gating the segmenter's own probabilities
    by the latest body. What the segmenter keeps of a box or a passer-by a body width away goes;
    what it is sure of stays, so a limb the network missed is not cut off."""

    radius_m: float = 0.18
    keep_above: float = 0.9
    passes: int = 2


BONE_PARENTS = np.array(PARENTS[1:])  # the 23 bones: joint j = 1..23 to its parent
GATE_CHUNK = 64  # frames at once: 64 x 256 points x 23 bones x 3, 9 MB


def bone_distances(joints: np.ndarray, points: np.ndarray) -> np.ndarray:
    """joints (T, 24, 3), points (T, P, 3), world metres -> (T, P) each point's distance (m) to
    the nearest bone, a bone being the segment from a joint to its parent."""
    out = np.empty(points.shape[:2])
    for first in range(0, len(points), GATE_CHUNK):
        frames = slice(first, first + GATE_CHUNK)
        start, end = joints[frames, BONE_PARENTS][:, None], joints[frames, 1:][:, None]  # (T', 1, 23, 3)
        bone = end - start
        offset = points[frames, :, None] - start  # (T', P, 23, 3)
        along = np.clip((offset * bone).sum(-1) / np.maximum((bone * bone).sum(-1), 1e-12), 0.0, 1.0)
        out[frames] = np.linalg.norm(offset - along[..., None] * bone, axis=-1).min(-1)
    return out


def gate_by_body(model, points: np.ndarray, loc: np.ndarray, valid: np.ndarray, probability: np.ndarray,
                 gate: BodyGate) -> np.ndarray:  # fmt: skip
    """``BodyGate``'s passes: the segmenter's ``probability`` (T, P) with the points far from the
    network's body set to 0. points (T, P, 3) centred per frame, loc (T, 3) as ``keep_human``."""
    threshold = model.segmenter.config.threshold
    world = points.astype(np.float64) + loc[:, None]
    gated = probability
    for _ in range(gate.passes):
        kept_points, kept_loc, _, _ = keep_human(points, loc, valid, gated, threshold)
        _, joints = blended_joints(model.body, run_windows(model, kept_points, kept_loc, mirror=False, refine=False))
        far = bone_distances(joints, world) > gate.radius_m
        gated = np.where(far & (probability < gate.keep_above), 0.0, probability)
    return gated


def segment_for_model(model, points: np.ndarray, loc: np.ndarray, valid: np.ndarray,
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """``segment_sequence`` with the model's ``gate`` (``BodyGate``) where one is set: what capture
    and evaluation call for a model with a segmenter attached."""
    probability = human_probability(model.segmenter, points, loc)
    if getattr(model, "gate", None) is not None:
        probability = gate_by_body(model, points, loc, valid, probability, model.gate)
    return keep_human(points, loc, valid, probability, model.segmenter.config.threshold)


def segment_inputs(model, points: np.ndarray, loc: np.ndarray, valid: np.ndarray,
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """A model's inputs through its ``segmenter`` where one is attached (``--segment``), gated by
    its body where it has a ``gate`` (``--gate``), else unchanged."""
    if model.segmenter is None:
        return points, loc, valid
    points, loc, valid, _ = segment_for_model(model, points, loc, valid)
    return points, loc, valid
