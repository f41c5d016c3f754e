"""Opening MATLAB files: v4/v5/v7 with scipy, v7.3 (HDF5) with h5py, as one Python tree.

Both readers give the same tree: a dict of the file's variables, a struct as a dict of
its fields, a struct array and a cell array as a list, a string as ``str``, a numeric
array as a squeezed float or integer ndarray (v7.3 datasets are stored transposed, in
MATLAB's column order: they are transposed back; strings are stored as uint16 code
units). A damaged or truncated file gives one :class:`~.base.LogError` naming it. scipy,
and h5py (the ``mat`` extra) imported for a v7.3 file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .base import LogError

__all__ = ["OBJECT", "load_tree", "mat_version"]

_EXTRA = 'MATLAB v7.3 files need the mat extra (h5py): pip install -e ".[mat]"'
_HDF5 = b"\x89HDF\r\n\x1a\n"
#: What a MATLAB object (timeseries, Dataset, table) becomes: it cannot be read.
OBJECT = "<MATLAB object>"


def mat_version(path: Path) -> str:
    """``"v7.3"`` (HDF5), ``"v5"`` (v5/v6/v7) or ``"v4"``, from the file's first bytes.

    Raises
    ------
    LogError
        The file is empty or too short to be a MATLAB file.
    """
    with open(path, "rb") as fh:
        head = fh.read(520)
    if len(head) < 20:
        raise LogError(f"{path}: not a MATLAB file ({len(head)} bytes)")
    if head[512:520] == _HDF5 or head.startswith(_HDF5):
        return "v7.3"
    if head[:6] == b"MATLAB":
        return "v5"
    return "v4"


def load_tree(path: Path, version: str) -> dict[str, Any]:
    """The variables of a MATLAB file as a tree (see the module docstring).

    Raises
    ------
    LogError
        The file is damaged, truncated or not a MATLAB file, or h5py is missing.
    """
    try:
        return _load_h5(path) if version == "v7.3" else _load_v5(path)
    except LogError:
        raise
    except Exception as exc:  # noqa: BLE001 - scipy and h5py raise many kinds on bad files
        text = f"{type(exc).__name__}: {exc}".replace("\n", " ")[:200]
        raise LogError(f"{path}: truncated or damaged MATLAB {version} file ({text})") from None


def _load_v5(path: Path) -> dict[str, Any]:
    import warnings

    import scipy.io

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy warns of MATLAB objects it cannot read
        raw = scipy.io.loadmat(path, simplify_cells=True, mat_dtype=False)
    return {k: _plain(v) for k, v in raw.items() if not k.startswith("__")}


def _plain(value: Any) -> Any:
    """scipy's simplified cells, with objects marked and object arrays as lists."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        if value.dtype.kind == "O":
            return [_plain(v) for v in value.flat]
        if value.dtype.kind in "US":
            return str(value.squeeze()) if value.size == 1 else [str(v) for v in value.flat]
        if value.dtype.names is not None or value.dtype.kind == "V":
            return OBJECT
        return value
    if type(value).__name__ == "MatlabOpaque" or type(value).__module__.startswith("scipy"):
        return OBJECT
    return value


def _load_h5(path: Path) -> dict[str, Any]:
    try:
        import h5py
    except ImportError:
        raise LogError(f"{path}: {_EXTRA}") from None
    with h5py.File(path, "r") as f:
        return {k: _h5(f[k], f, h5py) for k in f if not k.startswith("#")}


def _cls(obj) -> str:
    value = obj.attrs.get("MATLAB_class", b"")
    return value.decode() if isinstance(value, bytes) else str(value)


def _h5(obj, f, h5py) -> Any:
    """One HDF5 object of a MATLAB v7.3 file as a tree value."""
    cls = _cls(obj)
    if isinstance(obj, h5py.Group):
        if cls not in ("struct", ""):
            return OBJECT
        fields = {k: obj[k] for k in obj}
        refs = [
            v
            for v in fields.values()
            if isinstance(v, h5py.Dataset) and v.dtype.kind == "O" and _cls(v) != "cell"
        ]
        if fields and len(refs) == len(fields):  # a struct array: one reference per element
            n = refs[0].size
            cols = {k: v[()].T.reshape(-1) for k, v in fields.items()}
            return [{k: _h5(f[cols[k][i]], f, h5py) for k in fields} for i in range(n)]
        return {k: _h5(v, f, h5py) for k, v in fields.items()}
    if obj.attrs.get("MATLAB_empty", 0):
        return "" if cls == "char" else np.empty(0)
    data = obj[()]
    if cls == "char":
        codes = np.asarray(data, dtype=np.uint16).T
        rows = ["".join(map(chr, r)) for r in np.atleast_2d(codes)]
        return rows[0] if len(rows) == 1 else rows
    if cls == "cell" or (isinstance(data, np.ndarray) and data.dtype.kind == "O"):
        return [_h5(f[r], f, h5py) for r in np.asarray(data).T.reshape(-1)]
    if cls in ("function_handle", "opaque") or obj.attrs.get("MATLAB_object_decode", 0):
        return OBJECT
    arr = np.asarray(data)
    if arr.dtype.names is not None:  # complex numbers are a compound of real and imag
        if set(arr.dtype.names) != {"real", "imag"}:
            return OBJECT
        arr = arr["real"] + 1j * arr["imag"]
    if cls == "logical":
        arr = arr.astype(bool)
    return arr.T.squeeze() if arr.ndim else arr
