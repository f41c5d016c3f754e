"""Throttle parameter sets: frozen dataclasses loaded from and written to TOML.

A parameter file describes one valve in SI units, split the way the hardware
is built (DC motor, gear, plate, return spring, friction, hard stops, supply,
position sensor). The lumped plate-side quantities that the models use are
derived properties with the names every machine-readable output shares:

=========== ============================== ===================
name        meaning                        unit
=========== ============================== ===================
Ra          armature resistance            ohm
La          armature inductance            H
Kt          torque constant at the plate   N m / A   (= n kt)
Ke          back-emf constant at the plate V s / rad (= n ke)
Jx          lumped inertia n^2 Jm + Jpl    kg m^2
kv          lumped viscous n^2 k1 + k2     N m s / rad
ks          return-spring rate             N m / rad
T_preload   spring pre-load torque         N m
T_coulomb   Coulomb (sliding) friction     N m
T_static    static (break-away) friction   N m
th_min      open hard stop                 rad
th_max      closed hard stop               rad
v_max       supply (H-bridge) limit        V
=========== ============================== ===================

A file is also checked against each field's plausible range (:mod:`.param_limits`,
listed in ``docs/inputs.md``): an error outside it, a warning where merely unusual.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
import warnings
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from ._validate import finite, show
from ._validate import non_negative as _non_negative
from ._validate import positive as _positive
from .airpath import DEFAULT_GEOMETRY, AirPathGeometry

__all__ = [
    "FRICTION_MODELS",
    "LUMPED_NAMES",
    "LimpHomeWarning",
    "ParameterError",
    "SensorParams",
    "ThrottleParams",
    "check_params",
    "default_params",
    "dumps_toml",
    "load_params",
]

FRICTION_MODELS = ("stick-slip", "karnopp", "lugre", "none")
LUMPED_NAMES = (
    "Ra", "La", "Kt", "Ke", "Jx", "kv", "ks", "T_preload", "T_coulomb", "T_static",
    "th_min", "th_max", "v_max",
)  # fmt: skip


#: integers beyond this cannot be a float (and no parameter is near it)
_BIG_INT = 2**1000


#: ``repr`` of a value, shortened for a message (a 400-digit integer, a long string)
_short = show


class ParameterError(ValueError):
    """A parameter set (file or constructor arguments) is invalid; the message names the field."""


class LimpHomeWarning(UserWarning):
    """Static friction at or above the spring pre-load: the unpowered valve would not reopen."""


def _check(name: str, value: Any, *, positive: bool = False, nonneg: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{name}: expected a number, got {_short(value)}")
    if isinstance(value, int) and abs(value) > _BIG_INT:
        raise ParameterError(f"{name}: number too large ({_short(value)})")
    check = _positive if positive else _non_negative if nonneg else finite
    check(value, name, error=ParameterError)


# (section, field, unit, kind) ; kind: "pos" > 0, "nonneg" >= 0, "real" finite, "int", "str"
_SENSOR_FIELDS = (
    ("v_open", "V", "nonneg", "potentiometer output at the open stop th_min"),
    ("v_closed", "V", "pos", "potentiometer output at the closed stop th_max"),
    ("accuracy", "-", "nonneg", "stated accuracy (fraction of span), informative"),
    ("gain_error", "-", "real", "actual gain error of this sensor (fraction)"),
    ("offset", "V", "real", "actual offset of this sensor"),
    ("noise", "V", "nonneg", "white noise standard deviation at the ADC input"),
    ("adc_bits", "bit", "int", "ADC resolution; 0 = no quantisation"),
    ("adc_ref", "V", "pos", "ADC full-scale reference"),
    ("wire_low", "V", "real", "below this the wire is broken (fault)"),
    ("wire_high", "V", "real", "above this the wire is broken (fault)"),
    ("current_noise", "A", "nonneg", "current-measurement noise standard deviation"),
)


@dataclass(frozen=True)
class SensorParams:
    """Position potentiometer and ADC (and the H-bridge current measurement).

    Voltages in V, angles in rad. The potentiometer maps ``th_min -> v_open`` and
    ``th_max -> v_closed`` linearly; an ADC reading outside ``[wire_low, wire_high]``
    means a broken wire.
    """

    v_open: float = 0.5
    v_closed: float = 4.5
    accuracy: float = 0.02
    gain_error: float = 0.0
    offset: float = 0.0
    noise: float = 0.0
    adc_bits: int = 12
    adc_ref: float = 5.0
    wire_low: float = 0.2
    wire_high: float = 4.8
    current_noise: float = 0.0

    def __post_init__(self) -> None:
        for name, _unit, kind, _doc in _SENSOR_FIELDS:
            value = getattr(self, name)
            label = f"[sensor] {name}"
            if kind == "int":
                if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 24:
                    raise ParameterError(f"{label}: expected an integer 0..24, got {_short(value)}")
                continue
            _check(label, value, positive=kind == "pos", nonneg=kind == "nonneg")
        if not self.v_closed > self.v_open:
            raise ParameterError("[sensor] v_closed: must be above v_open")
        if not self.wire_low < self.v_open <= self.v_closed < self.wire_high:
            raise ParameterError(
                "[sensor] wire_low/wire_high: need wire_low < v_open and v_closed < wire_high"
            )
        if self.wire_high > self.adc_ref + 1e-12:
            raise ParameterError("[sensor] wire_high: must not exceed adc_ref")


# The physical fields of a throttle, grouped by file section.
_SECTIONS: dict[str, tuple[tuple[str, str, str, str], ...]] = {
    "motor": (
        ("Ra", "ohm", "pos", "armature resistance"),
        ("La", "H", "pos", "armature inductance"),
        ("kt", "N m/A", "pos", "motor torque constant (motor shaft)"),
        ("ke", "V s/rad", "pos", "motor back-emf constant (motor shaft)"),
        ("Jm", "kg m^2", "pos", "rotor inertia"),
        ("k1", "N m s/rad", "nonneg", "motor-side viscous friction"),
    ),
    "gear": (("n", "-", "pos", "gear ratio N_pl/N_m: motor turns per plate turn"),),
    "plate": (
        ("Jpl", "kg m^2", "nonneg", "plate, shaft and gear inertia (plate side)"),
        ("k2", "N m s/rad", "nonneg", "plate-side viscous friction"),
    ),
    "spring": (
        ("ks", "N m/rad", "pos", "return-spring rate"),
        ("T_preload", "N m", "nonneg", "spring torque at the open stop (pre-load)"),
    ),
    "friction": (
        ("model", "-", "str", "stick-slip | karnopp | lugre | none"),
        ("T_coulomb", "N m", "nonneg", "Coulomb (sliding) friction torque"),
        ("T_static", "N m", "nonneg", "static (break-away) friction torque"),
        ("w_stribeck", "rad/s", "pos", "Stribeck velocity (inf = no Stribeck drop)"),
        ("karnopp_band", "rad/s", "pos", "Karnopp stick band half-width"),
        ("lugre_sigma0", "N m/rad", "pos", "LuGre bristle stiffness"),
        ("lugre_sigma1", "N m s/rad", "nonneg", "LuGre bristle damping"),
    ),
    "stops": (
        ("th_min", "rad", "real", "open hard stop"),
        ("th_max", "rad", "real", "closed hard stop"),
        ("k_stop", "N m/rad", "pos", "hard-stop stiffness (acts beyond the stop only)"),
        ("c_stop", "N m s/rad", "nonneg", "hard-stop damping (acts beyond the stop only)"),
    ),
    "supply": (("v_max", "V", "pos", "H-bridge voltage limit (+/-)"),),
}
_FIELD_SECTION = {f[0]: sec for sec, fields in _SECTIONS.items() for f in fields}


@dataclass(frozen=True)
class ThrottleParams:
    """One electronic throttle valve, SI units (see the module docstring and ``_SECTIONS``).

    Angles: 0 rad = fully open (``th_min``), 1.57 rad = fully closed (``th_max``); the
    spring pushes towards open. Construct with :func:`load_params`, :func:`default_params`
    or directly; every field is validated on construction and an invalid one raises
    :class:`ParameterError` naming it.
    """

    Ra: float
    La: float
    kt: float
    ke: float
    Jm: float
    k1: float
    n: float
    Jpl: float
    k2: float
    ks: float
    T_preload: float
    model: str
    T_coulomb: float
    T_static: float
    w_stribeck: float
    karnopp_band: float
    lugre_sigma0: float
    lugre_sigma1: float
    th_min: float
    th_max: float
    k_stop: float
    c_stop: float
    v_max: float
    sensor: SensorParams = field(default_factory=SensorParams)
    airpath: AirPathGeometry = DEFAULT_GEOMETRY
    name: str = "unnamed"
    source: str = ""
    provenance: dict[str, str] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        for sec, fields in _SECTIONS.items():
            for fname, _unit, kind, _doc in fields:
                value = getattr(self, fname)
                label = f"[{sec}] {fname}"
                if kind == "str":
                    if value not in FRICTION_MODELS:
                        raise ParameterError(
                            f"{label}: unknown friction model {value!r}; "
                            f"choose one of {', '.join(FRICTION_MODELS)}"
                        )
                    continue
                if fname == "w_stribeck" and value == math.inf:
                    continue
                _check(label, value, positive=kind == "pos", nonneg=kind == "nonneg")
        if not isinstance(self.sensor, SensorParams):
            raise ParameterError("[sensor]: expected SensorParams")
        if not isinstance(self.airpath, AirPathGeometry):
            raise ParameterError("[airpath]: expected AirPathGeometry")
        if not self.th_max > self.th_min:
            raise ParameterError("[stops] th_max: must be above th_min")
        if self.T_static < self.T_coulomb:
            raise ParameterError(
                f"[friction] T_static: must be >= T_coulomb ({self.T_coulomb}), got {self.T_static}"
            )
        if self.T_static >= self.T_preload and self.model != "none":
            warnings.warn(
                f"[friction] T_static = {self.T_static} N m is not below the spring pre-load "
                f"T_preload = {self.T_preload} N m: the unpowered valve would not return open "
                "(limp-home)",
                LimpHomeWarning,
                stacklevel=3,
            )

    # ---- lumped plate-side quantities -------------------------------------------------
    @property
    def Kt(self) -> float:
        """Torque constant referred to the plate, n kt [N m/A]."""
        return self.n * self.kt

    @property
    def Ke(self) -> float:
        """Back-emf constant referred to the plate, n ke [V s/rad]."""
        return self.n * self.ke

    @property
    def Jx(self) -> float:
        """Lumped inertia at the plate, n^2 Jm + Jpl [kg m^2]."""
        return self.n**2 * self.Jm + self.Jpl

    @property
    def kv(self) -> float:
        """Lumped viscous friction at the plate, n^2 k1 + k2 [N m s/rad]."""
        return self.n**2 * self.k1 + self.k2

    @property
    def th0(self) -> float:
        """Spring pre-load angle T_preload / ks [rad]."""
        return self.T_preload / self.ks

    def lumped(self) -> dict[str, float]:
        """The lumped plate-side values under their shared names (:data:`LUMPED_NAMES`)."""
        return {k: float(getattr(self, k)) for k in LUMPED_NAMES}

    def with_lumped(self, **values: float) -> ThrottleParams:
        """A copy with some lumped values changed, keeping the motor/plate split ratios.

        ``Kt``/``Ke`` change the motor constants at the same gear ratio; ``Jx``/``kv`` scale
        the motor and plate parts by the same factor. Other names set the field directly.
        """
        changes: dict[str, Any] = {}  # field name -> float, for dataclasses.replace
        for key, value in values.items():
            if key not in LUMPED_NAMES:
                raise ParameterError(f"{key}: not a lumped parameter ({', '.join(LUMPED_NAMES)})")
            _check(key, value, positive=key in ("Ra", "La", "Kt", "Ke", "Jx", "ks"))
            if key == "Kt":
                changes["kt"] = value / self.n
            elif key == "Ke":
                changes["ke"] = value / self.n
            elif key in ("Jx", "kv"):
                old = getattr(self, key)
                a, b = ("Jm", "Jpl") if key == "Jx" else ("k1", "k2")
                if old == 0.0:
                    changes[b] = value
                else:
                    scale = value / old
                    changes[a] = getattr(self, a) * scale
                    changes[b] = getattr(self, b) * scale
            else:
                changes[key] = value
        return dataclasses.replace(self, **changes)

    def replace(self, **changes: Any) -> ThrottleParams:
        """A validated copy with physical fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def to_toml(self) -> str:
        """This set as a TOML document that :func:`load_params` reads back unchanged."""
        return dumps_toml(self)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    # TOML basic string (UTF-8); JSON escapes the C0 controls, TOML also forbids raw DEL
    return json.dumps(str(value), ensure_ascii=False).replace("\x7f", "\\u007f")


def dumps_toml(params: ThrottleParams) -> str:
    """Serialise a parameter set to TOML (units as comments, provenance kept)."""
    lines = [
        "# throttlelab parameter set (SI units). Load with --params FILE.",
        "[meta]",
        f"name = {_toml_value(params.name)}",
        f"source = {_toml_value(params.source)}",
    ]
    for sec, fields in _SECTIONS.items():
        lines += ["", f"[{sec}]"]
        for fname, unit, _kind, doc in fields:
            lines.append(f"{fname} = {_toml_value(getattr(params, fname))}  # [{unit}] {doc}")
    lines += ["", "[sensor]"]
    for fname, unit, _kind, doc in _SENSOR_FIELDS:
        lines.append(f"{fname} = {_toml_value(getattr(params.sensor, fname))}  # [{unit}] {doc}")
    lines += ["", "[airpath]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in params.airpath.to_mapping().items()]
    if params.provenance:
        lines += ["", "[provenance]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in params.provenance.items()]
    return "\n".join(lines) + "\n"


def _from_document(doc: dict[str, Any], origin: str) -> ThrottleParams:
    known = set(_SECTIONS) | {"meta", "sensor", "airpath", "provenance"}
    for sec, table in doc.items():
        if sec not in known:
            raise ParameterError(f"{origin}: unknown section [{sec}]")
        if not isinstance(table, dict):
            raise ParameterError(f"{origin}: [{sec}] must be a table of key = value lines")
        for key, value in table.items():
            if isinstance(value, int) and not isinstance(value, bool) and abs(value) > _BIG_INT:
                raise ParameterError(f"{origin}: [{sec}] {key}: number too large ({_short(value)})")
            if sec not in ("meta", "provenance") and isinstance(value, dict | list):
                kind = "table" if isinstance(value, dict) else "list"
                raise ParameterError(f"{origin}: [{sec}] {key}: expected a number, got a {kind}")
    kwargs: dict[str, Any] = {}
    for sec, fields in _SECTIONS.items():
        table = doc.get(sec)
        if not isinstance(table, dict):
            raise ParameterError(f"{origin}: missing section [{sec}]")
        names = {f[0] for f in fields}
        for key in table:
            if key not in names:
                raise ParameterError(f"{origin}: [{sec}] {key}: unknown field")
        for fname in names:
            if fname not in table:
                raise ParameterError(f"{origin}: [{sec}] {fname}: missing")
            kwargs[fname] = table[fname]
    sensor_tab = doc.get("sensor", {})
    sensor_names = {f[0] for f in _SENSOR_FIELDS}
    for key in sensor_tab:
        if key not in sensor_names:
            raise ParameterError(f"{origin}: [sensor] {key}: unknown field")
    meta = doc.get("meta", {})
    prov = doc.get("provenance", {})
    if not all(isinstance(v, str) for v in prov.values()):
        raise ParameterError(f"{origin}: [provenance]: values must be strings")
    try:
        airpath = doc.get("airpath")
        geometry = DEFAULT_GEOMETRY if airpath is None else AirPathGeometry.from_mapping(airpath)
    except (ValueError, TypeError, OverflowError) as exc:
        raise ParameterError(f"{origin}: [airpath] {exc}") from None
    try:
        return ThrottleParams(
            **kwargs,
            sensor=SensorParams(**sensor_tab),
            airpath=geometry,
            name=str(meta.get("name", "unnamed")),
            source=str(meta.get("source", "")),
            provenance=dict(prov),
        )
    except ParameterError as exc:
        raise ParameterError(f"{origin}: {exc}") from None


def load_params(path: str | Path | None = None) -> ThrottleParams:
    """Load a parameter set from a TOML file (``None``: the built-in default DV-E5 set).

    Raises
    ------
    ParameterError
        Unreadable or malformed file, unknown/missing section or field, a non-numeric,
        non-finite or non-physical value; the message names the file and the field.
    """
    if path is None:
        text = resources.files("throttlelab").joinpath("data", "default.toml").read_text()
        origin = "default.toml"
    else:
        from .fileio import InputFileError, read_input_text

        origin = str(path)
        try:
            text = read_input_text(path, what="parameter file", expected="TOML")
        except InputFileError as exc:
            raise ParameterError(str(exc)) from None
    try:
        doc = tomllib.loads(text.removeprefix("\ufeff"))  # a byte-order mark, as for CSV
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{origin}: not valid TOML ({exc})") from None
    params = _from_document(doc, origin)
    check_params(
        params,
        origin=origin,
        airpath_given=isinstance(doc.get("airpath"), dict) and "theta_closed_rad" in doc["airpath"],
    )
    return params


def check_params(params: ThrottleParams, *, origin: str = "", airpath_given: bool = True) -> None:
    """Check a user-supplied set against the plausible ranges (``docs/inputs.md``).

    :func:`load_params` calls it on every file; call it on a set built in code before
    trusting it. The constructor's own checks (type, finiteness, sign) are not repeated.

    Parameters
    ----------
    params : ThrottleParams
    origin : str, keyword-only
        The file (or label) the set came from, put in front of every message.
    airpath_given : bool, keyword-only
        Whether the air-path closed angle was given by the user or is the default (the
        warning about a closed angle that disagrees with ``th_max`` says which).

    Raises
    ------
    ParameterError
        The first value outside its error range, naming section and field.

    Warns
    -----
    ImplausibleParameterWarning
        For each value outside its usual range (and a supply too weak to close the valve).
    """
    from .param_limits import ImplausibleParameterWarning, plausibility_problems

    prefix = f"{origin}: " if origin else ""
    errors, notes = plausibility_problems(
        params, sections=_FIELD_SECTION, airpath_given=airpath_given
    )
    if errors:
        raise ParameterError(prefix + errors[0])
    for text in notes:
        warnings.warn(prefix + text, ImplausibleParameterWarning, stacklevel=3)


def default_params() -> ThrottleParams:
    """The built-in default throttle (Bosch DV-E5 lumped values; see ``data/default.toml``)."""
    return load_params(None)


assert set(_FIELD_SECTION) == {f.name for f in dataclasses.fields(ThrottleParams)} - {
    "sensor",
    "airpath",
    "name",
    "source",
    "provenance",
}
