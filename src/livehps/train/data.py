"""Training windows from synthesis splits: tensors for the network and its targets."""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset

from livehps.body.skeleton import MIRROR
from livehps.data.imu import simulate_imus
from livehps.models.segmenter import segment_sequence
from livehps.preprocess import fill_missing_loc
from livehps.rotations import axis_angle_to_matrix, matrix_to_rot6d
from livehps.synth.storage import SynthSplit

KEYS = ("points", "loc", "human_points", "n_human", "valid", "poses", "betas", "joints", "trans")


class WindowDataset(Dataset):
    """Every ``window``-frame stretch (``stride`` apart) of every sequence of one or more splits,
    except stretches where no frame holds a point (the person hidden throughout); with ``mirror``
    (beyond the paper: ``TrainConfig.mirror_augment``) every window a second time, mirrored
    (``mirror_window``): items ``len // 2`` and on are the mirrored copies of the first half.

    Items: points (L, 256, 3), loc (L, 3), human_points (L, 256, 3) centred on human_loc (L, 3),
    joints (L, 24, 3) global, translation (L, 3) = the GT pelvis, rot6d (L, 24, 6), poses (L, 24, 3),
    betas (10,) (the window's first frame), smpl_trans (L, 3), valid (L,), has_human (L,), fps ().
    """

    def __init__(self, paths: list[str], window: int = 32, stride: int | None = None, with_imu: bool = True,
                 segmenter=None, mirror: bool = False):  # fmt: skip
        self.splits = [SynthSplit(path) for path in paths]
        self.window, self.with_imu = window, with_imu
        # decoded once: a window is then a slice of memory, not nine HDF5 reads (~3x faster batches)
        self.arrays = [{key: split.h5[key][:] for key in KEYS} for split in self.splits]
        if segmenter is not None:  # the network's inputs as capture gives them with --segment
            for split, arrays in zip(self.splits, self.arrays, strict=True):
                segment_split(segmenter, arrays, split.seq_offsets)
        self.index = []
        for k, split in enumerate(self.splits):
            valid = self.arrays[k]["valid"]
            for sequence, start in split.windows(window, stride or window):
                first = int(split.seq_offsets[sequence]) + start
                if valid[first : first + window].any():  # a window without one point teaches nothing
                    self.index.append((k, sequence, start))
        if not self.index:
            raise ValueError(f"{paths}: no window of {window} frames holds a point (sequences too short, or empty)")
        self.mirror = mirror

    def __len__(self) -> int:
        return len(self.index) * (2 if self.mirror else 1)

    def __getitem__(self, item: int) -> dict[str, torch.Tensor]:
        mirrored, item = divmod(item, len(self.index))
        split, sequence, start = self.index[item]
        first = int(self.splits[split].seq_offsets[sequence]) + start
        raw = {key: values[first : first + self.window] for key, values in self.arrays[split].items()}
        if mirrored:
            raw = mirror_window(raw)
        raw["fps"] = float(self.splits[split].seq_fps[sequence])
        imu_seed = (split * 100_003 + sequence) * 10_007 + start if self.with_imu else None
        return window_tensors(raw, imu_seed=imu_seed)


def mirror_window(raw: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """A window's stored arrays (world frame: the sensor at x = y = 0) mirrored across the plane
    x = 0, as if the scene had been captured mirrored: points, Loc and the human hits reflected;
    joints reflected with left and right swapped; each local rotation R -> M R M (axis-angle
    (x, -y, -z), left and right swapped, as ``motion/ops.mirror``); the SMPL translation moved so
    that the pelvis lands on the reflected one (the body is left-right symmetric: the mirrored
    pose puts its joints on the reflected joints to ~0.1 mm, a test). Betas are kept."""
    sign = np.array([-1.0, 1.0, 1.0])
    out = dict(raw)
    for key in ("points", "human_points", "loc"):
        out[key] = raw[key] * sign.astype(raw[key].dtype)
    out["joints"] = raw["joints"][:, list(MIRROR)] * sign.astype(raw["joints"].dtype)
    out["poses"] = raw["poses"][:, list(MIRROR)] * np.array([1.0, -1.0, -1.0], dtype=raw["poses"].dtype)
    pelvis = raw["joints"][:, 0]
    out["trans"] = raw["trans"] + (pelvis * sign - pelvis).astype(raw["trans"].dtype)
    return out


def segment_split(segmenter, arrays: dict[str, np.ndarray], seq_offsets: np.ndarray) -> None:
    """Replace ``points``, ``loc`` and ``valid`` of a decoded split, sequence by sequence, with the
    points that ``segmenter`` judges human (``models/segmenter.segment_sequence``)."""
    for first, end in zip(seq_offsets[:-1], seq_offsets[1:], strict=True):
        frames = slice(int(first), int(end))
        loc = fill_missing_loc(arrays["loc"][frames], arrays["valid"][frames])
        points, loc, valid, _ = segment_sequence(segmenter, arrays["points"][frames], loc, arrays["valid"][frames])
        arrays["points"][frames], arrays["loc"][frames], arrays["valid"][frames] = points, loc, valid


def window_tensors(raw: dict, imu_seed: int | None = 0) -> dict[str, torch.Tensor]:
    """Stored arrays of one window -> the tensors the losses use (and simulated IMU readings for
    LIP, their noise seeded by ``imu_seed``; None: no IMU readings)."""
    loc = fill_missing_loc(raw["loc"], raw["valid"])
    human = raw["human_points"].astype(np.float32)
    has_human = raw["n_human"] > 0
    human_loc = np.where(has_human[:, None], human.mean(1), loc)
    human_centred = np.where(has_human[:, None, None], human - human_loc[:, None], 0.0)
    poses = torch.as_tensor(raw["poses"], dtype=torch.float32)
    tensors = {
        "points": torch.as_tensor(raw["points"], dtype=torch.float32),
        "loc": torch.as_tensor(loc, dtype=torch.float32),
        "human_points": torch.as_tensor(human_centred, dtype=torch.float32),
        "human_loc": torch.as_tensor(human_loc, dtype=torch.float32),
        "joints": torch.as_tensor(raw["joints"], dtype=torch.float32),
        "translation": torch.as_tensor(raw["joints"][:, 0], dtype=torch.float32),
        "poses": poses,
        "rot6d": matrix_to_rot6d(axis_angle_to_matrix(poses)),
        "betas": torch.as_tensor(raw["betas"][0], dtype=torch.float32),
        "smpl_trans": torch.as_tensor(raw["trans"], dtype=torch.float32),
        "valid": torch.as_tensor(raw["valid"]),
        "has_human": torch.as_tensor(has_human),
        "fps": torch.tensor(float(raw["fps"])),
    }
    if imu_seed is not None:
        tensors["imu"] = torch.as_tensor(simulate_imus(raw["poses"], raw["joints"], float(raw["fps"]), imu_seed))
    return tensors
