"""Reading users' array files with bounded memory: ``.npz`` archives whose members declare more
than a limit are refused before a byte is decompressed (a 5 MB archive of zeros can declare
gigabytes), object arrays (pickles) are refused, and the error names the file and the member."""

from __future__ import annotations

import zipfile
import zlib
from pathlib import Path

import numpy as np

MAX_NPZ_BYTES = 2 << 30  # 2 GiB of arrays, decompressed


class ArrayFileError(ValueError):
    """An ``.npz``/``.npy`` that is unreadable, holds pickled objects, or declares too much data."""


def npz_arrays(path: str | Path, max_bytes: int = MAX_NPZ_BYTES) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` (``np.load`` with ``allow_pickle=False``), after checking the
    sizes its members declare against ``max_bytes``."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            total = 0
            for info in archive.infolist():
                with archive.open(info) as member:
                    version = np.lib.format.read_magic(member)
                    read = (
                        np.lib.format.read_array_header_1_0
                        if version == (1, 0)
                        else np.lib.format.read_array_header_2_0
                    )
                    shape, _, dtype = read(member, max_header_size=10_000)
                if dtype.hasobject:
                    raise ArrayFileError(f"{path}: member {info.filename!r} holds Python objects (refused: not arrays)")
                total += int(np.prod(shape, dtype=object)) * dtype.itemsize
                if total > max_bytes:
                    raise ArrayFileError(f"{path}: member {info.filename!r} takes the archive past "
                                         f"{max_bytes / 2**30:.0f} GiB of arrays (a decompression bomb?)")  # fmt: skip
        with np.load(path, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}
    except ArrayFileError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError, zlib.error) as error:  # zip/numpy errors
        raise ArrayFileError(f"{path}: unreadable .npz ({type(error).__name__}: {error})") from None
