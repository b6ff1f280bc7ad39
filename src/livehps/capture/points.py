"""What every capture reader produces and checks: ``PointSequence``, ``CaptureInputError`` and
the checks on points and timestamps (one layer below the readers of ``io`` and ``recording``)."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

MAX_POINTS = 2_000_000  # per frame; a cropped person has hundreds, a full OS1-128 sweep 262,144
# inputs with more point data than this are read (decoded) again frame by frame as capture goes
EAGER_BYTES = int(float(os.environ.get("LIVEHPS_EAGER_MB", "256")) * (1 << 20))
MAX_COORDINATE_M = 100_000.0  # a LiDAR sees < 1 km: beyond this the units are wrong (or it is an overflow)


class CaptureInputError(ValueError):
    """A user's input cannot be read as a point-cloud sequence; the message says where and why."""


class LazyFrames(Sequence):
    """Frames read when they are used, so a long recording of full sweeps is never all in memory:
    iterating re-reads them from the source (``iterate()`` yields every frame in order),
    ``transform`` is applied to each on the way. A slice is another ``LazyFrames``; indexing one
    frame reads up to it (the readers iterate; capture does too)."""

    def __init__(self, count: int, iterate: Callable[[], Iterator[np.ndarray]], start: int = 0,
                 stop: int | None = None, transform: Callable[[np.ndarray], np.ndarray] | None = None):  # fmt: skip
        self.count, self.iterate, self.transform = count, iterate, transform
        self.start, self.stop = start, count if stop is None else stop

    def __len__(self) -> int:
        return max(0, self.stop - self.start)

    def __iter__(self) -> Iterator[np.ndarray]:
        for index, frame in enumerate(self.iterate()):
            if index >= self.stop:
                return
            if index >= self.start:
                yield self.transform(frame) if self.transform else frame

    def __getitem__(self, key):
        if isinstance(key, slice):
            start, stop, step = key.indices(len(self))
            if step != 1:
                raise ValueError("LazyFrames slices take every frame")
            return LazyFrames(self.count, self.iterate, self.start + start, self.start + stop, self.transform)
        index = key + len(self) if key < 0 else key
        if not 0 <= index < len(self):
            raise IndexError(key)
        return next(iter(self[index : index + 1]))

    def mapped(self, transform: Callable[[np.ndarray], np.ndarray]) -> LazyFrames:
        """The same frames with ``transform`` applied after this one's."""
        inner = self.transform
        combined = transform if inner is None else (lambda frame: transform(inner(frame)))  # noqa: E731
        return LazyFrames(self.count, self.iterate, self.start, self.stop, combined)


@dataclass
class PointSequence:
    """Frames of world points (metres) with their times (seconds) and where each came from."""

    frames: Sequence[np.ndarray]  # T arrays (N_t, 3) float64: a list, or LazyFrames read on use
    timestamps: np.ndarray  # (T,) seconds, strictly increasing
    sources: list[str]  # T labels for messages: a file name, or "<file>[frame k]"
    fps: float  # nominal frame rate, Hz
    notes: list[str] = field(default_factory=list)  # what was done that the user should know

    def __len__(self) -> int:
        return len(self.frames)


def checked_points(points: np.ndarray, source: str, columns: int | None = None) -> np.ndarray:
    """(N, >=3) array -> (N, 3) float64 after the shape, size and finiteness checks."""
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] < 3 or (columns is not None and points.shape[1] != columns):
        want = f"{columns} columns" if columns else "(N, 3+) x, y, z columns"
        raise CaptureInputError(f"{source}: expected {want}, got an array of shape {points.shape}")
    if not np.issubdtype(points.dtype, np.number):
        raise CaptureInputError(f"{source}: point values are {points.dtype}, not numbers")
    if len(points) > MAX_POINTS:
        raise CaptureInputError(
            f"{source}: {len(points):,} points in one frame (more than {MAX_POINTS:,}); "
            "is this a whole map rather than one frame?"
        )
    xyz = points[:, :3].astype(np.float64, copy=False)
    if np.isfinite(xyz).all():  # the flat check first: ~20x faster than a per-row one on full sweeps
        if len(xyz) and np.abs(xyz).max() > MAX_COORDINATE_M:
            row = int(np.flatnonzero(np.abs(xyz).max(1) > MAX_COORDINATE_M)[0])
            raise CaptureInputError(f"{source}: point {row} lies {np.abs(xyz[row]).max():.3g} m out; coordinates "
                                    f"must be metres within {MAX_COORDINATE_M:,.0f} m of the origin")  # fmt: skip
        return xyz
    bad = ~np.isfinite(xyz).all(1)
    if bad.any():
        raise CaptureInputError(
            f"{source}: {int(bad.sum())} point(s) with NaN/Inf coordinates (first at row {int(np.flatnonzero(bad)[0])})"
        )
    return xyz


def check_timestamps(timestamps: np.ndarray, sources: list[str]) -> None:
    """Raise on non-finite or non-increasing timestamps, naming the frame."""
    if not np.isfinite(timestamps).all():
        bad = int(np.flatnonzero(~np.isfinite(timestamps))[0])
        raise CaptureInputError(f"{sources[bad]}: timestamp is not finite")
    steps = np.diff(timestamps)
    if (steps <= 0).any():
        bad = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise CaptureInputError(
            f"{sources[bad]}: timestamp {timestamps[bad]:.6f} s does not come after {timestamps[bad - 1]:.6f} s "
            f"({sources[bad - 1]}); timestamps must increase"
        )


def nominal_fps(timestamps: np.ndarray, fallback: float) -> float:
    """The median frame rate of ``timestamps`` (Hz); ``fallback`` for fewer than 2 frames."""
    return round(float(1.0 / np.median(np.diff(timestamps))), 6) if len(timestamps) > 1 else fallback
