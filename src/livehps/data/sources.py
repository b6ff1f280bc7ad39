"""Real datasets and motion collections as training/evaluation sources (REFERENCE section 4).

Every source becomes sequences of (world points per frame, SMPL poses/trans/betas, fps); they are
preprocessed exactly as our synthesis (FPS 256, Loc, GT joints on the body model in use) and
cached as one split file, so training, evaluation and capture read every source the same way.
A spec is ``SOURCE:PATH[?key=value&...]``; a bare ``*.h5`` path is one of our synthesis splits.

Sources (layouts and choices in docs/data_sources.md):
- ``freemotion``: the test pickle; each LiDAR view is a sequence (views 2/3: GT global
  orientation pre-multiplied by ``rot1``/``rot2``); ``freemotion-obj``: ``?select=LIST`` subset;
- ``sloper4d``: ``*_labels.pkl``, the second person, 20 Hz; ``?crop=1``: the toolkit's crop rule;
- ``noisemotion``: per-view ``.npy`` + SURREAL clips (``?surreal=DIR``), point frame i = SURREAL
  frames 3i..3i+2 (GT 3i+1), 10 Hz;
- ``surreal`` / ``amass``: motion only, ray-cast by our simulator (``?config=clean``).

Pickles are read with the restricted unpickler (numpy arrays and builtins only).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import parse_qsl

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from livehps.body import BodyModel
from livehps.body.io import restricted_pickle_load
from livehps.preprocess import fill_missing_loc, normalise_frame, sample_indices

SOURCES = ("freemotion", "freemotion-obj", "sloper4d", "noisemotion", "surreal", "amass")


class DatasetFormatError(ValueError):
    """A dataset file does not follow its documented layout; the message names file and key."""


@dataclass
class SourceSequence:
    """One sequence: frames (T arrays (N_t, 3), world metres), poses (T, 24, 3) axis-angle,
    trans (T, 3) SMPL translation, betas (10,), fps Hz, name."""

    name: str
    frames: list[np.ndarray]
    poses: np.ndarray
    trans: np.ndarray
    betas: np.ndarray
    fps: float


def read_pickle(path: Path) -> object:
    try:
        return restricted_pickle_load(path.read_bytes(), smpl_types=False)
    except OSError as error:
        raise DatasetFormatError(f"{path}: cannot read ({error})") from error
    except Exception as error:  # UnpicklingError, EOFError, ... from a malformed or hostile file
        raise DatasetFormatError(f"{path}: not a readable dataset pickle ({type(error).__name__}: {error})") from error


def _key(record: dict, key: str, where: str, shape: tuple | None = None) -> np.ndarray:
    if not isinstance(record, dict) or key not in record:
        found = sorted(record) if isinstance(record, dict) else type(record).__name__
        raise DatasetFormatError(f"{where}: missing key {key!r} (found {found})")
    value = np.asarray(record[key])
    if shape is not None and (
        value.ndim != len(shape) or any(s not in (None, v) for s, v in zip(shape, value.shape, strict=True))
    ):
        raise DatasetFormatError(f"{where}: key {key!r} has shape {value.shape}, expected {shape}")
    if np.issubdtype(value.dtype, np.number) and not np.isfinite(value).all():
        raise DatasetFormatError(f"{where}: key {key!r} holds NaN/Inf")
    return value


def _values(record: dict, key: str, where: str, count: int, at_least: bool = False) -> np.ndarray:
    """``record[key]`` flattened to float64, with exactly ``count`` values (``at_least``: or more)."""
    value = _key(record, key, where)
    try:
        value = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise DatasetFormatError(f"{where}: {key!r} is not numeric") from None
    if len(value) < count or (len(value) > count and not at_least):
        wanted = f"{count} or more" if at_least else str(count)
        raise DatasetFormatError(f"{where}: {key!r} has {len(value)} values, expected {wanted}")
    return value


def pelvis_to_trans(pelvis: np.ndarray, betas: np.ndarray, body: BodyModel) -> np.ndarray:
    """(T, 3) pelvis positions -> SMPL trans for ``betas`` (the pelvis rest position subtracted)."""
    with torch.no_grad():
        rest = body.rest_joints(torch.as_tensor(betas, dtype=torch.float32)[None])[0, 0].double().numpy()
    return pelvis - rest


def freemotion(path: Path, body: BodyModel, select: set[str] | None = None) -> list[SourceSequence]:
    frames = read_pickle(path)
    if not isinstance(frames, list) or not frames:
        raise DatasetFormatError(f"{path}: expected a list of per-frame dicts, got {type(frames).__name__}")
    by_motion: dict[str, list[tuple[int, dict]]] = {}
    for index, frame in enumerate(frames):
        motion = str(_key(frame, "motion_id", f"{path}[{index}]"))
        if select is None or motion in select:
            by_motion.setdefault(motion, []).append((index, frame))
    if select is not None and not by_motion:
        raise DatasetFormatError(f"{path}: none of the {len(select)} selected motion ids is in the file")
    sequences = []
    for motion, items in by_motion.items():
        first = items[0][1]
        views = [k for k in (1, 2, 3) if f"pc_{k}" in first] or [0]
        for view in views:
            points, poses, pelvis = [], [], []
            for index, frame in items:
                where = f"{path}[{index}] (motion {motion})"
                pc_key, t_key = ("pc", "T") if view == 0 else (f"pc_{view}", f"T_{view}")
                points.append(_key(frame, pc_key, where, (None, 3)).astype(np.float64))
                pose = _values(frame, "gt", where, 72).reshape(24, 3)
                if view in (2, 3):  # this view's scan is rotated: so is the body's global orientation
                    rotation = _key(frame, f"rot{view - 1}", where, (3, 3))
                    pose[0] = (Rotation.from_matrix(rotation) * Rotation.from_rotvec(pose[0])).as_rotvec()
                poses.append(pose)
                pelvis.append(_values(frame, t_key, where, 3))
            betas = _values(first, "shape", f"{path}[{items[0][0]}]", 10, at_least=True)[:10]
            sequences.append(SourceSequence(f"{motion}/view{max(view, 1)}", points, np.stack(poses),
                                            pelvis_to_trans(np.stack(pelvis), betas, body), betas, 10.0))  # fmt: skip
    return sequences


def sloper4d_crop(points: np.ndarray, min_points: int = 50, min_height: float = 0.6) -> np.ndarray:
    """The Sloper4D toolkit's human crop: the largest DBSCAN cluster (eps 0.3 m) above a 0.05 m
    ground band; empty when it has <= 50 points or is under 0.6 m tall."""
    import open3d as o3d

    if len(points) <= min_points:
        return np.zeros((0, 3))
    above = points[points[:, 2] > points[:, 2].min() + 0.05]
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(above))
    labels = np.asarray(cloud.cluster_dbscan(eps=0.3, min_points=5))
    if labels.max(initial=-1) < 0:
        return np.zeros((0, 3))
    cluster = above[labels == np.bincount(labels[labels >= 0]).argmax()]
    if len(cluster) <= min_points or np.ptp(cluster[:, 2]) < min_height:
        return np.zeros((0, 3))
    return cluster


def sloper4d(path: Path, body: BodyModel, crop: bool = False) -> list[SourceSequence]:
    labels = read_pickle(path)
    where = str(path)
    fps = float(_key(labels, "framerate", where))
    person = labels.get("second_person") if isinstance(labels, dict) else None
    if not isinstance(person, dict):
        raise DatasetFormatError(f"{path}: missing key 'second_person' (a dict)")
    _key(labels.get("first_person", {}), "lidar_traj", f"{where}['first_person']", (None, None))
    poses = _key(person, "opt_pose", f"{where}['second_person']", (None, 72)).astype(np.float64)
    trans = _key(person, "opt_trans", f"{where}['second_person']", (poses.shape[0], 3)).astype(np.float64)
    betas = _values(person, "beta", f"{where}['second_person']", 10, at_least=True)[:10]
    clouds = person.get("point_clouds")
    if not isinstance(clouds, list | tuple) or len(clouds) != len(poses):
        count = len(clouds) if isinstance(clouds, list | tuple) else "no"
        raise DatasetFormatError(f"{where}['second_person']: 'point_clouds' has {count} frames, opt_pose {len(poses)}")
    frames = []
    for index, cloud in enumerate(clouds):
        cloud = np.asarray(cloud, dtype=np.float64).reshape(-1, 3) if len(cloud) else np.zeros((0, 3))
        if not np.isfinite(cloud).all():
            raise DatasetFormatError(f"{where}['second_person']['point_clouds'][{index}]: NaN/Inf points")
        frames.append(sloper4d_crop(cloud) if crop else cloud)
    return [SourceSequence(path.stem.replace("_labels", ""), frames, poses.reshape(-1, 24, 3), trans, betas, fps)]


def noisemotion(folder: Path, body: BodyModel, surreal_dir: Path | None = None) -> list[SourceSequence]:
    from livehps.motion.amass import import_surreal

    surreal_dir = surreal_dir or folder / "surreal"
    files = sorted(folder.glob("*.npy"))
    if not files:
        raise DatasetFormatError(f"{folder}: no per-view .npy files")
    sequences = []
    for path in files:
        record = _load_object_npy(path)
        points = record.get("points") if isinstance(record, dict) else None
        if points is None:
            raise DatasetFormatError(f"{path}: missing key 'points'")
        frames = [np.asarray(p, dtype=np.float64) for p in points]
        odd = [k for k, frame in enumerate(frames) if frame.size % 3]
        if odd:
            raise DatasetFormatError(f"{path}: 'points'[{odd[0]}] has {frames[odd[0]].size} values, not x, y, z")
        frames = [frame.reshape(-1, 3) for frame in frames]
        trans = _key(record, "trans", str(path), (len(frames), 3)).astype(np.float64)
        target = str(_key(record, "target_name", str(path)))
        mat = surreal_dir / (target if target.endswith(".mat") else f"{target}.mat")
        if not mat.exists():
            raise DatasetFormatError(f"{path}: target_name {target!r}: no SURREAL file {mat}")
        clip = import_surreal(mat)
        middle = 3 * np.arange(len(frames)) + 1
        if middle[-1] >= clip.n_frames:
            raise DatasetFormatError(f"{path}: {len(frames)} frames need {middle[-1] + 1} SURREAL frames, "
                                     f"{mat.name} has {clip.n_frames}")  # fmt: skip
        sequences.append(SourceSequence(path.stem, frames, clip.poses[middle], trans, clip.betas, 10.0))
    return sequences


def _load_object_npy(path: Path) -> object:
    """A ``.npy`` holding a pickled object (a dict), through the restricted unpickler."""
    with open(path, "rb") as handle:
        try:
            version = np.lib.format.read_magic(handle)
            read_header = (
                np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            )
            header = read_header(handle, max_header_size=100_000)  # (shape, fortran, dtype)
        except ValueError as error:
            raise DatasetFormatError(f"{path}: not a .npy file ({error})") from error
        if header[2] != np.dtype(object):
            raise DatasetFormatError(f"{path}: expected a pickled dict in the .npy, found dtype {header[2]}")
        value = restricted_pickle_load(handle.read(), smpl_types=False)
    return value.item() if isinstance(value, np.ndarray) and value.shape == () else value


def motion_sequences(kind: str, folder: Path, body: BodyModel, config: str = "clean") -> list[dict]:
    """AMASS / SURREAL clips ray-cast by our simulator: ready records (one sequence per clip)."""
    from livehps.lidar.sensor import load_sensor
    from livehps.motion.amass import import_surreal
    from livehps.motion.clip import load_clip
    from livehps.motion.ops import resample
    from livehps.synth.compose import generate_sequence
    from livehps.synth.run import load_synth_config

    synth = load_synth_config(config)
    pattern, reader = ("*.mat", import_surreal) if kind == "surreal" else ("*.npz", load_clip)
    files = sorted(folder.glob(pattern))
    if not files:
        raise DatasetFormatError(f"{folder}: no {pattern} files")
    records = []
    for index, path in enumerate(files):
        clip = resample(reader(path), 10.0)
        synth.frames_per_sequence = clip.n_frames
        records.append(generate_sequence(synth, load_sensor(synth.sensor), body, [clip], (synth.seed, 9, index)))
    return records


def record_of(sequence: SourceSequence, body: BodyModel, n_points: int = 256) -> dict[str, np.ndarray]:
    """Preprocess one source sequence into our split record (the keys ``generate_sequence`` writes)."""
    n_frames = len(sequence.frames)
    points, loc, valid = np.zeros((n_frames, n_points, 3)), np.zeros((n_frames, 3)), np.zeros(n_frames, bool)
    for k, frame in enumerate(sequence.frames):
        points[k], loc[k], valid[k] = normalise_frame(frame, n_points)
    with torch.no_grad():
        out = body(torch.as_tensor(sequence.poses, dtype=torch.float32),
                   torch.as_tensor(sequence.betas, dtype=torch.float32)[None].expand(n_frames, -1),
                   torch.as_tensor(sequence.trans, dtype=torch.float32))  # fmt: skip
    joints = out.joints.numpy()
    counts = np.array([len(f) for f in sequence.frames])
    # no labels in real data: the guidance network's "human points" are the frame's own points
    human = np.stack([f[sample_indices(f, n_points)] if len(f) else np.zeros((n_points, 3)) for f in sequence.frames])
    offsets = np.concatenate([[0], np.cumsum(counts)])
    raw = np.concatenate(sequence.frames).reshape(-1, 3) if counts.sum() else np.zeros((0, 3))
    return {
        "points": points.astype(np.float32), "loc": fill_missing_loc(loc, valid).astype(np.float32), "valid": valid,
        "human_points": human.astype(np.float32), "poses": sequence.poses.astype(np.float32),
        "trans": sequence.trans.astype(np.float32),
        "betas": np.repeat(sequence.betas[None].astype(np.float32), n_frames, 0), "joints": joints.astype(np.float32),
        "n_points": counts.astype(np.int32), "n_human": counts.astype(np.int32),
        "noise_ratio": np.zeros(n_frames, np.float32),
        "distance": np.linalg.norm(joints[:, 0, :2], axis=1).astype(np.float32),
        "sensor_pose": np.repeat(np.eye(4, dtype=np.float32)[None], n_frames, 0),
        "raw_points": raw.astype(np.float32), "raw_labels": np.ones(len(raw), np.int8),
        "raw_instances": np.zeros(len(raw), np.int32), "raw_offsets": offsets.astype(np.int64),
        "fps": np.float32(sequence.fps), "clip": np.array(sequence.name), "seed_key": np.zeros(3, np.int64),
        "mean_distance": np.float32(np.linalg.norm(joints[:, 0, :2], axis=1).mean()),
    }  # fmt: skip


def parse_spec(spec: str) -> tuple[str, Path, dict[str, str]]:
    """``SOURCE:PATH[?k=v&...]`` -> (source, path, options); a bare path is ``synth``."""
    head, _, query = spec.partition("?")
    source, sep, path = head.partition(":")
    if not sep or source not in SOURCES:
        return "synth", Path(head), dict(parse_qsl(query))
    return source, Path(path), dict(parse_qsl(query))


def load_source(spec: str, body: BodyModel) -> list[dict[str, np.ndarray]]:
    """Records (split-file sequences) of one ``SOURCE:PATH`` spec; every problem a
    ``DatasetFormatError`` that names the file."""
    try:
        return _load_source(spec, body)
    except DatasetFormatError:
        raise
    except (ValueError, TypeError, KeyError, IndexError, AttributeError) as error:  # a layout no check foresaw
        raise DatasetFormatError(f"{spec}: unexpected layout ({type(error).__name__}: {error})") from None


def _load_source(spec: str, body: BodyModel) -> list[dict[str, np.ndarray]]:
    source, path, options = parse_spec(spec)
    if not path.exists():
        raise DatasetFormatError(f"{path}: no such file or folder (from {spec!r})")
    if source in ("surreal", "amass"):
        return motion_sequences(source, path, body, options.get("config", "clean"))
    if source in ("freemotion", "freemotion-obj"):
        select = None
        if source == "freemotion-obj" or "select" in options:
            if "select" not in options:
                raise DatasetFormatError(f"{spec}: freemotion-obj needs ?select=LIST (motion ids, one per line)")
            select = {line.strip() for line in Path(options["select"]).read_text().splitlines() if line.strip()}
        sequences = freemotion(path, body, select)
    elif source == "sloper4d":
        sequences = sloper4d(path, body, crop=options.get("crop", "0") not in ("0", "false", ""))
    elif source == "noisemotion":
        sequences = noisemotion(path, body, Path(options["surreal"]) if "surreal" in options else None)
    else:
        raise DatasetFormatError(f"{spec}: a synthesis split is used as it is, not loaded as a source")
    return [record_of(s, body) for s in sequences]


def resolve_data(specs: list[str], cache: Path, body: BodyModel) -> list[str]:
    """Split files for ``specs``: synthesis splits as they are, every other source converted once
    into ``cache/<source>-<hash>.h5`` (the hash covers the spec and the body model)."""
    from livehps.synth.storage import merge_split, part_path, write_part

    paths = []
    for spec in specs:
        source, path, _ = parse_spec(spec)
        if source == "synth":
            paths.append(str(path))
            continue
        key = hashlib.sha256(f"{spec}|{path.resolve()}|{body.digest}".encode()).hexdigest()[:12]
        name = f"{source}-{key}"
        target = cache / f"{name}.h5"
        if not target.exists():
            records = load_source(spec, body)
            for index, record in enumerate(records):
                write_part(part_path(cache, name, index), record)
            merge_split(cache, name, list(range(len(records))))
        paths.append(str(target))
    return paths


def check(spec: str, body: BodyModel) -> dict:
    """Load and validate a user's copy of a source; a summary of what it holds."""
    records = load_source(spec, body)
    counts = np.concatenate([r["n_points"] for r in records])
    return {"spec": spec, "sequences": len(records), "frames": int(sum(len(r["points"]) for r in records)),
            "fps": sorted({float(r["fps"]) for r in records}), "empty_frames": int((counts == 0).sum()),
            "points_per_frame_median": float(np.median(counts)),
            "shortest_sequence": int(min(len(r["points"]) for r in records))}  # fmt: skip
