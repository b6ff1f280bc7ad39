"""Reading SMPL-format body model files (``.npz`` and official ``.pkl``) safely.

Official SMPL ``.pkl`` files are Python-2 pickles holding ``chumpy`` arrays and a scipy-sparse
joint regressor. They are read with a restricted unpickler: chumpy arrays become numpy arrays,
scipy-sparse matrices are made dense, and every other class is refused, so a hostile file cannot
run code; every array is rebuilt from sizes checked against its data, so it cannot allocate more
than it holds (``MAX_ARRAY_BYTES``) or index outside its shape.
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


MAX_ARRAY_BYTES = 1 << 29  # 512 MiB per array: the largest SMPL-X arrays are ~100 MB
MAX_DENSE_ELEMENTS = 1 << 26  # a sparse matrix made dense (SMPL's J_regressor: 24 x 6890)


class _ArrayState:
    """Stand-in for a pickled ``numpy.ndarray``: keeps the declared shape, dtype and raw data; the
    array is built (``_build``) only after the sizes have been checked against the data."""

    def __init__(self, *args, **kwargs):
        self.state: tuple = ()

    def __setstate__(self, state):
        self.state = tuple(state)


def _reconstruct(*args) -> _ArrayState:  # numpy's ``_reconstruct(ndarray, (0,), b"b")``
    return _ArrayState()


def _bytes(*args) -> bytes:
    """``bytes()`` / ``bytes(str, encoding)`` as protocol-2 pickles use them; never ``bytes(n)``."""
    if not args:
        return b""
    if len(args) == 2 and isinstance(args[0], str) and isinstance(args[1], str):
        return args[0].encode(args[1])
    raise pickle.UnpicklingError("refusing bytes() with other arguments than (text, encoding)")


def _scalar(dtype, data=None):
    """``numpy.core.multiarray.scalar`` for plain numeric dtypes only."""
    if not isinstance(dtype, np.dtype) or dtype.kind not in "biufc" or not isinstance(data, bytes):
        raise pickle.UnpicklingError(f"refusing a numpy scalar of dtype {dtype!r}")
    if len(data) != dtype.itemsize:
        raise pickle.UnpicklingError(f"numpy scalar of {dtype} with {len(data)} data bytes")
    return np.frombuffer(data, dtype)[0]


class _SparseState:
    """Stand-in for a pickled scipy-sparse matrix: its state, made dense after validation."""

    kind = ""

    def __init__(self, *args, **kwargs):
        self.state: dict = {}

    def __setstate__(self, state):
        self.state = state if isinstance(state, dict) else {}


_SPARSE = {name: type(f"_{name}", (_SparseState,), {"kind": name[:3]}) for name in ("csc_matrix", "csr_matrix",
                                                                                     "coo_matrix")}  # fmt: skip
_NUMPY = {"_reconstruct": _reconstruct, "ndarray": _ArrayState, "scalar": _scalar, "dtype": np.dtype}
_BUILTINS = {("copyreg", "_reconstructor"): __import__("copyreg")._reconstructor, ("builtins", "object"): object,
             ("_codecs", "encode"): __import__("codecs").encode, ("builtins", "bytes"): _bytes,
             ("__builtin__", "bytes"): _bytes, ("__builtin__", "object"): object}  # fmt: skip


class _RestrictedUnpickler(pickle.Unpickler):
    """Only the objects SMPL files and dataset pickles hold, and every array rebuilt from checked
    sizes: no class of the pickle's choosing runs, and no declared size allocates memory."""

    smpl_types = True  # chumpy and scipy-sparse (SMPL files); off: numpy arrays and builtins only

    def find_class(self, module: str, name: str):
        if (module, name) in _BUILTINS:
            return _BUILTINS[(module, name)]
        if module in ("numpy", "numpy.core.multiarray", "numpy._core.multiarray") and name in _NUMPY:
            return _NUMPY[name]
        if not self.smpl_types:
            raise pickle.UnpicklingError(f"refusing to unpickle {module}.{name}: only numpy arrays and builtins")
        if module.startswith("chumpy"):
            return _ChumpyArray
        if module.startswith("scipy.sparse") and name in _SPARSE:
            return _SPARSE[name]
        raise pickle.UnpicklingError(f"refusing to unpickle {module}.{name}: not an SMPL array type")


def _build_array(state: tuple) -> np.ndarray:
    """An ndarray from its pickled state ``(version, shape, dtype, fortran, data)``, sizes checked."""
    if len(state) == 5:
        state = state[1:]
    if len(state) != 4:
        raise pickle.UnpicklingError(f"ndarray state of {len(state)} items")
    shape, dtype, fortran, data = state
    if not isinstance(dtype, np.dtype) or not (isinstance(shape, tuple) and all(type(n) is int for n in shape)):
        raise pickle.UnpicklingError("ndarray state without a dtype and an integer shape")
    if any(n < 0 for n in shape):
        raise pickle.UnpicklingError(f"ndarray of negative shape {shape}")
    count = int(np.prod(shape, dtype=object))
    if dtype.kind == "O":
        if not isinstance(data, list) or len(data) != count or count > 1_000_000:
            raise pickle.UnpicklingError(f"object ndarray of shape {shape} with {len(data)} items")
        array = np.empty(count, dtype=object)
        array[:] = [_build(item) for item in data] if count else []
        return array.reshape(shape, order="F" if fortran else "C")
    if dtype.kind not in "biufcSU" or dtype.itemsize == 0 or dtype.fields is not None:
        raise pickle.UnpicklingError(f"refusing an ndarray of dtype {dtype}")
    if not isinstance(data, bytes) or count * dtype.itemsize != len(data) or len(data) > MAX_ARRAY_BYTES:
        size = len(data) if isinstance(data, bytes) else type(data).__name__
        raise pickle.UnpicklingError(f"ndarray of shape {shape} and dtype {dtype} with {size} data bytes")
    return np.frombuffer(data, dtype=dtype).reshape(shape, order="F" if fortran else "C").copy()


def _build_sparse(matrix: _SparseState) -> np.ndarray:
    """The dense array of a pickled sparse matrix, every index checked against its shape."""
    state = {key: _build(value) for key, value in matrix.state.items()}
    shape = state.get("_shape", state.get("shape"))
    if not (isinstance(shape, tuple) and len(shape) == 2 and all(type(n) is int and n >= 0 for n in shape)):
        raise pickle.UnpicklingError(f"sparse matrix with shape {shape!r}")
    if shape[0] * shape[1] > MAX_DENSE_ELEMENTS:
        raise pickle.UnpicklingError(f"sparse matrix of shape {shape}: too large to make dense")
    data = np.asarray(state.get("data", np.zeros(0)), dtype=np.float64).reshape(-1)
    dense = np.zeros(shape)
    if matrix.kind == "coo":
        rows, cols = (np.asarray(state.get(k, np.zeros(0)), dtype=np.int64).reshape(-1) for k in ("row", "col"))
        inside = not len(rows) or (rows.min() >= 0 and rows.max() < shape[0] and cols.min() >= 0
                                   and cols.max() < shape[1])  # fmt: skip
        if not (len(rows) == len(cols) == len(data)) or not inside:
            raise pickle.UnpicklingError(f"coo matrix of shape {shape} with indices out of range")
        np.add.at(dense, (rows, cols), data)
        return dense
    major, minor = (shape[1], shape[0]) if matrix.kind == "csc" else shape
    indices = np.asarray(state.get("indices", np.zeros(0)), dtype=np.int64).reshape(-1)
    indptr = np.asarray(state.get("indptr", np.zeros(1)), dtype=np.int64).reshape(-1)
    inside = not len(indices) or (indices.min() >= 0 and indices.max() < minor)
    valid = (len(indptr) == major + 1 and indptr[0] == 0 and indptr[-1] == len(indices) == len(data)
             and (np.diff(indptr) >= 0).all() and inside)  # fmt: skip
    if not valid:
        raise pickle.UnpicklingError(f"{matrix.kind} matrix of shape {shape}: inconsistent indptr/indices/data")
    lines = np.repeat(np.arange(major), np.diff(indptr))
    if matrix.kind == "csc":
        np.add.at(dense, (indices, lines), data)
    else:
        np.add.at(dense, (lines, indices), data)
    return dense


def _build(value: object) -> object:
    """Stand-ins -> validated numpy arrays, through dicts, lists and tuples."""
    if isinstance(value, _ArrayState):
        return _build_array(value.state)
    if isinstance(value, _SparseState):
        return _build_sparse(value)
    if isinstance(value, _ChumpyArray):
        value.state = {key: _build(item) for key, item in value.state.items()}
        return value
    if isinstance(value, dict):
        return {key: _build(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(_build(item) for item in value)
    return value


def restricted_pickle_load(raw: bytes, smpl_types: bool = True) -> object:
    """Unpickle ``raw`` allowing only numpy, scipy-sparse and chumpy (as numpy) objects;
    ``smpl_types=False``: numpy arrays and builtins only (dataset pickles). Arrays and sparse
    matrices are rebuilt from their checked sizes (see ``_RestrictedUnpickler``)."""
    unpickler = _RestrictedUnpickler(io.BytesIO(raw), encoding="latin1")
    unpickler.smpl_types = smpl_types
    return _build(unpickler.load())


def _to_numpy(value: object) -> np.ndarray:
    if isinstance(value, _ChumpyArray):
        value = value.state.get("x", value.state.get("a"))
    return np.asarray(value)


def _read_raw(path: Path) -> dict[str, object]:
    try:
        if path.suffix == ".npz":
            from livehps.files import npz_arrays

            return npz_arrays(path)
        if path.suffix == ".pkl":
            loaded = restricted_pickle_load(path.read_bytes())
            if not isinstance(loaded, dict):
                raise BodyModelFileError(f"{path}: expected a dict of arrays, found {type(loaded).__name__}")
            return loaded
    except BodyModelFileError:
        raise
    except Exception as error:  # a malformed or hostile pickle can raise anything the opcodes reach
        raise BodyModelFileError(f"{path}: cannot read body model file ({type(error).__name__}: {error})") from None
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
