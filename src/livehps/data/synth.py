"""``livehps synth``: generate NoiseMotion-style splits with worker processes, resumably, in shards.

Splits are by source clip (a clip and its mirror share a split), so no motion is in two splits.
Every sequence is a pure function of (config seed, split, index): shards and resumed runs give
the same arrays as one uninterrupted run.
"""

from __future__ import annotations

import json
import multiprocessing
import re
from importlib import metadata
from pathlib import Path

import numpy as np

from livehps.body import BodyModel
from livehps.config import to_dict
from livehps.data.storage import merge_split, part_path, write_part
from livehps.motion.catalogue import library_clips
from livehps.motion.clip import MotionClip
from livehps.scene.config import SynthConfig

# ood: clips unlike any training motion (crawl, roll, ...), held out of every other split and reported apart
SPLITS = ("train", "val", "test", "ood")
CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs" / "synth"


def load_synth_config(name_or_path: str, overrides: dict | None = None) -> SynthConfig:
    """A shipped config by name (noisemotion, clean, freemotion-like) or a YAML path."""
    from livehps.config import load_config

    path = Path(name_or_path)
    if not path.suffix:
        path = CONFIG_DIR / f"{name_or_path}.yaml"
    if not path.exists():
        shipped = sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))
        raise ValueError(f"{name_or_path}: no such synth config (shipped: {shipped}, or a YAML path)")
    return load_config(SynthConfig, path, overrides)


def config_of(out: Path) -> SynthConfig:
    """The config a run in ``out`` was made with (from its manifest)."""
    from livehps.config import from_dict

    manifest = out / "manifest.json"
    if not manifest.exists():
        raise ValueError(f"{out}: no manifest.json (not a synth output folder)")
    return from_dict(SynthConfig, json.loads(manifest.read_text())["config"], str(manifest))


def motion_library(config: SynthConfig, body: BodyModel) -> list[MotionClip]:
    """Every shipped real clip (and its mirror) plus ``procedural_clips`` seeded procedural ones."""
    return library_clips(body, config.procedural_clips, config.split_seed)


def clip_group(name: str) -> str:
    """A clip's source identity: mirrors and speed variants belong with their original."""
    return re.sub(r"(_mirror|_x[0-9.]+)+$", "", name)


def assign_splits(clips: list[MotionClip], ratios: dict[str, float], seed: int,
                  ood: tuple[str, ...] | list[str] = ()) -> dict[str, list[MotionClip]]:  # fmt: skip
    """Clip groups named in ``ood`` form the ood split; the others are shuffled (seeded) and cut by
    ``ratios``; val and test get at least one group each."""
    ood_groups = {clip_group(c.name) for c in clips} & set(ood)
    groups = sorted({clip_group(c.name) for c in clips} - ood_groups)
    order = np.random.default_rng(seed).permutation(len(groups))
    shuffled = [groups[i] for i in order]
    n_val = max(1, round(ratios.get("val", 0) * len(groups)))
    n_test = max(1, round(ratios.get("test", 0) * len(groups)))
    chosen = {"test": set(shuffled[:n_test]), "val": set(shuffled[n_test : n_test + n_val]),
              "train": set(shuffled[n_test + n_val :]), "ood": ood_groups}  # fmt: skip
    return {split: [c for c in clips if clip_group(c.name) in chosen[split]] for split in SPLITS}


_WORKER: dict = {}


def _init_worker(config: SynthConfig, body_path: str | None) -> None:
    import torch

    from livehps.lidar.sensor import load_sensor
    from livehps.scene.objects import shapenet_models

    torch.set_num_threads(1)
    body = BodyModel.from_file(body_path)
    _WORKER.update(config=config, body=body, sensor=load_sensor(config.sensor),
                   splits=assign_splits(motion_library(config, body), config.split_ratio, config.split_seed,
                                        config.ood_clips),
                   shapenet=shapenet_models(config.shapenet_dir) if config.shapenet_dir else None)  # fmt: skip


def _generate(job: tuple[str, int, str]) -> str:
    from livehps.scene.compose import generate_sequence

    split, index, out = job
    config = _WORKER["config"]
    arrays = generate_sequence(config, _WORKER["sensor"], _WORKER["body"], _WORKER["splits"][split],
                               (config.seed, SPLITS.index(split), index), _WORKER["shapenet"])  # fmt: skip
    write_part(part_path(Path(out), split, index), arrays)
    return split


def write_manifest(out: Path, config: SynthConfig, body: BodyModel, splits: dict[str, list[MotionClip]]) -> None:
    versions = {}
    for package in ("livehps", "numpy", "torch", "open3d-cpu", "fpsample", "h5py", "trimesh", "pybullet"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    manifest = {"config": to_dict(config), "body_model": {"path": body.data_path, "digest": body.digest},
                "versions": versions, "seed_key": "(config.seed, split index in (train, val, test), sequence index)",
                "clips": {split: sorted({c.name for c in clips}) for split, clips in splits.items()}}  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))


def jobs_for(config: SynthConfig, shard: tuple[int, int] = (0, 1)) -> list[tuple[str, int]]:
    """(split, index) of every sequence in this shard (round-robin over the global job list)."""
    every = [(split, i) for split in SPLITS for i in range(config.sequences.get(split, 0))]
    return [job for k, job in enumerate(every) if k % shard[1] == shard[0]]


def run(config: SynthConfig, out: Path, workers: int = 1, shard: tuple[int, int] = (0, 1),
        body_path: str | None = None, progress: bool = True) -> dict[str, int]:  # fmt: skip
    """Generate the missing parts of this shard, then merge every split whose parts are all there."""
    from tqdm import tqdm

    body = BodyModel.from_file(body_path)
    splits = assign_splits(motion_library(config, body), config.split_ratio, config.split_seed, config.ood_clips)
    for split in SPLITS:
        if config.sequences.get(split, 0) and not splits[split]:
            raise ValueError(f"split {split!r} has no clips: add clips (procedural_clips) or lower its ratio")
    write_manifest(out, config, body, splits)
    todo = [(s, i, str(out)) for s, i in jobs_for(config, shard) if not part_path(out, s, i).exists()]
    bar = tqdm(total=len(todo), desc=f"synth {config.name}", unit="seq", disable=not progress)
    if workers <= 1:
        _init_worker(config, body_path)
        for job in todo:
            _generate(job)
            bar.update()
    else:
        context = multiprocessing.get_context("spawn")
        with context.Pool(workers, initializer=_init_worker, initargs=(config, body_path)) as pool:
            for _ in pool.imap_unordered(_generate, todo):
                bar.update()
    bar.close()
    return merge(out, config)


def merge(out: Path, config: SynthConfig) -> dict[str, int]:
    """Merge each split whose parts are complete; returns frames per merged split."""
    merged = {}
    for split in SPLITS:
        indices = list(range(config.sequences.get(split, 0)))
        if indices and all(part_path(out, split, i).exists() for i in indices):
            merge_split(out, split, indices)
            merged[split] = len(indices) * config.frames_per_sequence
    return merged
