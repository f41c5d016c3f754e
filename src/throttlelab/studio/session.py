"""A studio session as a TOML file: what the page shows, handed to a colleague or the CLI.

A session holds the design being tuned (controller and the specification fields set), the
active valve (the built-in set, an uploaded or edited one, or a fit: its whole parameter
set, embedded), the plotted scenario, the Monte Carlo settings and the pinned designs::

    # throttlelab studio session
    [session]
    version = 1
    controller = "lsf-i"
    scenario = "step"
    seed = 1
    sigma = 0.1
    runs = 200
    friction = "karnopp"         # the runs' friction law (simulate --friction); absent: the set's
    fit_friction = "auto"        # the fit's (identify --friction); absent: the initial set's
    valve_origin = "fitted to steps.csv"

    [spec]                       # DesignSpec fields set in the page; absent: the default
    settling_time_s = 0.2
    pole_ratio = 3.5
    poles = ["-60.0", "-50.0-20.0j", "-50.0+20.0j", "-1200.0"]   # custom poles [rad/s]

    [[pins]]                     # at most 4
    controller = "pi"
    spec = {settling_time_s = 0.4}
    friction = "lugre"           # the law the pin was made with; absent: the set's

    [valve.meta]                 # the parameter set, as a --params file but one level down
    name = "DV-E5"
    ...

The studio saves it (Export tab) and loads it (an upload, or ``throttlelab studio
--session FILE``); ``throttlelab design|simulate|margins|codegen --session FILE`` takes the
controller, the specification and the valve from it, so that the command gives the page's
gains. An option given beside ``--session`` overrides the session's value (the command
line is explicit; ``docs/studio.md``). The page also keeps its session in its address
(:func:`to_token`, :func:`from_token`: the same TOML, compressed), so that a reload
brings it back.

``poles`` (the pole-placement controllers only) is the design's custom pole set
(``DesignSpec.poles_rad_s``, ``--poles``), each pole a string in Python's complex syntax
(:func:`~throttlelab.controllers.format_poles`, read back exactly); in the design state's
values it is the field ``poles_rad_s`` (a tuple of complex).

Every key is checked as the page and the CLI check their inputs (:func:`parse_session`):
an unknown key, a wrong type or a value outside the CLI option's range is one
``ValueError`` naming the file and the key; nothing is applied. ``controller_id``, the old
name of ``controller`` (``[session]``, ``[[pins]]``), is still read, never written.
"""

from __future__ import annotations

import base64
import tomllib
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..params import ParameterError, ThrottleParams, _from_document, check_params, default_params
from .inputs import CONTROLS, check_runs, check_sigma
from .state import (
    FIT_FRICTION_LAWS,
    MAX_PINS,
    SCENARIO_NAMES,
    SIM_FRICTION_LAWS,
    DesignState,
    check_friction,
    controller_ids,
)

__all__ = [
    "SESSION_VERSION",
    "Session",
    "SessionError",
    "dumps_session",
    "from_token",
    "is_default",
    "load_session",
    "parse_session",
    "restore",
    "session_of",
    "to_token",
]

#: the format's version (``[session] version``)
SESSION_VERSION = 1
#: the keys of ``[session]`` and their types
_SESSION_KEYS = {
    "version": int,
    "controller": str,
    "scenario": str,
    "seed": int,
    "sigma": float,
    "runs": int,
    "valve_origin": str,
    "friction": str,
    "fit_friction": str,
}
#: the old name of the controller key (``[session]`` and ``[[pins]]``), still read
OLD_CONTROLLER_KEY = "controller_id"
_TOP_KEYS = ("session", "spec", "pins", "valve")
#: largest seed (``--seed``'s range)
_MAX_SEED = 2**32 - 1
#: the ``[spec]`` key of the custom poles and the DesignSpec field it stands for
POLES_KEY, POLES_FIELD = "poles", "poles_rad_s"


class SessionError(ValueError):
    """A session file or token that cannot be used (the message names file and key)."""


@dataclass(frozen=True)
class Session:
    """The state of a studio session.

    Attributes
    ----------
    design : DesignState
        Controller id and the specification fields set (SI units).
    params : ThrottleParams or None
        The valve (None: the built-in DV-E5 set).
    valve_origin : str
        Where the valve came from, as the page says it ("fitted to steps.csv").
    scenario : str
        The plotted scenario.
    seed : int
        Noise seed of the runs.
    sigma : float
        Monte Carlo relative standard deviation.
    runs : int
        Monte Carlo runs of the envelope.
    pins : tuple of DesignState
        The pinned designs (recomputed on the session's valve when loaded), each with the
        friction law it was made with (``DesignState.friction``, as ``design``'s).
    fit_friction : str or None
        The friction law the fit of uploaded logs uses (``identify --friction``; None: the
        initial set's own).
    """

    design: DesignState
    params: ThrottleParams | None = None
    valve_origin: str = ""
    scenario: str = "step"
    seed: int = 1
    sigma: float = 0.1
    runs: int = 200
    pins: tuple[DesignState, ...] = field(default_factory=tuple)
    fit_friction: str | None = None


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    import json

    return json.dumps(str(v), ensure_ascii=False)


def _spec_item(key: str, value: Any) -> str:
    """``key = value`` of a spec field (the custom poles as an array of strings)."""
    if key == POLES_FIELD:
        from ..controllers import format_pole

        return f"{POLES_KEY} = [{', '.join(_value(format_pole(p)) for p in value)}]"
    return f"{key} = {_value(float(value))}"


def _spec_table(values: dict[str, Any]) -> str:
    return "{" + ", ".join(_spec_item(k, v) for k, v in sorted(values.items())) + "}"


def dumps_session(session: Session) -> str:
    """The session as TOML text (:func:`parse_session` reads it back equal)."""
    lines = [
        "# throttlelab studio session: throttlelab studio --session FILE, or",
        "# throttlelab design|simulate|margins|codegen --session FILE",
        "[session]",
        f"version = {SESSION_VERSION}",
        f"controller = {_value(session.design.controller)}",
        f"scenario = {_value(session.scenario)}",
        f"seed = {session.seed}",
        f"sigma = {_value(float(session.sigma))}",
        f"runs = {session.runs}",
    ]
    if session.design.friction:
        lines.append(f"friction = {_value(session.design.friction)}")
    if session.fit_friction:
        lines.append(f"fit_friction = {_value(session.fit_friction)}")
    if session.params is not None:
        lines.append(f"valve_origin = {_value(session.valve_origin)}")
    lines += ["", "[spec]"]
    lines += [_spec_item(k, v) for k, v in sorted(session.design.values.items())]
    for pin in session.pins:
        lines += [
            "",
            "[[pins]]",
            f"controller = {_value(pin.controller)}",
            f"spec = {_spec_table(pin.values)}",
        ]
        if pin.friction:
            lines.append(f"friction = {_value(pin.friction)}")
    if session.params is not None:
        for line in session.params.to_toml().splitlines():
            if line.startswith("[") and line.endswith("]"):
                lines += ["", f"[valve.{line[1:-1]}]"]
            elif line and not line.startswith("#"):
                lines.append(line)
    return "\n".join(lines) + "\n"


def _type_ok(value: Any, kind: type) -> bool:
    if kind is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, kind)


def _poles(where: str, value: Any) -> tuple[complex, ...]:
    """The ``poles`` of a spec table: an array of strings in Python's complex syntax."""
    from ..controllers import DesignError, parse_poles

    if not isinstance(value, list) or not all(isinstance(p, str) for p in value):
        raise SessionError(
            f'{where}: expected an array of strings ("-60.0", "-50.0+20.0j"), got {value!r}'
        )
    try:
        return parse_poles(",".join(value), name=where)
    except DesignError as exc:
        raise SessionError(str(exc)) from None


def _spec(where: str, table: Any) -> dict[str, Any]:
    """A ``[spec]`` table checked as the page's fields (the CLI's ranges); ``poles`` as
    the field ``poles_rad_s``."""
    if not isinstance(table, dict):
        raise SessionError(f"{where}: must be a table of field = number")
    out: dict[str, Any] = {}
    for key, value in table.items():
        if key == POLES_KEY:
            out[POLES_FIELD] = _poles(f"{where}.{key}", value)
            continue
        if key not in CONTROLS:
            raise SessionError(f"{where}.{key}: unknown field; known: {', '.join(CONTROLS)}")
        if not _type_ok(value, float):
            raise SessionError(f"{where}.{key}: expected a number, got {value!r}")
        why = CONTROLS[key].check(value)
        if why:
            raise SessionError(f"{where}.{why}")
        out[key] = float(value)
    return out


def _law(where: str, value: Any, laws: tuple[str, ...]) -> str | None:
    """A friction law key checked against ``laws`` (absent: None)."""
    if value is None:
        return None
    try:
        return check_friction(value, laws, field_name=where)
    except ValueError as exc:
        raise SessionError(str(exc)) from None


def _controller(where: str, value: Any) -> str:
    ids = controller_ids()
    if not isinstance(value, str) or value not in ids:
        raise SessionError(f"{where}: unknown controller {value!r}; known: {', '.join(ids)}")
    return value


def _pole_owner(where: str, cid: str, values: dict[str, Any]) -> dict[str, Any]:
    """``values`` unchanged, if its custom poles (if any) belong to a controller that
    places them."""
    from ..controllers import accepts_poles

    if POLES_FIELD in values and not accepts_poles(cid):
        raise SessionError(
            f"{where}.{POLES_KEY}: {cid} does not place its closed-loop poles "
            "explicitly; only the pole-placement controllers take poles"
        )
    return values


def _old_controller_key(where: str, table: dict[str, Any]) -> dict[str, Any]:
    """``table`` with its ``controller_id`` (the key's old name, in files written by hand
    or by code of before the rename) as ``controller``; both given and different: refused."""
    if OLD_CONTROLLER_KEY not in table:
        return table
    out = dict(table)
    old = out.pop(OLD_CONTROLLER_KEY)
    if "controller" in out and out["controller"] != old:
        raise SessionError(
            f"{where}.controller: {out['controller']!r} and its old name "
            f"{OLD_CONTROLLER_KEY} {old!r} given, different"
        )
    out["controller"] = old
    return out


def parse_session(text: str, *, origin: str) -> Session:
    """Read and check a session's TOML text; ``origin`` names it in every message.

    Raises
    ------
    SessionError
        Not TOML; an unknown key or section; a missing controller; a wrong type; a value
        outside the accepted range (the CLI option's, the page's run cap, at most
        :data:`~.state.MAX_PINS` pins); a valve that ``--params`` would refuse.
    """
    try:
        doc = tomllib.loads(text.removeprefix("\ufeff"))
    except tomllib.TOMLDecodeError as exc:
        raise SessionError(f"{origin}: not valid TOML ({exc})") from None
    for key in doc:
        if key not in _TOP_KEYS:
            raise SessionError(f"{origin}: unknown key {key!r}; known: {', '.join(_TOP_KEYS)}")
    head = doc.get("session")
    if not isinstance(head, dict):
        raise SessionError(f"{origin}: missing table [session] (with its controller)")
    head = _old_controller_key(f"{origin}: session", head)
    for key, value in head.items():
        if key not in _SESSION_KEYS:
            raise SessionError(
                f"{origin}: session.{key}: unknown key; known: {', '.join(_SESSION_KEYS)}"
            )
        if not _type_ok(value, _SESSION_KEYS[key]):
            raise SessionError(
                f"{origin}: session.{key}: expected {_SESSION_KEYS[key].__name__}, got {value!r}"
            )
    version = head.get("version", SESSION_VERSION)
    if version != SESSION_VERSION:
        raise SessionError(
            f"{origin}: session.version: {version} is not a version this "
            f"throttlelab reads ({SESSION_VERSION})"
        )
    if "controller" not in head:
        raise SessionError(f"{origin}: session.controller: missing")
    cid = _controller(f"{origin}: session.controller", head["controller"])
    scenario = head.get("scenario", "step")
    if scenario not in SCENARIO_NAMES:
        raise SessionError(
            f"{origin}: session.scenario: unknown scenario {scenario!r}; "
            f"known: {', '.join(SCENARIO_NAMES)}"
        )
    seed = head.get("seed", 1)
    if not 0 <= seed <= _MAX_SEED:
        raise SessionError(f"{origin}: session.seed: {seed} is outside 0 .. {_MAX_SEED}")
    sigma, why = check_sigma(head.get("sigma", 0.1))
    runs, why_n = check_runs(head.get("runs", 200))
    for why_ in (why, why_n):
        if why_:
            raise SessionError(f"{origin}: session.{why_}")
    assert sigma is not None and runs is not None  # accepted: both are numbers
    values = _pole_owner(f"{origin}: spec", cid, _spec(f"{origin}: spec", doc.get("spec", {})))
    pins_doc = doc.get("pins", [])
    if not isinstance(pins_doc, list) or not all(isinstance(p, dict) for p in pins_doc):
        raise SessionError(f"{origin}: pins: must be [[pins]] tables")
    if len(pins_doc) > MAX_PINS:
        raise SessionError(f"{origin}: pins: {len(pins_doc)} pins, at most {MAX_PINS}")
    pins = []
    for k, p in enumerate(pins_doc, start=1):
        where = f"{origin}: pins[{k}]"
        for key in p:
            if key not in ("controller", "spec", "friction", OLD_CONTROLLER_KEY):
                raise SessionError(f"{where}.{key}: unknown key; known: controller, spec, friction")
        p = _old_controller_key(where, p)
        if "controller" not in p:
            raise SessionError(f"{where}.controller: missing")
        pin_id = _controller(f"{where}.controller", p["controller"])
        pins.append(
            DesignState(
                pin_id,
                _pole_owner(f"{where}.spec", pin_id, _spec(f"{where}.spec", p.get("spec", {}))),
                _law(f"{where}.friction", p.get("friction"), SIM_FRICTION_LAWS),
            )
        )
    params = None
    if "valve" in doc:
        if not isinstance(doc["valve"], dict):
            raise SessionError(f"{origin}: valve: must be tables [valve.meta], [valve.*]")
        try:
            params = _from_document(doc["valve"], f"{origin}: valve")
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # implausible is allowed, as for --params
                check_params(params, origin=f"{origin}: valve")
        except ParameterError as exc:
            raise SessionError(str(exc)) from None
    law = _law(f"{origin}: session.friction", head.get("friction"), SIM_FRICTION_LAWS)
    fit_law = _law(f"{origin}: session.fit_friction", head.get("fit_friction"), FIT_FRICTION_LAWS)
    design = DesignState(cid, values, law)
    try:
        design.spec()
    except ValueError as exc:
        raise SessionError(f"{origin}: spec: {exc}") from None
    return Session(
        design,
        params,
        head.get("valve_origin", "") if params else "",
        scenario,
        seed,
        float(sigma),
        int(runs),
        tuple(pins),
        fit_law,
    )


def load_session(path: str | Path) -> Session:
    """Read and check the session file ``path`` (:func:`parse_session`)."""
    from ..fileio import InputFileError, read_input_text

    try:
        text = read_input_text(path, what="session file", expected="TOML")
    except InputFileError as exc:
        raise SessionError(str(exc)) from None
    return parse_session(text, origin=str(path))


def to_token(session: Session) -> str:
    """The session as a short URL-safe text (its TOML, compressed; :func:`from_token`)."""
    raw = zlib.compress(dumps_session(session).encode("utf-8"), 9)
    return base64.urlsafe_b64encode(raw).decode("ascii").rstrip("=")


def from_token(token: str, *, origin: str = "the page's address") -> Session:
    """The session of :func:`to_token`'s text (``SessionError`` if it is not one)."""
    try:
        raw = base64.urlsafe_b64decode(token + "=" * (-len(token) % 4))
        text = zlib.decompressobj().decompress(raw, 1 << 20).decode("utf-8")
    except (ValueError, zlib.error, UnicodeDecodeError):
        raise SessionError(f"{origin}: not a studio session") from None
    return parse_session(text, origin=origin)


def is_default(params: ThrottleParams) -> bool:
    """Whether ``params`` is the built-in set (then a session does not embed it)."""
    return params.to_toml() == default_params().to_toml()


def session_of(state: Any) -> Session:
    """The session of a :class:`~.state.StudioState` (its valve embedded unless built in)."""
    params = None if is_default(state.params) else state.params
    return Session(
        state.design,
        params,
        state.params_origin if params else "",
        state.scenario,
        state.seed,
        float(state.sigma),
        int(state.n_runs),
        tuple(p.design for p in state.pins),
        getattr(state, "fit_friction", None),
    )


def restore(state: Any, session: Session, *, origin: str) -> None:
    """Make ``session`` the state of ``state`` (its pins are left to the caller, which
    computes their steps: :meth:`~.state.StudioState.add_pin`); ``origin`` names it."""
    if session.params is not None:
        state.set_params(session.params, origin=session.valve_origin or f"from {origin}")
    elif not is_default(state.params):
        state.set_params(default_params(), origin="built-in DV-E5")
    state.scenario, state.seed = session.scenario, session.seed
    state.sigma, state.n_runs = session.sigma, session.runs
    state.pins = []
    state.fit_friction = session.fit_friction
    state.select_controller(session.design.controller)
    state.set_friction(session.design.friction)
    for name, value in session.design.values.items():
        if name == POLES_FIELD:
            set_poles = getattr(state, "set_poles", None)
            if set_poles is None:
                raise SessionError(
                    f"{origin}: spec.{POLES_KEY}: this studio cannot show a "
                    "custom pole set; design it with --session on the CLI"
                )
            set_poles(value)
        else:
            state.set_field(name, value)
