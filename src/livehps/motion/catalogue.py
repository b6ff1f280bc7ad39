"""The motion catalogue: every shipped real clip plus a seeded procedural set, with an index, and
the user's own motion files (BVH, AMASS ``.npz``, our clips, DeepMimic ``.txt``, SURREAL ``.mat``)."""

from __future__ import annotations

import functools
import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from livehps.body import BodyModel
from livehps.motion import deepmimic, procedural
from livehps.motion.clip import MotionClip, MotionFileError, load_clip, save_clip
from livehps.motion.ops import layer, mirror, resample, vary_arms
from livehps.motion.retarget import LATEST_IMPORT

MOTION_SUFFIXES = (".bvh", ".npz", ".txt", ".mat")
# in the cache key (``import_version``): 2, BVH grounded on foot contacts; 3, feet calibrated; 4, near-straight
# knees and elbows may hyperextend instead of twisting half a turn; 5 (``retarget.IMPORT_OPTIONS``), folded limbs,
# ankle twist from the source, feet calibrated flat on the floor; 6, limb twists resolved by the joint limits
# (joint positions kept); 7, what they leave outside clamped into the limits. Earlier versions than 4 are not kept.


def clip_cache() -> Path:
    """Where imported user clips are kept, keyed by file digest, body model and rate (retargeting a
    BVH costs seconds): ``$LIVEHPS_CACHE/clips``, by default ``~/.cache/livehps/clips``."""
    return Path(os.environ.get("LIVEHPS_CACHE", Path.home() / ".cache" / "livehps")) / "clips"


def import_motion(
    path: str | os.PathLike, body: BodyModel, mapping: str = "auto", fps: float | None = None,
    import_version: int = LATEST_IMPORT, report: dict | None = None,
) -> MotionClip:  # fmt: skip
    """One motion file as a clip on ``body``, by suffix: ``.bvh`` (retargeted; ``mapping``,
    ``import_version`` and ``report`` as in ``import_bvh``; ``fps``: decimated to about that rate
    first), DeepMimic ``.txt``, SURREAL ``.mat``, AMASS or our ``.npz``."""
    from livehps.motion.amass import import_surreal
    from livehps.motion.bvh import import_bvh

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        return import_bvh(path, body, mapping, fps=fps, import_version=import_version, report=report)
    if suffix == ".txt":
        return deepmimic.import_deepmimic(path, body)
    if suffix == ".mat":
        return import_surreal(path)
    if suffix == ".npz":
        return load_clip(path)
    raise MotionFileError(f"{path}: not a motion file (known: {', '.join(MOTION_SUFFIXES)})")


def motion_files(specs: list[str]) -> list[tuple[Path, str]]:
    """(file, clip name) of every motion file that ``specs`` name: files as given (named by their
    stem), folders searched recursively, sorted (named ``<folder>_<stem>``, e.g. ``cmu_02_01``)."""
    files: list[tuple[Path, str]] = []
    for spec in specs:
        path = Path(spec).expanduser()
        if path.is_dir():
            found = sorted(p for p in path.rglob("*") if p.suffix.lower() in MOTION_SUFFIXES and p.is_file())
            if not found:
                raise MotionFileError(f"{path}: no motion files in this folder ({', '.join(MOTION_SUFFIXES)})")
            files += [(p, f"{path.resolve().name}_{p.stem}") for p in found]
        elif path.is_file():
            files.append((path, path.stem))
        else:
            raise MotionFileError(f"{path}: no such motion file or folder (a --clips source)")
    return files


def file_digest(path: Path) -> str:
    """SHA-256 of a file's bytes, computed once per process for a file as it is (path, size, mtime)."""
    stat = path.stat()
    return _digest(str(path.resolve()), stat.st_size, stat.st_mtime_ns)


@functools.lru_cache(maxsize=4096)
def _digest(path: str, size: int, mtime_ns: int) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def cached_clip(path: Path, make: Callable[[], MotionClip]) -> MotionClip:
    """The clip stored at ``path``, or ``make()``'s, written there first (atomically: parallel
    synthesis workers may make the same clip)."""
    if path.exists():
        return load_clip(path)
    clip = make()
    temporary = path.with_suffix(f".{os.getpid()}.npz")
    save_clip(clip, temporary)
    temporary.replace(path)
    return clip


def user_clips(specs: list[str], body: BodyModel, fps: float = 20.0, with_mirrors: bool = True,
               cache: Path | None = None, import_version: int = LATEST_IMPORT) -> list[MotionClip]:  # fmt: skip
    """Every motion file that ``specs`` name (``motion_files``), imported onto ``body`` (BVH
    decimated to about ``fps`` before retargeting, by ``import_version``), with its mirror. Imports
    are cached by file digest, body, rate and import version in ``cache`` (default ``clip_cache()``).
    Two files with one name are refused (their splits would be one clip group)."""
    cache = cache or clip_cache()
    files = motion_files(specs)
    names = [name for _, name in files]
    for name in names:
        if names.count(name) > 1:
            twins = [str(path) for path, other in files if other == name]
            raise MotionFileError(f"two motion files make the clip name {name!r}: {twins}; rename one")
    clips: list[MotionClip] = []
    for path, name in files:
        key = hashlib.sha256(f"{file_digest(path)}|{body.digest}|{fps}|{import_version}".encode()).hexdigest()[:20]
        make = functools.partial(import_motion, path, body, fps=fps, import_version=import_version)
        clip = cached_clip(cache / f"{key}.npz", make)
        clip.name = name
        clips += [clip, mirror(clip, body)] if with_mirrors else [clip]
    return clips


def everyday_clips(count: int, body: BodyModel, seed: int = 0, version: int | None = None) -> list[MotionClip]:
    """``count`` generated everyday-activity clips (``motion/everyday.py``, ~30 s each at 10 Hz;
    seeds ``seed * 100_000 + index``) of generator ``version`` (default ``everyday.LATEST``),
    cached under ``clip_cache() / "everyday"`` (a clip takes ~1 s to make) by body, version and seed."""
    from livehps.motion.everyday import LATEST, everyday_clip

    version = LATEST if version is None else version
    folder = clip_cache() / "everyday"
    seeds = [seed * 100_000 + index for index in range(count)]
    return [cached_clip(folder / f"{body.digest}-v{version}-{s}.npz",
                        lambda s=s: everyday_clip(s, body, version=version)) for s in seeds]  # fmt: skip


GENERATED_SOURCES = ("procedural", "blend", "layered", "arms")  # not captured: ``real_clips`` leaves them out


def real_clips(clips: list[MotionClip]) -> list[MotionClip]:
    """The captured clips of ``clips``: DeepMimic, BVH, AMASS (no ``GENERATED_SOURCES``)."""
    return [clip for clip in clips if clip.source not in GENERATED_SOURCES]


def layered_clips(parents: list[MotionClip], count: int, body: BodyModel, group_of: Callable[[str], str],
                  seed: int = 0, speed: tuple[float, float] = (0.8, 1.25)) -> list[MotionClip]:  # fmt: skip
    """``count`` clips, each one parent's pelvis, legs and path under another's upper body
    (``ops.layer``: the upper clip retimed by a factor drawn from ``speed``, from a random time,
    up to 10 s), the pair drawn (seeded) from ``parents`` of different groups (``group_of(name)``:
    synthesis' ``clip_group``, a clip and its mirror are one). Issue 16's augmentation of the
    captured clips: limb combinations that no capture holds."""
    groups = [group_of(clip.name) for clip in parents]
    if len(set(groups)) < 2:
        raise ValueError(f"layering needs clips of two groups at least; got {sorted(set(groups))}")
    rng = np.random.default_rng(seed)
    out: list[MotionClip] = []
    while len(out) < count:
        lower, upper = (int(i) for i in rng.choice(len(parents), 2, replace=False))
        if groups[lower] == groups[upper]:
            continue
        factor = float(rng.uniform(*speed))
        offset = float(rng.uniform(0.0, parents[upper].duration))
        out.append(layer(parents[lower], parents[upper], body, factor, offset))
    return out


def arm_variants(parents: list[MotionClip], count: int, body: BodyModel, seed: int = 0) -> list[MotionClip]:
    """``count`` clips, each a parent drawn (seeded) from ``parents`` with another carriage of the
    arms (``ops.vary_arms``, a seed of its own). Issue 16's augmentation: the arms of real
    everyday motion are where the library's coverage falls shortest."""
    if count and not parents:
        raise ValueError("arm variants need at least one parent clip")
    rng = np.random.default_rng(seed)
    picks = rng.integers(len(parents), size=count) if count else []
    return [vary_arms(parents[int(pick)], body, seed * 100_003 + index) for index, pick in enumerate(picks)]


def library_clips(
    body: BodyModel, n_procedural: int = 12, seed: int = 0, with_mirrors: bool = True, clips: list[str] = (),
    n_everyday: int = 0, import_version: int = LATEST_IMPORT, everyday_version: int | None = None,
) -> list[MotionClip]:  # fmt: skip
    """Every shipped real clip (and its mirror) plus ``n_procedural`` seeded procedural clips
    (walk, run and random joint motion in turn), at their native rates, ``n_everyday`` generated
    everyday-activity clips (``everyday_clips``, of ``everyday_version``), plus the motion files
    and folders ``clips`` names (``user_clips``, by ``import_version``)."""
    library: list[MotionClip] = []
    if not deepmimic.pybullet_available():  # a source that silently vanished would change every split
        raise RuntimeError("the DeepMimic clips come from the pybullet package, which is not installed "
                           "(pip install pybullet==3.2.7; a runtime dependency of livehps)")  # fmt: skip
    for path in deepmimic.clip_paths():
        clip = deepmimic.import_deepmimic(path, body)
        library += [clip, mirror(clip, body)] if with_mirrors else [clip]
    for index in range(n_procedural):
        clip_seed = seed * 1000 + index
        if index % 3 == 0:
            library.append(procedural.locomotion(clip_seed, body, gait="walk"))
        elif index % 3 == 1:
            library.append(procedural.locomotion(clip_seed, body, gait="run"))
        else:
            library.append(procedural.random_joint_motion(clip_seed, body))
    library += everyday_clips(n_everyday, body, seed, everyday_version)
    return library + user_clips(list(clips), body, with_mirrors=with_mirrors, import_version=import_version)


def build_catalogue(out: Path, body: BodyModel, fps: float = 10.0, n_procedural: int = 24, seed: int = 0,
                    with_mirrors: bool = True, clips: list[str] = (), n_everyday: int = 0,
                    everyday_version: int | None = None) -> dict:  # fmt: skip
    """Write clips (resampled to ``fps``) and ``index.json`` under ``out``; returns the totals."""
    clips = library_clips(body, n_procedural, seed, with_mirrors, clips, n_everyday, everyday_version=everyday_version)
    out.mkdir(parents=True, exist_ok=True)
    entries = []
    for clip in clips:
        clip = resample(clip, fps)
        path = save_clip(clip, out / f"{clip.name}.npz")
        entries.append(dict(file=path.name, name=clip.name, source=clip.source, licence=clip.licence,
                            frames=clip.n_frames, seconds=round(clip.duration, 3), fps=clip.fps))  # fmt: skip
    totals: dict = {
        "clips": len(entries),
        "minutes": round(sum(e["seconds"] for e in entries) / 60, 2),
        "frames": sum(e["frames"] for e in entries),
        "by_source": {},
    }
    for entry in entries:
        source = totals["by_source"].setdefault(entry["source"], {"clips": 0, "minutes": 0.0, "frames": 0})
        source["frames"] += entry["frames"]
        source["clips"] += 1
        source["minutes"] = round(source["minutes"] + entry["seconds"] / 60, 3)
    (out / "index.json").write_text(json.dumps({"fps": fps, "totals": totals, "clips": entries}, indent=1))
    return totals
