"""Read a user's point-cloud recording: a folder of per-frame files or one sequence file.

Per-frame formats (one file per frame, in a folder): ``.ply``, ``.pcd`` (ascii, binary or
binary_compressed, through pypcd4), ``.las``/``.laz`` (laspy), KITTI-style ``.bin`` (float32 x,
y, z, intensity), ``.npy`` (N, >=3). Sequence files: ``.npz``/``.h5`` holding either ``points``
(T, N, 3) or ``points`` (M, 3) with ``counts`` (T,) points per frame; optional ``timestamps`` (T,)
seconds. Recordings (ROS bags, MCAP, Velodyne/Ouster PCAP): ``capture/recording.py``.

Timestamps, first found: ``timestamps.txt`` in the folder (lines ``<file name> <seconds>``), the
file names when they are decimal numbers with a fraction (``1690000000.125.pcd``: seconds), else
frame numbers at ``fps``. Timestamps must increase strictly; a gap longer than 1.5 frame periods
is reported as missing frames (see ``capture.pipeline``). Input files are only ever read.

Every problem raises ``CaptureInputError`` naming the file (and frame) and what is wrong.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from livehps.capture.points import (  # noqa: F401  (re-exported: readers' callers import them from here)
    EAGER_BYTES,
    MAX_POINTS,
    CaptureInputError,
    LazyFrames,
    PointSequence,
    check_timestamps,
    checked_points,
    nominal_fps,
)

SEQUENCE_SUFFIXES = (".npz", ".h5", ".hdf5")


def _read_ply(path: Path) -> np.ndarray:
    import trimesh

    try:
        loaded = trimesh.load(path, file_type="ply", process=False)
    except Exception as error:  # trimesh raises many types on malformed files
        raise CaptureInputError(f"{path}: unreadable PLY ({type(error).__name__}: {error})") from error
    vertices = getattr(loaded, "vertices", None)
    if vertices is None:
        raise CaptureInputError(f"{path}: the PLY holds no vertex element")
    return np.asarray(vertices)


def _read_pcd(path: Path) -> np.ndarray:
    """PCD of any encoding (ascii, binary, binary_compressed) through pypcd4 -> (N, 3)."""
    from pypcd4 import PointCloud

    try:
        cloud = PointCloud.from_path(path)
        fields = [name.lower() for name in cloud.fields]
        if not {"x", "y", "z"} <= set(fields):
            raise CaptureInputError(f"{path}: PCD fields {fields} lack x, y, z")
        table = cloud.pc_data
    except CaptureInputError:
        raise
    except Exception as error:  # pypcd4 raises ValueError/struct/zlib/LZF errors on bad files
        raise CaptureInputError(f"{path}: unreadable PCD, truncated or malformed ({type(error).__name__}: "
                                f"{error})") from error  # fmt: skip
    names = dict(zip(fields, table.dtype.names, strict=True))
    return np.stack([np.asarray(table[names[axis]], dtype=np.float64) for axis in "xyz"], 1)


def _read_las(path: Path) -> np.ndarray:
    import laspy

    try:
        las = laspy.read(path)
    except Exception as error:  # laspy raises its own and OS errors on bad files
        raise CaptureInputError(f"{path}: unreadable LAS/LAZ ({type(error).__name__}: {error})") from error
    return np.stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)], 1)


def _read_bin(path: Path) -> np.ndarray:
    raw = np.fromfile(path, dtype="<f4")
    if raw.size % 4:
        raise CaptureInputError(
            f"{path}: {raw.size} float32 values is not a multiple of 4 (x, y, z, intensity); "
            "truncated, or not a KITTI-style .bin?"
        )
    return raw.reshape(-1, 4)


def _read_npy(path: Path) -> np.ndarray:
    try:
        return np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as error:
        raise CaptureInputError(f"{path}: unreadable .npy ({error})") from error


# per-frame file readers by suffix: path -> (N, >=3) array; a reader added here is read everywhere
READERS = {".ply": _read_ply, ".pcd": _read_pcd, ".las": _read_las, ".laz": _read_las, ".bin": _read_bin,
           ".npy": _read_npy}  # fmt: skip


def frame_suffixes() -> tuple[str, ...]:
    """The per-frame file suffixes that ``READERS`` knows (read at call time)."""
    return tuple(READERS)


def read_frame(path: str | Path) -> np.ndarray:
    """One per-frame file -> (N, 3) float64 world points (metres)."""
    path = Path(path)
    reader = READERS.get(path.suffix.lower())
    if reader is None:
        raise CaptureInputError(f"{path}: unknown point-cloud format (known: {', '.join(READERS)})")
    try:
        points = reader(path)
    except OSError as error:
        raise CaptureInputError(f"{path}: cannot read ({error})") from error
    return checked_points(points, str(path))


_SECONDS = re.compile(r"^\d+\.\d+$")
_NUMBER = re.compile(r"(\d+)(?!.*\d)")


def _timestamps_file(folder: Path, names: list[str]) -> np.ndarray | None:
    index = folder / "timestamps.txt"
    if not index.exists():
        return None
    times: dict[str, float] = {}
    for line_no, line in enumerate(index.read_text().splitlines(), 1):
        if not line.strip() or line.startswith("#"):
            continue
        parts = line.split()
        try:
            times[parts[0]] = float(parts[1])
        except (IndexError, ValueError) as error:
            raise CaptureInputError(f"{index}:{line_no}: expected '<file name> <seconds>'") from error
    missing = [n for n in names if n not in times]
    if missing:
        raise CaptureInputError(f"{index}: no timestamp for {missing[0]} ({len(missing)} file(s) missing)")
    return np.array([times[n] for n in names])


def _by_name(files: list[Path]) -> list[Path]:
    """Frame files in name order, by the last number in the name where every name has one."""
    numbers = [_NUMBER.search(f.stem) for f in files]
    if all(numbers):
        return [f for _, f in sorted(zip([int(m.group(1)) for m in numbers], files, strict=True))]
    return sorted(files)


def _order_and_times(folder: Path, files: list[Path], fps: float) -> tuple[list[Path], np.ndarray, str]:
    """Frames in order and their times. With ``timestamps.txt`` the order is the file names' and the
    times must increase along it (a disagreement is an error, not a silent reordering)."""
    stems = [f.stem for f in files]
    if not (folder / "timestamps.txt").exists() and all(_SECONDS.match(s) for s in stems):
        times = np.array([float(s) for s in stems])
        order = np.argsort(times, kind="stable")
        return [files[i] for i in order], times[order], "file names (seconds)"
    files = _by_name(files)
    listed = _timestamps_file(folder, [f.name for f in files])
    if listed is not None:
        return files, listed, "timestamps.txt"
    if all(_NUMBER.search(f.stem) for f in files):
        frame_numbers = np.array([int(_NUMBER.search(f.stem).group(1)) for f in files])
        return files, (frame_numbers - frame_numbers[0]) / fps, f"frame numbers at {fps:g} Hz"
    return files, np.arange(len(files)) / fps, f"file order at {fps:g} Hz"


def read_folder(folder: Path, fps: float = 10.0) -> PointSequence:
    """Every per-frame file of one format in ``folder``, in time order."""
    files = [f for f in folder.iterdir() if f.is_file() and f.suffix.lower() in frame_suffixes()]
    if not files:
        raise CaptureInputError(f"{folder}: no point-cloud frames ({', '.join(frame_suffixes())}) in this folder")
    suffixes = sorted({f.suffix.lower() for f in files})
    if len(suffixes) > 1:
        raise CaptureInputError(f"{folder}: frames in several formats {suffixes}; keep one per folder")
    files, timestamps, origin = _order_and_times(folder, files, fps)
    sources = [str(f) for f in files]
    check_timestamps(timestamps, sources)
    if sum(f.stat().st_size for f in files) <= EAGER_BYTES:
        frames = [read_frame(f) for f in files]
    else:  # full sweeps: every file checked now, read again as capture goes (one in memory at a time)
        for f in files:
            read_frame(f)
        frames = LazyFrames(len(files), lambda: (read_frame(f) for f in files))
    rate = nominal_fps(timestamps, fps)
    return PointSequence(frames, timestamps, sources, rate, [f"timestamps from {origin}"])


def _sequence_arrays(path: Path) -> dict[str, np.ndarray]:
    if path.suffix.lower() == ".npz":
        from livehps.files import ArrayFileError, npz_arrays

        try:
            return npz_arrays(path)
        except ArrayFileError as error:
            raise CaptureInputError(str(error)) from None
    import h5py

    from livehps.files import MAX_NPZ_BYTES

    try:
        with h5py.File(path, "r") as data:
            datasets = {key: data[key] for key in data.keys() if isinstance(data[key], h5py.Dataset)}
            declared = sum(dataset.size * dataset.dtype.itemsize for dataset in datasets.values())
            if declared > MAX_NPZ_BYTES:
                raise CaptureInputError(f"{path}: declares {declared / 2**30:.1f} GiB of arrays "
                                        f"(limit {MAX_NPZ_BYTES / 2**30:.0f} GiB)")  # fmt: skip
            return {key: dataset[()] for key, dataset in datasets.items()}
    except OSError as error:
        raise CaptureInputError(f"{path}: unreadable HDF5 ({error})") from error


def read_sequence_file(path: Path, fps: float = 10.0) -> PointSequence:
    """One ``.npz``/``.h5`` holding a whole sequence (layouts in the module docstring)."""
    arrays = _sequence_arrays(path)
    if "points" not in arrays:
        raise CaptureInputError(f"{path}: no 'points' array (found: {sorted(arrays)})")
    points = np.asarray(arrays["points"])
    if points.ndim == 3:
        blocks = list(points)
    elif points.ndim == 2 and "counts" in arrays:
        counts = np.asarray(arrays["counts"]).astype(np.int64)
        if counts.ndim != 1 or (counts < 0).any() or counts.sum() != len(points):
            raise CaptureInputError(
                f"{path}: 'counts' must be (T,) non-negative and sum to len(points) = {len(points)}, "
                f"sums to {int(counts.sum())}"
            )
        blocks = np.split(points, np.cumsum(counts)[:-1])
    else:
        raise CaptureInputError(
            f"{path}: 'points' must be (T, N, 3), or (M, 3) with 'counts' (T,); got shape {points.shape}"
        )
    if not blocks:
        raise CaptureInputError(f"{path}: the sequence has no frames")
    sources = [f"{path}[frame {k}]" for k in range(len(blocks))]
    frames = [checked_points(block, source) for block, source in zip(blocks, sources, strict=True)]
    if "timestamps" in arrays:
        timestamps = np.asarray(arrays["timestamps"], dtype=np.float64).reshape(-1)
        if len(timestamps) != len(frames):
            raise CaptureInputError(f"{path}: {len(timestamps)} timestamps for {len(frames)} frames")
        origin = "the file's timestamps"
    else:
        timestamps, origin = np.arange(len(frames)) / fps, f"frame order at {fps:g} Hz"
    check_timestamps(timestamps, sources)
    return PointSequence(frames, timestamps, sources, nominal_fps(timestamps, fps), [f"timestamps from {origin}"])


def read_input(path: str | Path, fps: float = 10.0, topic: str | None = None, meta: str | Path | None = None,
               sensor_height: float | None = None) -> PointSequence:  # fmt: skip
    """A folder of frames, one sequence file or a recording -> ``PointSequence``.

    ``topic`` (the PointCloud2 topic of a bag) and ``meta`` (an Ouster PCAP's metadata JSON) apply
    to recordings (``capture/recording.py``); ``sensor_height`` (m) is added to every z."""
    from livehps.capture.recording import is_recording, read_recording

    path = Path(path)
    if not path.exists():
        raise CaptureInputError(f"{path}: no such file or folder")
    if is_recording(path):
        return read_recording(path, topic, meta, sensor_height, fps)
    sequence = _read_files(path, fps)
    if sensor_height is not None:
        lift = np.array([0.0, 0.0, sensor_height])
        if isinstance(sequence.frames, LazyFrames):
            sequence.frames = sequence.frames.mapped(lambda frame: frame + lift)
        else:
            sequence.frames = [frame + lift for frame in sequence.frames]
        sequence.notes.append(f"points lifted by the sensor height {sensor_height:g} m (ground at z = 0)")
    return sequence


def _read_files(path: Path, fps: float) -> PointSequence:
    """A folder of per-frame files or one sequence file."""
    if path.is_dir():
        return read_folder(path, fps)
    if path.suffix.lower() in SEQUENCE_SUFFIXES:
        return read_sequence_file(path, fps)
    if path.suffix.lower() in frame_suffixes():
        raise CaptureInputError(f"{path}: one frame file; give the folder that holds the sequence's frames")
    raise CaptureInputError(
        f"{path}: unknown input (a folder of {frame_suffixes()} frames, a {SEQUENCE_SUFFIXES} file, a ROS bag, "
        ".mcap or .pcap recording)"
    )
