"""The studio's session model: active parameters, design specification, pins, results.

Pure Python (no Panel, no Bokeh): the page (:mod:`.app`) only reads this model and calls
its methods, so everything the page does can be tested without a browser. A change of the
specification bumps a *generation* number per result channel; a result that comes back
from a worker with an older generation is dropped (:meth:`StudioState.accept`), so a slow
answer never overwrites a newer one.

The controls and their ranges come from the command line's table
(:data:`throttlelab.option_limits.OPTION_LIMITS`); a field is shown for a controller when
its design responds to it (``DesignRecord.tunables``), the sample time and the dither
always (every closed-loop kernel takes them).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from typing import Any

from ..controllers import REGISTRY, DesignError, DesignSpec
from ..params import FRICTION_MODELS, ThrottleParams, default_params
from .inputs import CONTROLS, Control, check_runs, check_sigma, tidy

__all__ = [
    "CONTROLS",
    "FIT_FRICTION_LAWS",
    "SIM_FRICTION_LAWS",
    "MAX_PINS",
    "SCENARIO_NAMES",
    "Control",
    "DesignState",
    "Pin",
    "StudioState",
    "applicable_fields",
    "check_friction",
    "controller_ids",
    "error_field",
]

#: most pinned designs overlaid at once
MAX_PINS = 4
#: scenarios offered in the page (the flow cycle needs an air path: left to the CLI)
SCENARIO_NAMES = (
    "step",
    "small-step",
    "pulse",
    "ramp",
    "drive-cycle",
    "spring-failure",
    "disturbance",
    "noise",
    "wire-break",
)

#: friction laws the simulation offers (``simulate --friction``); None: the set's own
SIM_FRICTION_LAWS = FRICTION_MODELS
#: friction laws the fit offers (``identify --friction``); None: the initial set's own
FIT_FRICTION_LAWS = ("stick-slip", "karnopp", "lugre", "auto")


def check_friction(law: Any, laws: tuple[str, ...], *, field_name: str = "friction") -> str | None:
    """``law`` checked against ``laws``: None or ``""`` (the set's own law) or one of them.

    Raises ``ValueError`` naming ``field_name`` and the choices otherwise.
    """
    if law is None or law == "":
        return None
    if not isinstance(law, str) or law not in laws:
        raise ValueError(
            f"{field_name}: unknown friction law {law!r}; choose one of {', '.join(laws)}"
        )
    return law


#: where the design record keeps the value a field takes when the spec leaves it None
_EFFECTIVE = {
    "pole_ratio": ("pole_ratio", "filter_ratio"),
    "observer_settling_time_s": ("observer_settling_time_s",),
    "boundary_layer": ("boundary_layer [rad]",),
    "switching_gain_V": ("K_max [V/s]", "K [V]"),
}


def controller_ids() -> tuple[str, ...]:
    """The closed-loop controller ids of the registry (17), in the comparison's order."""
    return tuple(c.id for c in REGISTRY.values() if c.closed_loop)


def applicable_fields(tunables: tuple[str, ...]) -> tuple[str, ...]:
    """The controls shown for a design with these ``tunables`` (settling and sample time,
    the tunables, the dither), in the order of :data:`CONTROLS`."""
    shown = {"settling_time_s", "sample_time_s", "dither_amplitude_V", "dither_frequency_Hz"}
    return tuple(f for f in CONTROLS if f in shown or f in tunables)


_FIELD_RE = re.compile(r"^\s*([a-z_A-Z]+)\s*:")


def error_field(message: str) -> str:
    """The control a design error names (its ``field:`` prefix); ``settling_time_s`` when it
    names none (the specification as a whole)."""
    m = _FIELD_RE.match(message)
    return m.group(1) if m and m.group(1) in CONTROLS else "settling_time_s"


@dataclass(frozen=True)
class DesignState:
    """The design being tuned: controller id and the specification fields set explicitly.

    Attributes
    ----------
    controller : str
        The controller's registry id.
    values : dict of str to float
        ``DesignSpec`` fields the user set; absent fields take the controller's default
        (settling time: the registry's ``default_settling_time_s``).
    friction : str or None
        The friction law the runs are simulated with (``SimOptions(friction=...)``, one of
        :data:`SIM_FRICTION_LAWS`); None: the parameter set's own. The design itself does
        not depend on it; a pin keeps the law it was made with.
    """

    controller: str
    values: dict[str, Any] = field(default_factory=dict)  # floats; poles_rad_s: a tuple
    friction: str | None = None

    @property
    def controller_id(self) -> str:
        """The old name of :attr:`controller` (read-only; kept for code written before it)."""
        return self.controller

    def spec_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :class:`DesignSpec` (settling and sample time always set)."""
        info = REGISTRY[self.controller]
        out = {"settling_time_s": info.default_settling_time_s, "sample_time_s": 1e-3}
        out.update(self.values)
        return out

    def spec(self) -> DesignSpec:
        """The specification (``DesignError`` naming the field if it is invalid)."""
        return DesignSpec(**self.spec_kwargs())

    def label(self) -> str:
        """Short text for legends and pins, e.g. ``pi Ts=0.4 s``."""
        kw = self.spec_kwargs()
        extra = "".join(
            f" {CONTROLS[k].label}={v:g}"
            for k, v in sorted(self.values.items())
            if k in CONTROLS and k not in ("settling_time_s", "sample_time_s")
        )
        extra += " custom poles" if "poles_rad_s" in self.values else ""
        law = f" friction={self.friction}" if self.friction else ""
        return f"{self.controller} Ts={kw['settling_time_s']:g} s{extra}{law}"


@dataclass(frozen=True)
class Pin:
    """A pinned design and its results, overlaid on the live views.

    Attributes
    ----------
    key : int
        Unique number of the pin in the session (two pins of the same id coexist).
    design : DesignState
    step : Any
        The :class:`~throttlelab.studio.compute.StepOutcome` of the design.
    extra : dict of str to float
        The worn-valve limit cycles of the design (``limit_cycle_mrad``,
        ``limit_cycle_dither_mrad`` [mrad]) from its robustness result.
    """

    key: int
    design: DesignState
    step: Any
    extra: dict[str, float] = field(default_factory=dict)

    @property
    def measures(self) -> dict[str, float]:
        """The step measures with the limit cycles of the design (``extra``, once known)."""
        return {**self.step.measures, **self.extra}

    @property
    def label(self) -> str:
        """``#key id Ts=...``."""
        return f"#{self.key} {self.design.label()}"


class StudioState:
    """One studio session: what is active, what was computed, what is pinned.

    Parameters
    ----------
    params : ThrottleParams, optional
        The active parameter set (default DV-E5).
    params_file : str, optional
        The file it came from (for the CLI command; None: the built-in set or edited in
        the page, then written as ``studio_params.toml`` by the export).
    """

    CHANNELS = ("step", "robustness", "envelope", "tolerated", "identify", "report")

    def __init__(self, params: ThrottleParams | None = None, *, params_file: str | None = None):
        self.params = params or default_params()
        self.params_file = params_file
        self.params_origin = params_file or "built-in DV-E5"
        self.design = DesignState("pi")
        self.scenario = "step"
        self.sigma = 0.1
        self.n_runs = 200
        self.seed = 1
        #: the friction law the fit of uploaded logs uses (``identify --friction``; None:
        #: the initial set's own)
        self.fit_friction: str | None = None
        self.errors: dict[str, str] = {}
        #: refused inputs by field (``runs`` and ``sigma`` for the Monte Carlo settings)
        self.refused: dict[str, str] = {}
        #: what the last change was: a control's field, ``controller`` or ``params``
        self.cause = "controller"
        #: the last valid design step: what the plots show while the design is not valid
        self.last_valid: Any = None
        self.last_valid_label = ""
        #: the parameter set :attr:`last_valid` was designed on
        self.last_valid_params: ThrottleParams | None = None
        self.results: dict[str, Any] = {}
        self.pins: list[Pin] = []
        self.messages: list[str] = []
        self._generation = dict.fromkeys(self.CHANNELS, 0)
        self._pin_counter = 0

    # ------------------------------------------------------------------ changes
    def select_controller(self, controller_id: str) -> dict[str, str]:
        """Make ``controller_id`` active with its default specification."""
        if controller_id not in controller_ids():
            raise ValueError(
                f"controller: unknown id {controller_id!r}; known: {', '.join(controller_ids())}"
            )
        self.design = DesignState(controller_id, friction=self.design.friction)
        self.refused = {k: v for k, v in self.refused.items() if k not in CONTROLS}
        self.cause = "controller"
        return self._changed()

    def set_field(self, name: str, value: float | None) -> dict[str, str]:
        """Set (or, with None, reset to the default) one specification field.

        Returns the errors by field (empty when the specification is valid); an invalid
        value is kept so that the page shows it beside its message.
        """
        if name not in CONTROLS:
            raise ValueError(f"field: unknown design field {name!r}")
        values = dict(self.design.values)
        if value is None:
            values.pop(name, None)
        else:
            values[name] = float(value)
        self.design = replace(self.design, values=values)
        self.cause = name
        return self._changed()

    def set_poles(self, poles) -> dict[str, str]:
        """The design's custom pole set [rad/s] (None: its own again), as a field
        (:func:`~.custom_poles.set_poles`)."""
        from .custom_poles import set_poles

        return set_poles(self, poles)

    def set_friction(self, law: str | None) -> dict[str, str]:
        """Simulate the runs (plotted, measures, envelope) with friction law ``law`` (None
        or ``""``: the parameter set's own); the errors by field, as :meth:`set_field`.

        A law that is not one of :data:`SIM_FRICTION_LAWS` is refused (``ValueError``
        naming ``friction``) and changes nothing.
        """
        law = check_friction(law, SIM_FRICTION_LAWS)
        self.refused.pop("friction", None)
        self.design = replace(self.design, friction=law)
        self.cause = "friction"
        return self._changed()

    def set_fit_friction(self, law: str | None) -> None:
        """The friction law of the next fit (:data:`FIT_FRICTION_LAWS`; None: the initial
        set's own), as ``identify --friction``; ``ValueError`` naming ``fit_friction``."""
        self.fit_friction = check_friction(law, FIT_FRICTION_LAWS, field_name="fit_friction")

    def enter(self, name: str, value: Any) -> str | None:
        """A value typed or stepped in the field ``name``: the reason it is refused, or None.

        A refused value (empty, not a number, outside the CLI option's range) leaves the
        design as it is and is kept in :attr:`refused` (shown beside the field); an
        accepted one is rounded (:func:`~.inputs.tidy`) and set (:meth:`set_field`).
        """
        if name not in CONTROLS:
            raise ValueError(f"field: unknown design field {name!r}")
        why = CONTROLS[name].check(value)
        if why:
            self.refused[name] = why
            return why
        self.refused.pop(name, None)
        self.set_field(name, tidy(value))
        return None

    def enter_monte_carlo(self, *, sigma: Any, runs: Any) -> dict[str, str]:
        """The Monte Carlo settings as typed: refusals by ``sigma``/``runs`` (empty: both
        accepted and in force, the envelope's channel bumped)."""
        s, why_s = check_sigma(sigma)
        n, why_n = check_runs(runs)
        for key, why in (("sigma", why_s), ("runs", why_n)):
            if why:
                self.refused[key] = why
            else:
                self.refused.pop(key, None)
        if why_s or why_n:
            return {k: v for k, v in (("sigma", why_s), ("runs", why_n)) if v}
        assert s is not None and n is not None  # accepted: both are numbers
        if (s, n) != (self.sigma, self.n_runs):
            self.sigma, self.n_runs = s, n
            self.results.pop("envelope", None)
            self.bump("envelope")
        return {}

    def stale_reason(self) -> str | None:
        """Why the shown results are not those of the current design (None: they are).

        The design error of the current specification, the plots then showing
        :attr:`last_valid`.
        """
        if self.errors:
            return next(iter(self.errors.values()))
        return None

    def set_scenario(self, name: str) -> None:
        """Choose the plotted scenario (the measures stay those of the design step)."""
        if name not in SCENARIO_NAMES:
            raise ValueError(f"scenario: unknown name {name!r}; known: {', '.join(SCENARIO_NAMES)}")
        self.scenario = name
        self.bump("step")

    def set_params(self, params: ThrottleParams, *, origin: str, file: str | None = None) -> None:
        """Make ``params`` the active set (uploaded, edited or fitted); results recomputed."""
        self.params = params
        self.params_origin = origin
        self.params_file = file
        self.results.clear()  # the pins keep the results of the set they were pinned on
        self.cause = "params"
        self._changed()

    def validate(self) -> dict[str, str]:
        """Check the specification as the CLI does (ranges, Nyquist, supply); errors by field.

        A custom pole set that needs more than the supply on the design step
        (:func:`~throttlelab.controllers.common.check_supply_poles`, as ``design --poles``
        refuses it) is an error under ``poles_rad_s``.
        """
        errors: dict[str, str] = {}
        kw = self.design.spec_kwargs()
        for name, value in self.design.values.items():
            message = CONTROLS[name].check(value) if name in CONTROLS else None  # poles: spec
            if message:
                errors[name] = message
        if not errors:
            h, freq = kw["sample_time_s"], kw.get("dither_frequency_Hz", 0.0)
            if freq and freq >= 0.5 / h:
                errors["dither_frequency_Hz"] = (
                    f"dither_frequency_Hz: {freq:g} Hz is not below "
                    f"the Nyquist limit {0.5 / h:g} Hz"
                )
            amp = kw.get("dither_amplitude_V", 0.0)
            if amp > self.params.v_max:
                errors["dither_amplitude_V"] = (
                    f"dither_amplitude_V: {amp:g} V exceeds the supply v_max = "
                    f"{self.params.v_max:g} V"
                )
        if not errors:
            try:
                self.design.spec()
            except DesignError as exc:
                errors[error_field(str(exc))] = str(exc)
        poles = self.design.values.get("poles_rad_s")
        if not errors and poles is not None:  # the supply check a settling time gets
            from ..controllers.common import check_supply_poles

            try:
                check_supply_poles(self.params, poles)
            except DesignError as exc:
                errors["poles_rad_s"] = str(exc)
        return errors

    def _changed(self) -> dict[str, str]:
        self.errors = self._placed(self.validate())
        for channel in ("step", "robustness", "envelope", "tolerated"):
            self.bump(channel)
            if channel != "step":  # results of the design before: not this design's
                self.results.pop(channel, None)
        return self.errors

    def _placed(self, errors: dict[str, str]) -> dict[str, str]:
        """Design errors beside the field whose change caused them (a sample-time change
        that makes the pole ratio infeasible: beside the sample time), else beside the
        field they name."""
        if len(errors) == 1 and (self.cause in CONTROLS or self.cause == "friction"):
            return {self.cause: next(iter(errors.values()))}
        return errors

    # ------------------------------------------------------------------ results
    def bump(self, channel: str) -> int:
        """A new request on ``channel``: its generation number (older results are stale)."""
        self._generation[channel] += 1
        return self._generation[channel]

    def generation(self, channel: str) -> int:
        """The current generation of ``channel``."""
        return self._generation[channel]

    def accept(self, channel: str, generation: int, result: Any) -> bool:
        """Store ``result`` if it answers the newest request of ``channel``; False if stale.

        A step result that carries a design error (``result.error``) sets the inline
        message of the field whose change caused it (:attr:`cause`) instead; the plots keep
        :attr:`last_valid`, shown as not valid.
        """
        if generation != self._generation[channel]:
            return False
        error = getattr(result, "error", None)
        if error:
            if channel == "step":  # the design failed (margins failing leave it valid)
                self.errors = self._placed({error_field(error): error})
            self.results.pop(channel, None)
            return True
        if channel == "step":
            self.errors = {}
            self.last_valid = result
            self.last_valid_params = self.params
            self.last_valid_label = f"{self.design.label()} ({self.params_origin})"
        if channel == "robustness":
            extra = {
                "limit_cycle_mrad": result.limit_cycle_mrad,
                "limit_cycle_dither_mrad": result.limit_cycle_dither_mrad,
            }
            self.pins = [
                replace(p, extra=extra) if not p.extra and self._is_current(p.design, p.step) else p
                for p in self.pins
            ]
        self.results[channel] = result
        return True

    def _is_current(self, design: DesignState, step: Any) -> bool:
        return (
            design == self.design
            and step.controller == design.controller
            and step.spec == design.spec_kwargs()
            and getattr(step, "friction", None) == design.friction
        )

    def effective_value(self, name: str) -> float | None:
        """The value ``name`` takes in the current design: set explicitly, the spec default,
        or what the last design record says the controller chose (None if unknown)."""
        if name in self.design.values:
            return self.design.values[name]
        kw = self.design.spec_kwargs()
        if name in kw:
            return kw[name]
        if name in ("dither_amplitude_V", "dither_frequency_Hz"):
            return 0.0
        step = self.results.get("step")
        if step is not None and step.controller == self.design.controller:
            for key in _EFFECTIVE.get(name, ()):
                value = step.record.get(key)
                if isinstance(value, int | float) and math.isfinite(value) and value > 0:
                    return float(value)
        return None

    # ------------------------------------------------------------------ pins
    def pin(self) -> Pin:
        """Pin the current design with its step results (at most :data:`MAX_PINS`)."""
        if len(self.pins) >= MAX_PINS:
            raise ValueError(f"pin: at most {MAX_PINS} pinned designs; unpin one first")
        step = self.results.get("step")
        if self.errors:
            raise ValueError(f"pin: the current design is not valid ({self.stale_reason()})")
        if step is None or not self._is_current(self.design, step):
            raise ValueError("pin: the current design has no results yet")
        rob = self.results.get("robustness")
        extra = (
            {}
            if rob is None
            else {
                "limit_cycle_mrad": rob.limit_cycle_mrad,
                "limit_cycle_dither_mrad": rob.limit_cycle_dither_mrad,
            }
        )
        self._pin_counter += 1
        p = Pin(self._pin_counter, self.design, step, extra)
        self.pins.append(p)
        return p

    def add_pin(self, design: DesignState, step: Any) -> Pin:
        """Pin ``design`` with its computed ``step`` (a loaded session's pins, designed on
        the active set); refused as :meth:`pin` refuses a fifth."""
        if len(self.pins) >= MAX_PINS:
            raise ValueError(f"pin: at most {MAX_PINS} pinned designs; unpin one first")
        self._pin_counter += 1
        p = Pin(self._pin_counter, design, step)
        self.pins.append(p)
        return p

    def unpin(self, key: int) -> None:
        """Remove the pin numbered ``key`` (the others stay, with their numbers)."""
        if all(p.key != key for p in self.pins):
            raise ValueError(f"unpin: no pin #{key}")
        self.pins = [p for p in self.pins if p.key != key]

    # ------------------------------------------------------------------ CLI
    def cli_args(
        self, command: str = "simulate", *, scenario: str | None = None, plant: str = "nonlinear"
    ) -> list[str]:
        """The ``throttlelab`` arguments that reproduce the current view
        (:func:`~.commands.cli_args`)."""
        from .commands import cli_args

        return cli_args(self, command, scenario=scenario, plant=plant)

    def cli_commands(self) -> list[str]:
        """Command lines that reproduce everything the page shows for the current design."""
        from .commands import cli_commands

        return cli_commands(self)
