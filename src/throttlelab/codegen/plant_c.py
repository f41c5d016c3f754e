"""The plant kernel as C99: :mod:`throttlelab.plant`'s numba functions, translated.

The functions the simulator runs for one plant (the sub-step constants, the sub-step of
each friction model with its dispatcher, the sensor constants and the sensor read) are
translated from their Python source by :func:`~.translate.translate_function`, callees
first, so the FMU's model and :func:`throttlelab.simulator.simulate` are one definition.
The constant tables ``K`` (:data:`~throttlelab.plant.SUBSTEP_FIELDS`) and ``S``
(:data:`~throttlelab.plant.SENSOR_FIELDS`) are 2-D arrays of one row in C.

C interface (``PFX`` is the prefix given to :func:`plant_c`)::

    void PFX_fill_substep_constants(real *K, int q, const real *P, real h);
    void PFX_fast_substep(const real *K, int q, real i, real w, real th, real z, real v,
                          real Td, int spring_on, real *i+, real *w+, real *th+, real *z+,
                          real *F, real *Tstop);
    void PFX_fill_sensor_constants(real *S, int q, const real *P);
    void PFX_sensor_fast(const real *S, int q, real th, real noise, int ideal,
                         real *angle, real *volts, int *fault);
"""

from __future__ import annotations

import hashlib
import inspect
from dataclasses import dataclass

from .. import plant
from ..plant import sensor, substep
from .translate import ArgSpec, Callee, helper_definitions, translate_function

__all__ = ["PlantC", "plant_c", "plant_source_hash"]

_R = ArgSpec("real")
_I = ArgSpec("int")
_P = ArgSpec("array", str(len(plant.PLANT_FIELDS)))
_K = ArgSpec("array", str(plant.N_CONST), cols=str(plant.N_CONST))
_KW = ArgSpec("array_rw", str(plant.N_CONST), cols=str(plant.N_CONST))
_S = ArgSpec("array", str(plant.N_SENSOR), cols=str(plant.N_SENSOR))
_SW = ArgSpec("array_rw", str(plant.N_SENSOR), cols=str(plant.N_SENSOR))
_STEP_ARGS = (
    ("K", _K),
    ("q", _I),
    ("i", _R),
    ("w", _R),
    ("th", _R),
    ("z", _R),
    ("v", _R),
    ("Td", _R),
    ("sf", _R),
)
_SIX = ("real",) * 6

#: (function, its arguments by name, result), callees before callers.
_FUNCTIONS = (
    (substep.fill_substep_constants, (("K", _KW), ("q", _I), ("P", _P), ("h", _R)), None),
    (substep._slip_level, (("K", _K), ("q", _I), ("w", _R)), "real"),
    (substep._drive, (*_STEP_ARGS[:5], ("v", _R), ("Td", _R), ("sf", _R)), ("real",) * 3),
    (substep.step_linear, _STEP_ARGS, _SIX),
    (substep.step_frictionless, _STEP_ARGS, _SIX),
    (substep.step_stick_slip, _STEP_ARGS, _SIX),
    (substep.step_karnopp, _STEP_ARGS, _SIX),
    (substep.step_lugre, _STEP_ARGS, _SIX),
    (substep.fast_substep, (*_STEP_ARGS[:8], ("spring_on", _I)), _SIX),
    (sensor.fill_sensor_constants, (("S", _SW), ("q", _I), ("P", _P)), None),
    (sensor.sensor_fast, (("S", _S), ("q", _I), ("th", _R), ("noise", _R), ("ideal", _I)),
     ("real", "real", "bool")),
)  # fmt: skip


@dataclass(frozen=True)
class PlantC:
    """The translated plant kernel.

    Attributes
    ----------
    text : str
        C definitions (helpers, then the ``static`` functions, callees first).
    names : dict of str to str
        Python function name -> C name.
    source_hash : str
        sha256 prefix of the translated Python source (:func:`plant_source_hash`).
    """

    text: str
    names: dict[str, str]
    source_hash: str


def plant_source_hash() -> str:
    """sha256 (16 hex digits) of the source of every translated plant function."""
    text = "".join(inspect.getsource(f.py_func) for f, _, _ in _FUNCTIONS)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def plant_c(prefix: str, *, real_ctype: str = "double") -> PlantC:
    """Translate the plant kernel into C functions named ``PREFIX_<python name>``.

    Raises
    ------
    TranslationError
        A plant function left the translatable subset.
    """
    callees: dict[object, Callee] = {}
    texts: list[str] = []
    helpers: set[str] = set()
    names: dict[str, str] = {}
    for func, args, returns in _FUNCTIONS:
        pyname = func.py_func.__name__
        c_name = f"{prefix}_{pyname.lstrip('_')}"
        fn = translate_function(
            func,
            c_name=c_name,
            args=dict(args),
            returns=returns,
            real_ctype=real_ctype,
            callees=callees,
        )
        callees[func] = Callee(c_name, tuple(spec for _, spec in args), returns)
        texts.append(fn.text)
        helpers |= fn.helpers
        names[pyname] = c_name
    head = helper_definitions(helpers, real_ctype)
    text = (head + "\n\n" if head else "") + "\n".join(texts)
    return PlantC(text, names, plant_source_hash())
