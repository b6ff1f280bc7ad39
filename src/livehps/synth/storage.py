"""Synthetic data on disk.

While generating, each sequence is one ``parts/<split>/<index>.npz`` written atomically (temp file
+ rename), so a killed run loses nothing and resumes by skipping finished parts. ``merge`` joins
the parts of a split into one chunked HDF5 file, ``<split>.h5``:

- per frame (F = all frames of all sequences): ``points (F, 256, 3)`` centred FPS samples, ``loc
  (F, 3)``, ``valid (F,)``, ``human_points (F, 256, 3)`` noise-free human hits resampled like the
  input (the guidance network's input), ``poses (F, 24, 3)``, ``trans (F, 3)``, ``betas (F, 10)``,
  ``joints (F, 24, 3)``, ``n_points``, ``n_human``, ``noise_ratio``, ``distance``, ``sensor_pose (F, 4, 4)``;
- ragged raw crops: ``raw_points (P, 3)``, ``raw_labels (P,)``, ``raw_instances (P,)``,
  ``raw_offsets (F + 1,)``;
- per sequence: ``seq_offsets (S + 1,)`` into the frames, ``seq_clip``, ``seq_fps``, ``seq_index``.
"""

from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np

FRAME_KEYS = ("points", "loc", "valid", "human_points", "poses", "trans", "betas", "joints", "n_points", "n_human",
              "noise_ratio", "distance", "sensor_pose")  # fmt: skip
RAW_KEYS = ("raw_points", "raw_labels", "raw_instances")


def part_path(out: Path, split: str, index: int) -> Path:
    return out / "parts" / split / f"{index:06d}.npz"


def write_part(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Atomic: a reader (or a resumed run) sees the whole part or none of it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


def merge_split(out: Path, split: str, indices: list[int]) -> Path:
    """Join the parts of ``split`` (in index order) into ``<split>.h5``; returns its path."""
    target = out / f"{split}.h5"
    tmp = out / f".{split}.tmp.h5"
    parts = [np.load(part_path(out, split, i)) for i in indices]
    try:
        with h5py.File(tmp, "w") as h5:
            for key in FRAME_KEYS:
                data = np.concatenate([p[key] for p in parts]) if parts else np.zeros((0,))
                chunks = (min(32, len(data)),) + data.shape[1:] if len(data) else None
                h5.create_dataset(key, data=data, chunks=chunks)
            for key in RAW_KEYS:
                data = np.concatenate([p[key] for p in parts]) if parts else np.zeros((0,))
                h5.create_dataset(key, data=data, chunks=True if len(data) else None, compression="lzf")
            counts = [len(p["n_points"]) for p in parts]
            raw_counts = np.concatenate([p["n_points"] for p in parts]) if parts else np.zeros(0, dtype=np.int64)
            h5.create_dataset("raw_offsets", data=np.concatenate([[0], np.cumsum(raw_counts)]).astype(np.int64))
            h5.create_dataset("seq_offsets", data=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64))
            h5.create_dataset("seq_clip", data=np.array([str(p["clip"]) for p in parts], dtype=h5py.string_dtype()))
            h5.create_dataset("seq_fps", data=np.array([float(p["fps"]) for p in parts], dtype=np.float32))
            h5.create_dataset("seq_index", data=np.array(indices, dtype=np.int64))
    finally:
        for part in parts:
            part.close()
    os.replace(tmp, target)
    return target


class SynthSplit:
    """Windowed reads from ``<split>.h5``; opens lazily so it can be shared with worker processes."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        if not self.path.exists():
            raise FileNotFoundError(f"{self.path}: no such split file")
        with h5py.File(self.path, "r") as h5:
            self.seq_offsets = h5["seq_offsets"][:]
            self.seq_clip = [c.decode() if isinstance(c, bytes) else str(c) for c in h5["seq_clip"][:]]
            self.seq_fps = h5["seq_fps"][:]
        self._h5: h5py.File | None = None

    @property
    def h5(self) -> h5py.File:
        if self._h5 is None:
            self._h5 = h5py.File(self.path, "r")
        return self._h5

    @property
    def n_sequences(self) -> int:
        return len(self.seq_offsets) - 1

    def sequence_length(self, sequence: int) -> int:
        return int(self.seq_offsets[sequence + 1] - self.seq_offsets[sequence])

    def windows(self, length: int, stride: int | None = None) -> list[tuple[int, int]]:
        """(sequence, start) of every window of ``length`` frames inside one sequence."""
        stride = stride or length
        return [(s, start) for s in range(self.n_sequences)
                for start in range(0, self.sequence_length(s) - length + 1, stride)]  # fmt: skip

    def window(
        self, sequence: int, start: int, length: int, keys: tuple[str, ...] = FRAME_KEYS
    ) -> dict[str, np.ndarray]:
        """Per-frame arrays of frames [start, start + length) of one sequence."""
        if start < 0 or start + length > self.sequence_length(sequence):
            raise IndexError(f"{self.path}: window {start}+{length} outside sequence {sequence} "
                             f"({self.sequence_length(sequence)} frames)")  # fmt: skip
        first = int(self.seq_offsets[sequence]) + start
        out = {key: self.h5[key][first : first + length] for key in keys}
        out["fps"] = float(self.seq_fps[sequence])
        return out

    def raw_frame(self, sequence: int, frame: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Raw cropped points (N, 3), labels (N,), instances (N,) of one frame."""
        index = int(self.seq_offsets[sequence]) + frame
        low, high = self.h5["raw_offsets"][index : index + 2]
        return (self.h5["raw_points"][low:high], self.h5["raw_labels"][low:high], self.h5["raw_instances"][low:high])

    def close(self) -> None:
        if self._h5 is not None:
            self._h5.close()
            self._h5 = None
