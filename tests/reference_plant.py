"""The valve's linear plant written out from its equations, for tests to check against.

Independent of the package's linear model (``throttlelab.linear``) and of
``controllers.common.zoh_model``, so tests that compare designs and loops against it do not
trust the code under test::

    La di/dt = v - Ra i - Ke w,   Jx dw/dt = Kt i - kv w - ks th + Td,   dth/dt = w

States ``[i, w, th]`` (A, rad/s, rad); inputs ``v`` [V] and, with ``disturbance=True``, the
torque ``Td`` [N m] at the plate.
"""

from __future__ import annotations

import numpy as np


def plant_matrices(p, *, disturbance: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Continuous ``A`` (3, 3) and ``B`` (3, 1), or (3, 2) with the disturbance input."""
    A = np.array(
        [
            [-p.Ra / p.La, -p.Ke / p.La, 0.0],
            [p.Kt / p.Jx, -p.kv / p.Jx, -p.ks / p.Jx],
            [0.0, 1.0, 0.0],
        ]
    )
    B = np.array([[1.0 / p.La, 0.0], [0.0, 1.0 / p.Jx], [0.0, 0.0]])
    return A, (B if disturbance else B[:, :1])
