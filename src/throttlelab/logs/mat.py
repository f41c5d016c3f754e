"""MATLAB ``.mat`` files (v5 with scipy, v7.3 with h5py) as a raw log.

Three layouts are recognised, at the top level and in structs at any depth:

* **time and signal vectors**: a struct, or the file's top level, holding a time vector
  (``time``, ``t``, ``time_s``, or the map's ``time=NAME``) and signal vectors of the same
  length, each a channel named by its field (group: the struct's path, "" at the top
  level). A vector of another length is listed as unusable with both lengths.
* **Simulink Structure With Time** (``To Workspace``, ``Save format: Structure With
  Time``): ``time`` and ``signals(k).values`` with ``signals(k).label`` (or the block's
  name) as the channel's name; an N x d signal gives d channels ``label(1)`` ... .
* **dSPACE ControlDesk** recordings: ``X(j).Data`` the time of raster j, ``Y(k).Name``,
  ``Y(k).Data`` and, where given, ``Y(k).Unit`` and ``Y(k).XIndex`` (the raster, from 1).

MATLAB files carry no units outside the dSPACE layout: the channel map gives them (or
takes the SI unit). The trees come from :mod:`._mat_files`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ._mat_files import OBJECT, load_tree, mat_version
from .base import Channel, LogError, RawLog, ReadOptions, Unusable
from .units import to_si

__all__ = ["TIME_NAMES", "read_mat"]

#: Why a complex array is no channel.
COMPLEX = "complex values, real numbers expected (save real() or abs())"
#: Names a time vector is found by (case ignored) where the map gives none.
TIME_NAMES = ("time", "t", "time_s")


class _Found:
    """Channels and unusable quantities collected while walking a tree."""

    def __init__(self, options: ReadOptions, origin: str) -> None:
        self.options, self.origin = options, origin
        self.channels: list[Channel] = []
        self.unusable: list[Unusable] = []

    def time(self, values: Any, what: str, unit: str = "") -> np.ndarray:
        """A time vector in seconds (the map's time unit, else the file's, else s)."""
        unit = self.options.time_unit if self.options.time_unit is not None else unit
        vector = _vector(values)
        if vector is None:
            raise LogError(f"{self.origin}: time vector {what}: not a 1-D numeric array")
        try:
            t, _ = to_si(vector, unit or "s", "time")
        except LogError as exc:
            raise LogError(f"{self.origin}: time vector {what}: {exc}") from None
        return t

    def add(self, name: str, values: Any, t: np.ndarray, group: str, unit: str = "") -> None:
        if isinstance(values, np.ndarray) and values.dtype.kind == "c":
            self.unusable.append(Unusable(name, group, COMPLEX))
            return
        v = _vector(values)
        if v is None:
            return
        if v.size != t.size:
            self.unusable.append(
                Unusable(name, group, f"{v.size} samples, its time vector has {t.size}")
            )
            return
        self.channels.append(Channel(name=name, values=v, time_s=t, unit=unit, group=group))


def _vector(value: Any) -> np.ndarray | None:
    """A 1-D numeric array of ``value`` (a scalar counts as one sample), else None."""
    if not isinstance(value, np.ndarray) or value.dtype.kind not in "biuf":
        return None
    return np.atleast_1d(value).astype(np.float64) if value.ndim <= 1 else None


def _text(value: Any) -> str:
    return value if isinstance(value, str) else ""


def _items(value: Any) -> list[dict]:
    """A struct or struct array as a list of structs ([] if it is neither)."""
    if isinstance(value, dict):
        return [value]
    if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
        return value
    return []


def _simulink(found: _Found, d: dict, group: str) -> bool:
    signals = _items(d.get("signals"))
    if "time" not in d or not signals or not all("values" in s for s in signals):
        return False
    time = _vector(d["time"])
    if time is None or time.size == 0:
        found.unusable.append(
            Unusable(
                group, group, "a Simulink structure without time (save as Structure With Time)"
            )
        )
        return True
    t = found.time(d["time"], f"{group}.time")
    for k, s in enumerate(signals, start=1):
        label = _text(s.get("label")) or _text(s.get("blockName")).rpartition("/")[2]
        label = label or f"signals({k})"
        values = s["values"]
        if isinstance(values, np.ndarray) and values.ndim == 2:
            for j in range(values.shape[1]):
                found.add(f"{label}({j + 1})", values[:, j], t, group)
        else:
            found.add(label, values, t, group)
    return True


def _dspace(found: _Found, d: dict, group: str) -> bool:
    xs, ys = _items(d.get("X")), _items(d.get("Y"))
    if not xs or not ys or not all("Data" in x for x in xs) or not all("Data" in y for y in ys):
        return False
    times = [
        found.time(x["Data"], f"{group}.X({j}).Data", _text(x.get("Unit")))
        for j, x in enumerate(xs, start=1)
    ]
    for k, y in enumerate(ys, start=1):
        name = _text(y.get("Name")) or f"Y({k})"
        index = y.get("XIndex", 1)
        number = isinstance(index, int | float | np.number) or _vector(index) is not None
        j = int(np.asarray(index, dtype=np.float64).reshape(-1)[0]) if number else 1
        if not 1 <= j <= len(times):
            found.unusable.append(
                Unusable(name, group, f"XIndex {j}, the file has {len(times)} time rasters")
            )
            continue
        sub = group if len(times) == 1 else f"{group}.X({j})"
        found.add(name, y["Data"], times[j - 1], sub, _text(y.get("Unit")))
    return True


def _vectors(found: _Found, d: dict, group: str) -> None:
    """A container of a time vector and signal vectors; nested structs walked too."""
    wanted = found.options.time
    keys = {k.lower(): k for k in d}
    tkey = (
        (wanted if wanted in d else None)
        if wanted
        else next((keys[n] for n in TIME_NAMES if n in keys), None)
    )
    t = found.time(d[tkey], f"{group + '.' if group else ''}{tkey}") if tkey else None
    for key, value in d.items():
        path = f"{group}.{key}" if group else key
        if key == tkey:
            continue
        if isinstance(value, dict) or _items(value):
            _walk(found, value, path)
        elif value is OBJECT or (isinstance(value, str) and value == OBJECT):
            why = "a MATLAB object (timeseries, Dataset, table): save arrays or a structure"
            found.unusable.append(Unusable(key, group, why))
        elif isinstance(value, np.ndarray) and value.dtype.kind == "c" and value.size > 1:
            found.unusable.append(Unusable(key, group, COMPLEX))
        elif isinstance(value, np.ndarray) and value.dtype.kind in "biuf" and value.size > 1:
            if value.ndim > 1:
                found.unusable.append(Unusable(key, group, f"a {value.shape} matrix, not a vector"))
            elif t is None:
                found.unusable.append(
                    Unusable(
                        key,
                        group,
                        "no time vector beside it (time, t, or name it: --channel time=NAME)",
                    )
                )
            else:
                found.add(key, value, t, group)


def _walk(found: _Found, value: Any, group: str) -> None:
    items = _items(value)
    for k, d in enumerate(items, start=1):
        path = group if len(items) == 1 else f"{group}({k})"
        if not (_simulink(found, d, path) or _dspace(found, d, path)):
            _vectors(found, d, path)


def read_mat(path: Path, options: ReadOptions) -> RawLog:
    """Read a MATLAB file as a :class:`~.base.RawLog` (a :class:`~.base.LogReader`).

    Raises
    ------
    LogError
        The file is damaged or not MATLAB, h5py is missing for v7.3, or it holds no
        channel on a time vector (the message lists its variables and the layouts read).
    """
    origin = str(path)
    if options.dbc is not None:
        raise LogError(f"{origin}: --dbc: a MATLAB file is not a CAN trace")
    version = mat_version(path)
    tree = load_tree(path, version)
    found = _Found(options, origin)
    if not (_simulink(found, tree, "") or _dspace(found, tree, "")):
        _vectors(found, tree, "")
    if options.time is not None and not found.channels:
        raise LogError(
            f"{origin}: time: no vector {options.time!r} in the file (its variables: "
            f"{', '.join(tree) or 'none'})"
        )
    if not found.channels:
        why = "; ".join(
            f"{u.group + '.' if u.group else ''}{u.name}: {u.reason}" for u in found.unusable[:3]
        )
        raise LogError(
            f"{origin}: no time vector with signals (variables: {', '.join(tree) or 'none'}"
            f"{'; ' + why if why else ''}); expected a time vector time or t (or --channel "
            "time=NAME) beside equally long signals, a Simulink Structure With Time or a "
            "dSPACE X/Y recording"
        )
    return RawLog(
        path=origin,
        kind=f"MATLAB {version}",
        channels=tuple(found.channels),
        unusable=tuple(found.unusable),
    )
