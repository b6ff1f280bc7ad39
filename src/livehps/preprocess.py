"""The paper's per-frame preprocessing (Sec. 3.1) and its targets.

- farthest point sampling to N = 256 (fpsample's bucket variant, start index 0: deterministic);
  frames with fewer points are tiled (indices repeated in order: 0..n-1, 0..), frames with no
  point give zeros and ``valid = False``;
- subtract the sampled points' mean and keep it as ``Loc(t)``;
- trajectory ``Traj(t) = Loc(t) - Loc(1)``; translation offset ``T_hat = Loc - T``;
  velocities ``K(n, t) = J(n, t+1) - J(n, t)`` and ``K_ts(t) = T(t+1) - T(t)``.
"""

from __future__ import annotations

import numpy as np


def sample_indices(points: np.ndarray, n: int = 256) -> np.ndarray:
    """(n,) indices into (N, 3) ``points`` covering them (FPS), tiled when N < n; empty when N = 0."""
    count = len(points)
    if count == 0:
        return np.zeros(0, dtype=np.int64)
    if count <= n:
        return np.resize(np.arange(count), n)
    import fpsample

    height = int(np.clip(np.log2(count) - 3, 1, 7))
    return fpsample.bucket_fps_kdline_sampling(np.ascontiguousarray(points, dtype=np.float32), n, h=height,
                                               start_idx=0).astype(np.int64)  # fmt: skip


def normalise_frame(points: np.ndarray, n: int = 256) -> tuple[np.ndarray, np.ndarray, bool]:
    """(N, 3) world points -> (n, 3) centred sampled points, Loc (3,), valid (N > 0)."""
    indices = sample_indices(points, n)
    if len(indices) == 0:
        return np.zeros((n, 3)), np.zeros(3), False
    sampled = points[indices]
    loc = sampled.mean(0)
    return sampled - loc, loc, True


def fill_missing_loc(loc: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(T, 3) Loc with frames that saw no point (``valid`` False) linearly interpolated from the
    nearest observed frames (held at the ends); unchanged when no frame is observed.

    An empty frame's Loc is otherwise 0, which would throw its trajectory point far off.
    """
    valid = np.asarray(valid, dtype=bool)
    if valid.all() or not valid.any():
        return loc
    frames = np.arange(len(loc))
    filled = np.array(loc, dtype=np.float64, copy=True)
    for axis in range(loc.shape[1]):
        filled[:, axis] = np.interp(frames, frames[valid], filled[valid, axis])
    return filled.astype(np.asarray(loc).dtype)


def trajectory(loc, time_axis: int = 0):
    """Loc -> Traj(t) = Loc(t) - Loc(first frame) along ``time_axis`` (numpy or torch)."""
    first = loc.narrow(time_axis, 0, 1) if hasattr(loc, "narrow") else np.take(loc, [0], axis=time_axis)
    return loc - first


def translation_offset(loc, translation):
    """T_hat = Loc - T (Eq. 1): what the network predicts instead of the translation."""
    return loc - translation


def velocities(values):
    """(T, ...) -> (T - 1, ...) forward differences v(t) = x(t+1) - x(t) (per frame, not per second)."""
    return values[1:] - values[:-1]
