"""The grid of a design-space sweep: the valves and the points.

A point is one design choice (controller, settling-time specification, pole ratio) on one
valve, assessed at one friction scale. The grid is the full product

    valves x controllers x settling times x pole ratios x friction scales

in that order (the friction scale varies fastest), with one exception: a controller that
has no pole ratio among its tunables (``pi``, ``lsf``, the sliding-mode designs, ...) is
designed without one, so its points are **not repeated** for each requested ratio. It gets
one point per (valve, settling time, friction scale), with ``pole_ratio = None`` and a
``note`` naming the ratios it stands for. Nothing is dropped silently: the row is there and
says why it is alone.

Points and valves are small frozen dataclasses (a parameter set is a few hundred bytes),
so they travel to the executor's worker processes or a Dask cluster by pickling.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from .._validate import count, in_band, non_negative
from ..params import ThrottleParams, load_params

__all__ = [
    "SweepPoint",
    "Valve",
    "build_grid",
    "check_controller_ids",
    "load_valve",
    "takes_pole_ratio",
]


@dataclass(frozen=True)
class Valve:
    """One valve variant of a sweep.

    Attributes
    ----------
    label : str
        File name of its parameter file (``default.toml`` for the built-in set).
    path : str
        The path as given (``""`` for the built-in set).
    sha256 : str
        SHA-256 (hex) of the parameter file's bytes.
    params : ThrottleParams
        The parameter set loaded from it.
    """

    label: str
    path: str
    sha256: str
    params: ThrottleParams


def check_controller_ids(controllers: Sequence[str]) -> tuple[str, ...]:
    """The controller ids of a sweep: known, closed-loop, each once, at least one.

    Raises ``ValueError`` naming ``controllers`` (the CLI reports it as ``--controllers``).
    """
    from ..controllers import get_controller

    ids = tuple(str(c) for c in controllers)
    if not ids:
        raise ValueError("controllers: empty; give at least one controller id")
    for cid in ids:
        try:
            info = get_controller(cid)
        except KeyError as exc:
            raise ValueError(f"controllers: {exc.args[0].removeprefix('controller: ')}") from None
        if not info.closed_loop:
            raise ValueError(f"controllers: {cid!r} is not a closed-loop controller")
    if len(set(ids)) != len(ids):
        twice = next(c for c in ids if ids.count(c) > 1)
        raise ValueError(f"controllers: {twice!r} is given twice")
    return ids


def load_valve(path: str | Path | None = None) -> Valve:
    """Load a valve's parameter file (``None``: the built-in default) with its SHA-256.

    Raises
    ------
    ParameterError
        As :func:`~throttlelab.params.load_params` (unreadable, malformed, non-physical),
        naming the file and the field.
    """
    params = load_params(path)  # checks the file first, so the read below cannot fail oddly
    if path is None:
        data = resources.files("throttlelab").joinpath("data", "default.toml").read_bytes()
        return Valve("default.toml", "", hashlib.sha256(data).hexdigest(), params)
    data = Path(path).read_bytes()
    return Valve(Path(path).name, str(path), hashlib.sha256(data).hexdigest(), params)


@dataclass(frozen=True)
class SweepPoint:
    """One point of the grid: what :func:`~throttlelab.campaign.assess.assess_point` needs.

    Attributes
    ----------
    index : int
        Position in the grid (the row number of the table).
    controller : str
        Controller id.
    settling_time_s : float
        Settling-time specification of the design [s].
    pole_ratio : float or None
        Pole ratio of the design; None: the controller's default (no ``--pole-ratio``) or
        not one of its tunables (see ``note``).
    friction_scale : float
        Factor on the static and Coulomb friction of the plant the design is assessed on
        (the design itself uses the unscaled valve).
    valve : Valve
        The valve the point is designed on.
    sigma : float
        Relative parameter spread of the Monte Carlo.
    n : int
        Monte Carlo runs (and runs per trial of the tolerated-sigma search).
    seed : int
        Seed of the Monte Carlo draws, the same for every point (common random numbers).
    tolerated : bool
        Whether the tolerated sigma is searched too.
    note : str
        Remark on how the point was formed (``""`` if none).
    """

    index: int
    controller: str
    settling_time_s: float
    pole_ratio: float | None
    friction_scale: float
    valve: Valve
    sigma: float
    n: int
    seed: int
    tolerated: bool = False
    note: str = ""


@functools.lru_cache(maxsize=64)
def takes_pole_ratio(controller: str) -> bool:
    """Whether ``pole_ratio`` is a tunable of the controller.

    Read from the design record of the controller designed on the built-in valve at its
    default settling time (which every registered controller meets); ``KeyError`` for an
    unknown id, listing the known ones.
    """
    from ..controllers import design, get_controller
    from ..params import default_params

    info = get_controller(controller)
    d = design(controller, default_params(), settling_time_s=info.default_settling_time_s)
    return "pole_ratio" in d.record.tunables


def _values(name: str, values: Sequence[float], *, low: float, open_low: bool) -> tuple:
    out = tuple(in_band(v, name, lo=low, lo_open=open_low) for v in values)
    if not out:
        raise ValueError(f"{name}: empty; give at least one value")
    dup = sorted({v for v in out if out.count(v) > 1})
    if dup:
        raise ValueError(f"{name}: {dup[0]:g} is given twice")
    return out


def build_grid(
    *,
    controllers: Sequence[str],
    settling_times_s: Sequence[float],
    valves: Sequence[Valve],
    pole_ratios: Sequence[float] | None = None,
    friction_scales: Sequence[float] = (1.0,),
    sigma: float,
    n: int,
    seed: int,
    tolerated: bool = False,
) -> tuple[SweepPoint, ...]:
    """The points of the grid, in table order (module docstring).

    Parameters
    ----------
    controllers : sequence of str
        Closed-loop controller ids.
    settling_times_s : sequence of float
        Settling-time specifications [s] (> 0).
    valves : sequence of Valve
        The valve variants (:func:`load_valve`).
    pole_ratios : sequence of float, optional
        Pole ratios (> 1) for the controllers that take one; None: their defaults.
    friction_scales : sequence of float
        Factors (>= 0) on static and Coulomb friction of the assessed plant.
    sigma, n, seed, tolerated
        Monte Carlo spread, runs, seed; whether to search the tolerated sigma.

    Raises
    ------
    ValueError
        An empty or repeated list, a value out of range, an unknown or open-loop controller
        id, naming the argument.
    """
    ids = check_controller_ids(controllers)
    ts = _values("settling_times_s", settling_times_s, low=0.0, open_low=True)
    ratios = (
        None if pole_ratios is None else _values("pole_ratios", pole_ratios, low=1.0, open_low=True)
    )
    scales = _values("friction_scales", friction_scales, low=0.0, open_low=False)
    if not valves:
        raise ValueError("valves: empty; give at least one valve")
    non_negative(sigma, "sigma")
    count(n, "n", minimum=1)
    count(seed, "seed")
    points: list[SweepPoint] = []
    for valve in valves:
        for cid in ids:
            if ratios is None:
                cid_ratios: tuple[float | None, ...] = (None,)
                note = ""
            elif takes_pole_ratio(cid):
                cid_ratios, note = ratios, ""
            else:
                cid_ratios = (None,)
                note = (
                    f"pole ratio not a tunable of {cid}: designed without one, one row "
                    f"for pole ratios {', '.join(f'{r:g}' for r in ratios)}"
                )
            for t in ts:
                for r in cid_ratios:
                    for s in scales:
                        points.append(
                            SweepPoint(
                                index=len(points),
                                controller=cid,
                                settling_time_s=t,
                                pole_ratio=r,
                                friction_scale=s,
                                valve=valve,
                                sigma=float(sigma),
                                n=int(n),
                                seed=int(seed),
                                tolerated=bool(tolerated),
                                note=note,
                            )
                        )
    return tuple(points)
