"""Offline capture: a ``PointSequence`` of one person -> per-frame SMPL motion.

1. Frames are put on a regular time grid at the sequence's nominal rate; grid slots without an
   input frame (gaps in the timestamps) become *missing* frames, fed to the network as empty
   frames (the paper's handling of frames without points) and flagged in the output.
2. Every frame is preprocessed as in training (FPS to 256 points, tiling of small frames, Loc);
   empty frames get their Loc interpolated from the nearest observed frames.
3. Overlapping windows, blended (``models/windowing.py``, the same code that evaluation uses).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from livehps.capture.io import PointSequence, nominal_fps
from livehps.models.segmenter import segment_for_model
from livehps.models.windowing import blended_joints, default_stride, run_windows, window_starts
from livehps.preprocess import fill_missing_loc, normalise_frame
from livehps.rotations import matrix_to_axis_angle

FLAG_MISSING = 1  # no input frame at this time (gap in the timestamps)
FLAG_EMPTY = 2  # an input frame with no point
FLAG_SPARSE = 4  # fewer than SPARSE_POINTS points: the pose there is a guess from its neighbours
SPARSE_POINTS = 16
DEGENERATE_EXTENT_M = 0.01  # a frame whose points all lie within 1 cm counts as one point


@dataclass
class CaptureResult:
    """Per-frame SMPL motion on the regular time grid (T frames at ``fps`` Hz).

    poses (T, 24, 3) axis-angle (global orientation first), trans (T, 3) SMPL translation (m),
    betas (10,), joints (T, 24, 3) global (m), timestamps (T,) s, confidence (T,) in [0, 1],
    flags (T,) bit set of FLAG_*, source_frame (T,) index into the input (-1 where missing).
    """

    poses: np.ndarray
    trans: np.ndarray
    betas: np.ndarray
    joints: np.ndarray
    timestamps: np.ndarray
    fps: float
    confidence: np.ndarray
    flags: np.ndarray
    source_frame: np.ndarray
    n_points: np.ndarray
    stats: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def n_frames(self) -> int:
        return len(self.poses)


MAX_GAP_S = 2.0  # a longer silence starts a new segment: no grid of millions of empty slots


def split_at_gaps(sequence: PointSequence, max_gap_s: float = MAX_GAP_S) -> list[PointSequence]:
    """``sequence`` cut where its timestamps jump by more than ``max_gap_s`` (a sensor restart, a
    clock jump): segments captured one by one. Shorter gaps stay in one segment as missing frames."""
    steps = np.diff(sequence.timestamps)
    cuts = np.flatnonzero(steps > max_gap_s) + 1
    if not len(cuts):
        return [sequence]
    bounds = [0, *cuts.tolist(), len(sequence)]
    segments = []
    for index, (start, end) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
        times = sequence.timestamps[start:end]
        gap = f", after a gap of {times[0] - sequence.timestamps[start - 1]:.3g} s" if start else ""
        note = f"segment {index + 1} of {len(bounds) - 1}: input frames {start}-{end - 1}{gap}"
        segments.append(PointSequence(sequence.frames[start:end], times, sequence.sources[start:end],
                                      nominal_fps(times, sequence.fps), sequence.notes + [note]))  # fmt: skip
    return segments


def time_grid(timestamps: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Grid slot of every input frame and the grid's times; slots that no frame fills are gaps.

    When two frames would land in one slot (jittery clocks), the frames are kept consecutive.
    """
    slots = np.round((timestamps - timestamps[0]) * fps).astype(np.int64)
    if len(slots) > 1 and (np.diff(slots) <= 0).any():
        slots = np.arange(len(timestamps))
    return slots, timestamps[0] + np.arange(slots[-1] + 1) / fps


def preprocess(sequence: PointSequence, slots: np.ndarray, n_slots: int, n_points: int = 256):
    """Network inputs on the grid: points (T, n, 3) float32, loc (T, 3), valid (T,), counts (T,)."""
    points = np.zeros((n_slots, n_points, 3), dtype=np.float32)
    loc = np.zeros((n_slots, 3))
    valid = np.zeros(n_slots, dtype=bool)
    counts = np.zeros(n_slots, dtype=np.int64)
    for frame, slot in zip(sequence.frames, slots, strict=True):
        centred, frame_loc, ok = normalise_frame(frame, n_points)
        points[slot], loc[slot], valid[slot], counts[slot] = centred, frame_loc, ok, len(frame)
    return points, fill_missing_loc(loc, valid), valid, counts


def capture_sequence(model, sequence: PointSequence, stride: int | None = None, batch: int = 16,
                     blend: str = "hann") -> CaptureResult:  # fmt: skip
    """Capture one person's motion from ``sequence`` (the person already cropped)."""
    if model.uses_imu:
        raise ValueError("this model (LIP) needs IMU readings with the points; capture reads point clouds only")
    started = time.perf_counter()
    length = model.config.window
    if stride is not None and stride < 1:
        raise ValueError(f"stride {stride}: the frames between windows must be at least 1")
    stride = stride or default_stride(length)
    fps = sequence.fps
    slots, grid_times = time_grid(sequence.timestamps, fps)
    n_slots = len(grid_times)
    points, loc, valid, counts = preprocess(sequence, slots, n_slots)
    notes = list(sequence.notes)
    if model.segmenter is not None:  # --segment: only the points judged human reach the network
        points, loc, segmented_valid, kept = segment_for_model(model, points, loc, valid)
        distinct = np.minimum(counts, points.shape[1])
        judged = "segmenter and body gate" if getattr(model, "gate", None) is not None else "segmenter"
        notes.append(f"{judged}: {100 * (1 - kept.sum() / max(distinct.sum(), 1)):.1f} % of the sampled points "
                     f"judged not human and dropped; {int((valid & ~segmented_valid).sum())} frame(s) left "
                     "without a human point (posed from their neighbours)")  # fmt: skip
    source_frame = np.full(n_slots, -1, dtype=np.int64)
    source_frame[slots] = np.arange(len(slots))
    flags = np.zeros(n_slots, dtype=np.uint8)
    flags[source_frame < 0] |= FLAG_MISSING
    flags[(source_frame >= 0) & (counts == 0)] |= FLAG_EMPTY
    # one position repeated (a stuck driver, a placeholder frame) is as informative as one point
    informative = counts.copy()
    for frame, slot in zip(sequence.frames, slots, strict=True):
        if len(frame) > 1 and np.ptp(frame, axis=0).max() < DEGENERATE_EXTENT_M:
            informative[slot] = 1
    flags[(informative > 0) & (informative < SPARSE_POINTS)] |= FLAG_SPARSE
    if not valid.any():
        raise ValueError(f"{sequence.sources[0]}...: no frame of the sequence holds a point")
    blended = run_windows(model, points, loc, stride, batch, blend)
    trans, joints = blended_joints(model.body, blended)  # joints only (no vertex skinned: 0.4 ms a frame here)
    poses = matrix_to_axis_angle(torch.as_tensor(blended["rotmat"], dtype=torch.float32)).double().numpy()
    # confidence: observed frames with enough points, lowered where the windows disagree
    observed = np.clip(informative / 64.0, 0.0, 1.0)
    confidence = observed * np.exp(-blended["spread"] / 0.1)
    elapsed = time.perf_counter() - started
    n_missing = int((flags & FLAG_MISSING).astype(bool).sum())
    if n_missing:
        notes.append(f"{n_missing} missing frame(s) in timestamp gaps, filled by the network and flagged")
    if n_slots < length:
        notes.append(f"{n_slots} frames is shorter than the {length}-frame window: padded with the last frame")
    return CaptureResult(
        poses=poses, trans=trans, betas=blended["betas"], joints=joints,
        timestamps=grid_times, fps=fps, confidence=confidence, flags=flags, source_frame=source_frame,
        n_points=counts,
        stats={"frames": n_slots, "input_frames": len(sequence), "missing": n_missing,
               "empty": int(((flags & FLAG_EMPTY) > 0).sum()), "seconds": elapsed,
               "frames_per_second": n_slots / max(elapsed, 1e-9), "windows": len(window_starts(max(n_slots, length),
                                                                                             length, stride))},
        notes=notes,
    )  # fmt: skip
