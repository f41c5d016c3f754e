"""The nonlinear throttle plant as compiled fixed-step kernels (friction, hard stops, sensor).

Plant equations (plate side; ``docs/plant.md`` explains each model)::

    La di/dt = sat(v) - Ra i - Ke w
    Jx dw/dt = Kt i - kv w - ks_f (th + th0) - Tf - Tstop(th, w) + Td
    dth/dt   = w

with ``ks_f = ks`` before and ``0`` after a spring failure (pre-load gone too).

One sub-step of length ``h`` (:func:`plant_substep`):

1. current, exactly for the held voltage and speed (the electrical pole is the fastest):
   ``i+ = i_ss + (i - i_ss) exp(-h Ra/La)``, ``i_ss = (v - Ke w)/Ra``;
2. speed, semi-implicitly: viscous friction implicit, the applied torque
   ``Ta = Kt i+ - spring - Tstop + Td`` explicit, the friction torque by the chosen model;
3. angle: ``th+ = th + h w+`` (symplectic Euler).

Friction models (codes in :data:`FRICTION_CODES`):

* ``stick-slip`` (throttlelab's own): friction is the set-valued law solved implicitly
  each sub-step. With ``w* = w + h Ta / Jx`` (the speed friction would let the plate reach)
  and the bound ``Fmax = T_static`` when the plate sticks (``w == 0``) or
  ``g(|w|) = T_coulomb + (T_static - T_coulomb) exp(-(w/w_stribeck)^2)`` when it slides:
  ``|w*| <= h Fmax / Jx`` gives ``w+ = 0`` exactly (stick, friction balances the load);
  otherwise ``w+ = (w* - sign(w*) h Fmax / Jx) / (1 + h kv / Jx)`` (slip). The friction
  force always opposes the new speed, so it cannot create energy, and a stuck plate has
  exactly zero speed: no chatter at any sub-step.
* ``karnopp``: inside the stick band ``|w| <= karnopp_band`` the friction cancels the
  applied torque up to ``T_static``; outside it is ``-sign(w) g(|w|)`` (explicit). A step
  whose speed would enter the band or pass through it, under a load below ``T_static``,
  ends at the band's edge, where the continuous-time plate enters it; so the speed the
  plate then creeps with does not depend on where the sub-step falls.
* ``lugre``: bristle state ``z``, ``dz/dt = w - sigma0 |w| z / g(w)``, friction
  ``sigma0 z + sigma1 dz/dt``; ``z`` is advanced exactly for the held speed (stable for
  any bristle stiffness).
* ``none``: no friction besides viscous.

Hard stops: beyond ``th_min``/``th_max`` a one-sided spring-damper
``k_stop * penetration + c_stop * w`` that only pushes back. In linear mode the
friction, stops, pre-load and supply limit are all left out.

The package: :mod:`.vector` (the parameter vector; its column indices ``RA``, ``JX``, ...
are imported from there),
:mod:`.substep` (the sub-step kernels; the constant-table columns ``C_*``) and
:mod:`.sensor` (sensor chain and noise; ``S_*``).
"""

from __future__ import annotations

from .sensor import (
    N_SENSOR,
    SENSOR_FIELDS,
    fill_sensor_constants,
    gauss_pair,
    sensor_constants,
    sensor_fast,
    sensor_read,
)
from .substep import (
    N_CONST,
    SUBSTEP_FIELDS,
    advance_lanes,
    fast_substep,
    fill_substep_constants,
    plant_substep,
    substep_constants,
)
from .vector import (
    FRICTION_CODES,
    PERTURBABLE_FIELDS,
    PLANT_FIELDS,
    max_stable_substep,
    plant_vector,
    stable_substep_limits,
)

__all__ = [
    "FRICTION_CODES",
    "N_CONST",
    "N_SENSOR",
    "SENSOR_FIELDS",
    "SUBSTEP_FIELDS",
    "fill_sensor_constants",
    "fill_substep_constants",
    "PLANT_FIELDS",
    "PERTURBABLE_FIELDS",
    "advance_lanes",
    "fast_substep",
    "gauss_pair",
    "plant_substep",
    "plant_vector",
    "sensor_constants",
    "sensor_fast",
    "sensor_read",
    "substep_constants",
    "max_stable_substep",
    "stable_substep_limits",
]
