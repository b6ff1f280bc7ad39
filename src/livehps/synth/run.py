"""``livehps synth``: generate NoiseMotion-style splits with worker processes, resumably, in shards.

Splits are by source clip (a clip and its mirror share a split), so no motion is in two splits.
Every sequence is a pure function of (config seed, split, index): shards and resumed runs give
the same arrays as one uninterrupted run.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import re
from importlib import metadata
from pathlib import Path

import numpy as np

from livehps.body import BodyModel
from livehps.config import to_dict
from livehps.motion.catalogue import file_digest, library_clips, motion_files
from livehps.motion.clip import MotionClip
from livehps.scene.config import SynthConfig
from livehps.synth.storage import merge_split, part_path, write_part

# ood: clips unlike any training motion (crawl, roll, ...), held out of every other split and reported apart
SPLITS = ("train", "val", "test", "ood")


def load_synth_config(name_or_path: str, overrides: dict | None = None) -> SynthConfig:
    """A shipped config by name (noisemotion, clean, freemotion-like) or a YAML path."""
    from livehps.config import CONFIG_ROOT, load_config, named_yaml

    path = named_yaml(CONFIG_ROOT / "synth", name_or_path, "synth config")
    return load_config(SynthConfig, path, overrides)


def config_of(out: Path) -> SynthConfig:
    """The config a run in ``out`` was made with (from its manifest)."""
    from livehps.config import from_dict

    manifest = out / "manifest.json"
    if not manifest.exists():
        raise ValueError(f"{out}: no manifest.json (not a synth output folder)")
    config = json.loads(manifest.read_text())["config"]
    config.setdefault("import_version", 4)  # written before the key existed: imported by version 4
    return from_dict(SynthConfig, config, str(manifest))


def motion_library(config: SynthConfig, body: BodyModel) -> list[MotionClip]:
    """Every shipped real clip (and its mirror), ``procedural_clips`` seeded procedural ones,
    ``everyday_clips`` generated ones, and the user's motion files (``clips`` and ``clips_test``)."""
    return library_clips(body, config.procedural_clips, config.split_seed, clips=config.clips + config.clips_test,
                         n_everyday=config.everyday_clips, import_version=config.import_version)  # fmt: skip


def clip_group(name: str, same_split: list[str] | tuple[str, ...] = ()) -> str:
    """A clip's source identity: mirrors and speed variants belong with their original, and clips
    matching one ``same_split`` regex with equal captured groups belong together."""
    base = re.sub(r"(_mirror|_x[0-9.]+)+$", "", name)
    for index, pattern in enumerate(same_split):
        match = re.fullmatch(pattern, base)
        if match:
            return f"same_split{index}:" + "|".join(match.groups())
    return base


def _cut(groups: list[str], ratios: dict[str, float], seed: int, with_test: bool = True) -> dict[str, set[str]]:
    """Shuffle ``groups`` (seeded) and cut them by ``ratios``; val (and test) get at least one."""
    order = np.random.default_rng(seed).permutation(len(groups))
    shuffled = [groups[i] for i in order]
    n_val = max(1, round(ratios.get("val", 0) * len(groups)))
    n_test = max(1, round(ratios.get("test", 0) * len(groups))) if with_test else 0
    return {"test": set(shuffled[:n_test]), "val": set(shuffled[n_test : n_test + n_val]),
            "train": set(shuffled[n_test + n_val :])}  # fmt: skip


def assign_splits(clips: list[MotionClip], ratios: dict[str, float], seed: int, ood: tuple[str, ...] | list[str] = (),
                  config: SynthConfig | None = None) -> dict[str, list[MotionClip]]:  # fmt: skip
    """Clip groups named in ``ood`` form the ood split and the ``config.clips_test`` files the test
    split. The library's groups and the user's (``config.clips``) are each shuffled (seeded) and cut
    by ``ratios``, apart, so that adding user clips leaves the library's split as it was (a model
    trained before on the library never meets one of its training clips in a test). Groups
    matching ``config.train_only_clips`` that fall in val or test train instead; generated
    everyday clips (``everyday_*``) always train."""
    from fnmatch import fnmatch

    same = config.same_split if config else ()
    every = {clip_group(c.name, same) for c in clips}
    ood_groups = every & set(ood)

    def groups_of(specs: list[str]) -> set[str]:
        return {clip_group(name, same) for _, name in motion_files(specs)}

    fixed_test = groups_of(config.clips_test) if config else set()
    user = groups_of(config.clips) - fixed_test - ood_groups if config else set()
    generated = {g for g in every if fnmatch(g, "everyday_*")}  # train only, and apart: the library's cut stays
    library = every - ood_groups - fixed_test - user - generated
    chosen = {"train": generated, "val": set(), "test": set(fixed_test), "ood": ood_groups}
    for pool in (library, user):
        if pool:
            for split, groups in _cut(sorted(pool), ratios, seed, with_test=not fixed_test).items():
                chosen[split] |= groups
    for split in ("val", "test"):
        moved = {g for g in chosen[split] for p in (config.train_only_clips if config else ()) if fnmatch(g, p)}
        chosen[split] -= moved
        chosen["train"] |= moved
    return {split: [c for c in clips if clip_group(c.name, same) in chosen[split]] for split in SPLITS}


def config_splits(config: SynthConfig, body: BodyModel) -> dict[str, list[MotionClip]]:
    """The clips of every split of ``config`` (the library, split by clip group)."""
    return assign_splits(motion_library(config, body), config.split_ratio, config.split_seed, config.ood_clips, config)


_WORKER: dict = {}


def _init_worker(config: SynthConfig, body_path: str | None) -> None:
    import torch

    from livehps.lidar.sensor import load_sensor
    from livehps.scene.objects import shapenet_models

    torch.set_num_threads(1)
    body = BodyModel.from_file(body_path)
    _WORKER.update(config=config, body=body, sensor=load_sensor(config.sensor),
                   splits=config_splits(config, body),
                   shapenet=shapenet_models(config.shapenet_dir) if config.shapenet_dir else None)  # fmt: skip


def _generate(job: tuple[str, int, str]) -> str:
    from livehps.synth.compose import generate_sequence

    split, index, out = job
    config = _WORKER["config"]
    arrays = generate_sequence(config, _WORKER["sensor"], _WORKER["body"], _WORKER["splits"][split],
                               (config.seed, SPLITS.index(split), index), _WORKER["shapenet"])  # fmt: skip
    write_part(part_path(Path(out), split, index), arrays)
    return split


def clip_digest(clip: MotionClip) -> str:
    """SHA-256 (16 hex digits) of a clip's motion: poses, trans and rate as float64."""
    digest = hashlib.sha256(np.ascontiguousarray(clip.poses, np.float64).tobytes())
    digest.update(np.ascontiguousarray(clip.trans, np.float64).tobytes() + np.float64(clip.fps).tobytes())
    return digest.hexdigest()[:16]


def write_manifest(out: Path, config: SynthConfig, body: BodyModel, splits: dict[str, list[MotionClip]]) -> None:
    versions = {}
    for package in ("livehps", "numpy", "torch", "open3d-cpu", "fpsample", "h5py", "trimesh", "pybullet"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    manifest = {"config": to_dict(config), "body_model": {"path": body.data_path, "digest": body.digest},
                "versions": versions, "seed_key": "(config.seed, split index in (train, val, test), sequence index)",
                "clips": {split: sorted({c.name for c in clips}) for split, clips in splits.items()},
                "clip_digests": {c.name: clip_digest(c) for clips in splits.values() for c in clips},
                "clip_files": [{"file": str(path.resolve()), "name": name, "sha256": file_digest(path)}
                               for path, name in motion_files(config.clips + config.clips_test)]}  # fmt: skip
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
    splits = config_splits(config, body)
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
