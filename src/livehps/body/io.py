"""Reading SMPL-format body model files (``.npz`` and official ``.pkl``) safely.

Official SMPL ``.pkl`` files are Python-2 pickles holding ``chumpy`` arrays and a scipy-sparse
joint regressor. They are read with a restricted unpickler: chumpy arrays become numpy arrays,
scipy-sparse matrices are allowed, and every other class is refused, so a hostile file cannot
run code.
"""

from __future__ import annotations

import hashlib
import io
import os
import pickle
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from livehps.body.skeleton import N_JOINTS, PARENTS

ENV_VAR = "LIVEHPS_BODY_MODEL"
DEFAULT_MODEL_PATH = Path(__file__).parent / "data" / "open_body_smpl.npz"
REQUIRED_KEYS = ("v_template", "shapedirs", "J_regressor", "weights", "kintree_table", "f")


class BodyModelFileError(ValueError):
    """A body model file is unreadable, lacks a key, or has a mis-shaped array."""


@dataclass(frozen=True)
class BodyModelData:
    """Arrays of an SMPL-format body model (float64 / int64 numpy), shapes checked.

    v_template (V, 3) m; shapedirs (V, 3, S); posedirs (V, 3, 9 * (J - 1)) or None;
    J_regressor (J, V) dense; weights (V, J); parents (J,); faces (F, 3).
    """

    v_template: np.ndarray
    shapedirs: np.ndarray
    posedirs: np.ndarray | None
    J_regressor: np.ndarray
    weights: np.ndarray
    parents: np.ndarray
    faces: np.ndarray
    path: str = ""
    meta: dict[str, str] = field(default_factory=dict)

    @property
    def n_vertices(self) -> int:
        return self.v_template.shape[0]

    @property
    def n_betas(self) -> int:
        return self.shapedirs.shape[2]

    @property
    def n_joints(self) -> int:
        return self.J_regressor.shape[0]

    def digest(self) -> str:
        """SHA-256 over the arrays: identifies the body model a checkpoint was made with."""
        h = hashlib.sha256()
        for array in (self.v_template, self.shapedirs, self.J_regressor, self.weights, self.faces):
            h.update(np.ascontiguousarray(array, dtype=np.float64 if array.dtype.kind == "f" else np.int64).tobytes())
        return h.hexdigest()[:16]


class _ChumpyArray:
    """Stand-in for ``chumpy.ch.Ch``: keeps the pickled state, exposes its value ``x``."""

    def __init__(self, *args, **kwargs):
        self.state: dict = {}

    def __setstate__(self, state):
        self.state = state if isinstance(state, dict) else {"x": state}


_ALLOWED = {
    ("copyreg", "_reconstructor"),
    ("_codecs", "encode"),  # bytes in protocol-2 pickles written by Python 3
    ("builtins", "object"),
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
}
_SPARSE = {"csc_matrix", "csr_matrix", "coo_matrix"}


class _RestrictedUnpickler(pickle.Unpickler):
    smpl_types = True  # chumpy and scipy-sparse (SMPL files); off: numpy arrays and builtins only

    def find_class(self, module: str, name: str):
        if not self.smpl_types and (module, name) in _ALLOWED:
            return super().find_class(module, name)
        if not self.smpl_types:
            raise pickle.UnpicklingError(f"refusing to unpickle {module}.{name}: only numpy arrays and builtins")
        if module.startswith("chumpy"):
            return _ChumpyArray
        if (module, name) in _ALLOWED:
            return super().find_class(module, name)
        if module.startswith("scipy.sparse") and name in _SPARSE:
            import scipy.sparse

            return getattr(scipy.sparse, name)
        raise pickle.UnpicklingError(f"refusing to unpickle {module}.{name}: not an SMPL array type")


def restricted_pickle_load(raw: bytes, smpl_types: bool = True) -> object:
    """Unpickle ``raw`` allowing only numpy, scipy-sparse and chumpy (as numpy) objects;
    ``smpl_types=False``: numpy arrays and builtins only (dataset pickles)."""
    unpickler = _RestrictedUnpickler(io.BytesIO(raw), encoding="latin1")
    unpickler.smpl_types = smpl_types
    return unpickler.load()


def _to_numpy(value: object) -> np.ndarray:
    if isinstance(value, _ChumpyArray):
        value = value.state.get("x", value.state.get("a"))
    if hasattr(value, "toarray"):  # scipy sparse
        value = value.toarray()
    return np.asarray(value)


def _read_raw(path: Path) -> dict[str, object]:
    try:
        if path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as archive:
                return {key: archive[key] for key in archive.files}
        if path.suffix == ".pkl":
            loaded = restricted_pickle_load(path.read_bytes())
            if not isinstance(loaded, dict):
                raise BodyModelFileError(f"{path}: expected a dict of arrays, found {type(loaded).__name__}")
            return loaded
    except BodyModelFileError:
        raise
    except (OSError, ValueError, pickle.UnpicklingError, EOFError) as error:
        raise BodyModelFileError(f"{path}: cannot read body model file ({error})") from error
    raise BodyModelFileError(f"{path}: unsupported body model format {path.suffix!r} (use .npz or .pkl)")


def _check_shape(path: Path, key: str, array: np.ndarray, expected: tuple[int | None, ...]) -> None:
    ok = array.ndim == len(expected) and all(e is None or e == s for e, s in zip(expected, array.shape, strict=False))
    if not ok:
        want = "(" + ", ".join("*" if e is None else str(e) for e in expected) + ")"
        raise BodyModelFileError(f"{path}: key {key!r} has shape {array.shape}, expected {want}")


def load_body_model_data(path: str | os.PathLike | None = None) -> BodyModelData:
    """Load an SMPL-format file; ``None`` -> ``$LIVEHPS_BODY_MODEL`` or the embedded open model.

    Raises BodyModelFileError naming the file and the offending key.
    """
    path = Path(path or os.environ.get(ENV_VAR) or DEFAULT_MODEL_PATH)
    if not path.exists():
        raise BodyModelFileError(f"{path}: body model file not found")
    raw = _read_raw(path)
    missing = [key for key in REQUIRED_KEYS if key not in raw]
    if missing:
        raise BodyModelFileError(f"{path}: missing key(s) {missing}; an SMPL-format file needs {list(REQUIRED_KEYS)}")
    arrays = {key: _to_numpy(raw[key]) for key in REQUIRED_KEYS}
    v_template = arrays["v_template"].astype(np.float64)
    _check_shape(path, "v_template", v_template, (None, 3))
    n_vertices = v_template.shape[0]
    shapedirs = arrays["shapedirs"].astype(np.float64)
    _check_shape(path, "shapedirs", shapedirs, (n_vertices, 3, None))
    regressor = arrays["J_regressor"].astype(np.float64)
    _check_shape(path, "J_regressor", regressor, (None, n_vertices))
    n_joints = regressor.shape[0]
    weights = arrays["weights"].astype(np.float64)
    _check_shape(path, "weights", weights, (n_vertices, n_joints))
    kintree = arrays["kintree_table"].astype(np.int64)
    _check_shape(path, "kintree_table", kintree, (2, n_joints))
    faces = arrays["f"].astype(np.int64)
    _check_shape(path, "f", faces, (None, 3))
    if faces.size and (faces.min() < 0 or faces.max() >= n_vertices):
        raise BodyModelFileError(f"{path}: key 'f' indexes vertices outside [0, {n_vertices})")
    parents = kintree[0].copy()
    parents[0] = -1
    if n_joints == N_JOINTS and tuple(parents) != PARENTS:
        raise BodyModelFileError(f"{path}: key 'kintree_table' is not SMPL's 24-joint tree")
    posedirs = None
    if "posedirs" in raw:
        posedirs = _to_numpy(raw["posedirs"]).astype(np.float64)
        _check_shape(path, "posedirs", posedirs, (n_vertices, 3, 9 * (n_joints - 1)))
    for key, array in (("v_template", v_template), ("shapedirs", shapedirs), ("weights", weights)):
        if not np.isfinite(array).all():
            raise BodyModelFileError(f"{path}: key {key!r} holds non-finite values")
    meta = {}
    for key in ("source", "licence", "builder"):
        if key in raw:
            meta[key] = str(_to_numpy(raw[key]))
    meta.setdefault("source", "SMPL-format file" if path.suffix == ".pkl" else "unknown")
    meta.setdefault("licence", "see the file's own licence")
    return BodyModelData(v_template, shapedirs, posedirs, regressor, weights, parents, faces, str(path), meta)
