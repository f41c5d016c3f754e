"""The optimiser's coordinates, in which the nonlinear fit is well-conditioned.

* With ``Ke`` tied to ``Kt``: the mechanical parameters per unit torque constant
  (``Jx/Kt``, ``kv/Kt``, ...). Without a torque sensor the angle and current see them only
  relative to ``Kt`` (the equation of motion divided by ``Kt`` is in amperes), and ``Kt``
  itself only through ``Ke = Kt`` in the electrical equation. In the plain coordinates that
  common scale is a long, curved valley along which the optimiser crawls; here it is one
  coordinate and the rest decouple.
* With both friction levels fitted: the Stribeck drop ``T_static - T_coulomb`` (bounded
  below by 0) instead of ``T_static``, so the fit never visits ``T_static < T_coulomb``,
  where ``T_coulomb`` has no effect.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .start import StartPoint

__all__ = ["PER_KT", "CoordinateBox", "Coordinates"]

#: Parameters the fit moves per unit ``Kt`` when ``Ke`` is tied to ``Kt``.
PER_KT = ("Jx", "kv", "ks", "T_preload", "T_coulomb", "T_static")


@dataclass(frozen=True)
class CoordinateBox:
    """Start, bounds and scales of the fit in the optimiser's coordinates (frozen).

    Attributes
    ----------
    z0 : ndarray
        Start point, strictly inside the bounds.
    lower, upper : ndarray
        Bounds of each coordinate.
    scale : ndarray
        Typical size of each coordinate (``x_scale`` of the optimiser).
    """

    z0: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    scale: np.ndarray


class Coordinates:
    """Map between the physical parameters ``x`` (SI units) and the coordinates ``z``.

    Parameters
    ----------
    names : sequence of str
        The fitted parameters, in order (``x`` and ``z`` share it).
    per_kt : bool
        Use the per-unit-``Kt`` coordinates (``Ke`` tied to ``Kt``, ``Kt`` fitted).
    """

    def __init__(self, names: Sequence[str], per_kt: bool) -> None:
        self.kt = names.index("Kt") if per_kt and "Kt" in names else -1
        self.ratio = [k for k, n in enumerate(names) if self.kt >= 0 and n in PER_KT]
        both = "T_static" in names and "T_coulomb" in names
        self.ts = names.index("T_static") if both else -1
        self.tc = names.index("T_coulomb") if both else -1

    def internal(self, x: np.ndarray) -> np.ndarray:
        """Coordinates ``z`` of physical rows ``x`` (shape (..., p))."""
        z = np.array(x, dtype=np.float64)
        if self.ratio:
            z[..., self.ratio] = z[..., self.ratio] / z[..., [self.kt]]
        if self.ts >= 0:
            z[..., self.ts] = z[..., self.ts] - z[..., self.tc]
        return z

    def physical(self, z: np.ndarray) -> np.ndarray:
        """Physical rows ``x`` (SI units) of coordinate rows ``z`` (shape (..., p))."""
        x = np.array(z, dtype=np.float64)
        if self.ts >= 0:
            x[..., self.ts] = x[..., self.ts] + x[..., self.tc]
        if self.ratio:
            x[..., self.ratio] = x[..., self.ratio] * x[..., [self.kt]]
        return x

    def derivative(self, z: np.ndarray) -> np.ndarray:
        """``dx/dz`` at ``z``, shape (p, p)."""
        A = np.eye(z.size)  # z -> y: undo the difference
        if self.ts >= 0:
            A[self.ts, self.tc] = 1.0
        y = A @ z
        B = np.eye(z.size)  # y -> x: times Kt
        for j in self.ratio:
            B[j, j] = y[self.kt]
            B[j, self.kt] = y[j]
        return B @ A

    def scales(self, scale: np.ndarray) -> np.ndarray:
        """Typical sizes of the coordinates from those of the parameters (the Stribeck
        drop takes the static level's: the drop itself may be near 0)."""
        kt = scale[self.kt] if self.kt >= 0 else 1.0
        z = np.abs(self.internal(scale))
        if self.ts >= 0:
            z[self.ts] = scale[self.ts] / kt
        return z

    def bounds(
        self, x0: np.ndarray, lower: np.ndarray, upper: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Coordinate bounds: the physical ones at the start value of ``Kt``, and
        ``[0, upper]`` for the Stribeck drop."""
        kt0 = x0[self.kt] if self.kt >= 0 else 1.0
        lo, hi = lower.astype(np.float64), upper.astype(np.float64)
        lo[self.ratio] = lower[self.ratio] / kt0
        hi[self.ratio] = upper[self.ratio] / kt0
        if self.ts >= 0:
            lo[self.ts] = 0.0
        return lo, hi

    def box(self, point: StartPoint) -> CoordinateBox:
        """The start point, bounds and scales of ``point`` in these coordinates (the start
        moved strictly inside the bounds)."""
        scale = self.scales(point.scale)
        lo, hi = self.bounds(point.x0, point.lower, point.upper)
        z0 = np.clip(self.internal(point.x0), lo + 1e-9 * scale, hi - 1e-9 * scale)
        return CoordinateBox(z0=z0, lower=lo, upper=hi, scale=scale)
