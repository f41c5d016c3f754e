"""Linear throttle models: the 3rd-order state space, its transfer function, the reduced model.

Linearising the plant drops friction, the hard stops and the spring pre-load (a constant
disturbance). With states ``x = [i, w, th]`` (A, rad/s, rad), input ``v`` (V) and output
``th`` (rad)::

    La di/dt = v - Ra i - Ke w
    Jx dw/dt = Kt i - kv w - ks th  (+ Td, the disturbance torque input of ``disturbance=True``)
    dth/dt   = w

    th(s)/v(s) = Kt / ((La s + Ra)(Jx s^2 + kv s + ks) + Kt Ke s)

The reduced 2nd-order model neglects ``La`` (the electrical pole lies far left), giving
states ``[w, th]`` and ``th(s)/v(s) = (Kt/Ra) / (Jx s^2 + (kv + Kt Ke / Ra) s + ks)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import ThrottleParams

__all__ = ["LinearModel", "linear_model", "reduced_model"]


@dataclass(frozen=True)
class LinearModel:
    """A continuous-time SISO state-space model ``dx/dt = A x + B v``, ``th = C x + D v``.

    Attributes
    ----------
    A, B, C, D : ndarray
        Shapes (n, n), (n, m), (1, n), (1, m); m = 1 (voltage) or 2 (voltage, torque).
    states : tuple of str
        State names with units, e.g. ``("i [A]", "w [rad/s]", "th [rad]")``.
    inputs : tuple of str
        Input names (``"v [V]"`` and, with the disturbance input, ``"Td [N m]"``).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]

    @property
    def order(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    def poles(self) -> np.ndarray:
        """Open-loop poles [rad/s], sorted from the fastest to the slowest."""
        p = np.linalg.eigvals(self.A)
        return p[np.argsort(p.real)]

    def tf_coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator of th(s)/v(s), highest power first, denominator monic."""
        den = np.real(np.poly(self.A))
        # numerator from C adj(sI - A) B + D den: evaluate via characteristic polynomials
        b = self.B[:, :1]
        num = np.real(np.poly(self.A - b @ self.C) - den) + self.D[0, 0] * den
        # poly(A - bC) - poly(A) = C adj(sI-A) b (single-output identity)
        num = np.trim_zeros(np.where(np.abs(num) < 1e-12 * np.abs(num).max(), 0.0, num), "f")
        return num, den

    def dc_gain(self) -> float:
        """Steady-state gain th/v [rad/V]."""
        return float((-self.C @ np.linalg.solve(self.A, self.B[:, :1]) + self.D[:, :1])[0, 0])

    def to_control(self):
        """The model as a ``control.StateSpace`` (python-control)."""
        import control

        return control.ss(
            self.A,
            self.B,
            self.C,
            self.D,
            states=list(self.states),
            inputs=list(self.inputs),
            outputs=["th [rad]"],
        )

    def to_control_tf(self):
        """The voltage-to-angle transfer function as a ``control.TransferFunction``."""
        import control

        num, den = self.tf_coefficients()
        return control.tf(num, den)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary: A, B, C, D, num, den, poles (as [re, im] pairs), dc_gain."""
        num, den = self.tf_coefficients()
        poles = self.poles()
        return {
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "C": self.C.tolist(),
            "D": self.D.tolist(),
            "states": list(self.states),
            "num": num.tolist(),
            "den": den.tolist(),
            "poles": [p.real if p.imag == 0 else [p.real, p.imag] for p in poles],
            "dc_gain": self.dc_gain(),
        }


def linear_model(params: ThrottleParams, *, disturbance: bool = False) -> LinearModel:
    """The 3rd-order linear model (states i, w, th) of a parameter set.

    Parameters
    ----------
    params : ThrottleParams
        The throttle.
    disturbance : bool, keyword-only
        Add a second input, the disturbance torque ``Td`` [N m] at the plate.
    """
    Ra, La, Kt, Ke, Jx, kv, ks = (
        params.Ra,
        params.La,
        params.Kt,
        params.Ke,
        params.Jx,
        params.kv,
        params.ks,
    )
    A = np.array([[-Ra / La, -Ke / La, 0.0], [Kt / Jx, -kv / Jx, -ks / Jx], [0.0, 1.0, 0.0]])
    B = np.array([[1.0 / La, 0.0], [0.0, 1.0 / Jx], [0.0, 0.0]])
    C = np.array([[0.0, 0.0, 1.0]])
    m = 2 if disturbance else 1
    inputs = ("v [V]", "Td [N m]")[:m]
    return LinearModel(A, B[:, :m], C, np.zeros((1, m)), ("i [A]", "w [rad/s]", "th [rad]"), inputs)


def reduced_model(params: ThrottleParams, *, disturbance: bool = False) -> LinearModel:
    """The reduced 2nd-order model (``La`` neglected; states w, th)."""
    Ra, Kt, Ke, Jx, kv, ks = params.Ra, params.Kt, params.Ke, params.Jx, params.kv, params.ks
    A = np.array([[-(kv + Kt * Ke / Ra) / Jx, -ks / Jx], [1.0, 0.0]])
    B = np.array([[Kt / (Ra * Jx), 1.0 / Jx], [0.0, 0.0]])
    C = np.array([[0.0, 1.0]])
    m = 2 if disturbance else 1
    inputs = ("v [V]", "Td [N m]")[:m]
    return LinearModel(A, B[:, :m], C, np.zeros((1, m)), ("w [rad/s]", "th [rad]"), inputs)
