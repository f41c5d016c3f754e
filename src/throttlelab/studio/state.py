"""The studio's session model: active parameters, design specification, pins, results.

Pure Python (no Panel, no Bokeh): the page (:mod:`.app`) only reads this model and calls
its methods, so everything the page does can be tested without a browser. A change of the
specification bumps a *generation* number per result channel; a result that comes back
from a worker with an older generation is dropped (:meth:`StudioState.accept`), so a slow
answer never overwrites a newer one.

The controls and their ranges come from the command line's table
(:data:`throttlelab.cli._limits.OPTION_LIMITS`); a field is shown for a controller when
its design responds to it (``DesignRecord.tunables``), the sample time and the dither
always (every closed-loop kernel takes them).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from typing import Any

from ..cli._limits import OPTION_LIMITS
from ..controllers import REGISTRY, DesignError, DesignSpec
from ..params import ThrottleParams, default_params

__all__ = [
    "CONTROLS",
    "MAX_PINS",
    "SCENARIO_NAMES",
    "Control",
    "DesignState",
    "Pin",
    "StudioState",
    "applicable_fields",
    "controller_ids",
    "error_field",
]

#: most pinned designs overlaid at once
MAX_PINS = 4
#: scenarios offered in the page (the flow cycle needs an air path: left to the CLI)
SCENARIO_NAMES = ("step", "small-step", "pulse", "ramp", "drive-cycle", "spring-failure",
                  "disturbance", "noise", "wire-break")  # fmt: skip


@dataclass(frozen=True)
class Control:
    """One design control: a :class:`DesignSpec` field, its CLI option and slider range.

    Attributes
    ----------
    field : str
        The ``DesignSpec`` field (``settling_time_s``, ...).
    option : str
        The command-line option's destination (``settling_time``; ``--settling-time``).
    label, unit : str
        Shown beside the slider.
    start, end, step : float
        Slider range (a sub-range of the option's accepted range; the field beside the
        slider accepts the whole range of :data:`OPTION_LIMITS`).
    """

    field: str
    option: str
    label: str
    unit: str
    start: float
    end: float
    step: float

    @property
    def flag(self) -> str:
        """The command-line flag (``--settling-time``)."""
        return "--" + self.option.replace("_", "-")

    def check(self, value: float) -> str | None:
        """The CLI's range check of ``value``; the message names the field, or None."""
        lim = OPTION_LIMITS[self.option]
        ok_low = value > lim.low if lim.open_low else value >= lim.low
        if not (isinstance(value, int | float) and math.isfinite(value)):
            return f"{self.field}: must be a finite number, got {value!r}"
        if not (ok_low and value <= lim.high):
            return f"{self.field}: {value:g} is outside the accepted range {lim.text()}"
        return None


CONTROLS: dict[str, Control] = {c.field: c for c in (
    Control("settling_time_s", "settling_time", "settling time", "s", 0.01, 2.0, 0.005),
    Control("sample_time_s", "sample_time", "sample time", "s", 1e-4, 0.01, 1e-4),
    Control("pole_ratio", "pole_ratio", "pole ratio", "-", 1.5, 100.0, 0.5),
    Control("observer_settling_time_s", "observer_settling_time", "observer settling time",
            "s", 0.001, 0.2, 0.001),
    Control("boundary_layer", "boundary_layer", "boundary layer", "rad", 0.001, 0.5, 0.001),
    Control("switching_gain_V", "switching_gain", "switching gain", "V or V/s", 1.0, 2000.0,
            1.0),
    Control("dither_amplitude_V", "dither_amplitude", "dither amplitude", "V", 0.0, 5.0, 0.1),
    Control("dither_frequency_Hz", "dither_frequency", "dither frequency", "Hz", 0.0, 450.0,
            5.0),
)}  # fmt: skip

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
    controller_id : str
    values : dict of str to float
        ``DesignSpec`` fields the user set; absent fields take the controller's default
        (settling time: the registry's ``default_settling_time_s``).
    """

    controller_id: str
    values: dict[str, float] = field(default_factory=dict)

    def spec_kwargs(self) -> dict[str, float]:
        """Keyword arguments of :class:`DesignSpec` (settling and sample time always set)."""
        info = REGISTRY[self.controller_id]
        out = {"settling_time_s": info.default_settling_time_s, "sample_time_s": 1e-3}
        out.update(self.values)
        return out

    def spec(self) -> DesignSpec:
        """The specification (``DesignError`` naming the field if it is invalid)."""
        return DesignSpec(**self.spec_kwargs())

    def label(self) -> str:
        """Short text for legends and pins, e.g. ``pi Ts=0.4 s``."""
        kw = self.spec_kwargs()
        extra = "".join(f" {CONTROLS[k].label}={v:g}" for k, v in sorted(self.values.items())
                        if k not in ("settling_time_s", "sample_time_s"))  # fmt: skip
        return f"{self.controller_id} Ts={kw['settling_time_s']:g} s{extra}"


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
    """

    key: int
    design: DesignState
    step: Any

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
        self.errors: dict[str, str] = {}
        self.results: dict[str, Any] = {}
        self.pins: list[Pin] = []
        self.messages: list[str] = []
        self._generation = dict.fromkeys(self.CHANNELS, 0)
        self._pin_counter = 0

    # ------------------------------------------------------------------ changes
    def select_controller(self, controller_id: str) -> dict[str, str]:
        """Make ``controller_id`` active with its default specification."""
        if controller_id not in controller_ids():
            raise ValueError(f"controller: unknown id {controller_id!r}; "
                             f"known: {', '.join(controller_ids())}")  # fmt: skip
        self.design = DesignState(controller_id)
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
        return self._changed()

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
        self._changed()

    def validate(self) -> dict[str, str]:
        """Check the specification as the CLI does (ranges, Nyquist, supply); errors by field."""
        errors: dict[str, str] = {}
        kw = self.design.spec_kwargs()
        for name, value in self.design.values.items():
            message = CONTROLS[name].check(value)
            if message:
                errors[name] = message
        if not errors:
            h, freq = kw["sample_time_s"], kw.get("dither_frequency_Hz", 0.0)
            if freq and freq >= 0.5 / h:
                errors["dither_frequency_Hz"] = (f"dither_frequency_Hz: {freq:g} Hz is not below "
                                                 f"the Nyquist limit {0.5 / h:g} Hz")  # fmt: skip
            amp = kw.get("dither_amplitude_V", 0.0)
            if amp > self.params.v_max:
                errors["dither_amplitude_V"] = (
                    f"dither_amplitude_V: {amp:g} V exceeds the supply v_max = "
                    f"{self.params.v_max:g} V")  # fmt: skip
        if not errors:
            try:
                self.design.spec()
            except DesignError as exc:
                errors[error_field(str(exc))] = str(exc)
        return errors

    def _changed(self) -> dict[str, str]:
        self.errors = self.validate()
        for channel in ("step", "robustness", "envelope", "tolerated"):
            self.bump(channel)
        return self.errors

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

        A result that carries a design error (``result.error``) sets the inline message of
        the field it names instead.
        """
        if generation != self._generation[channel]:
            return False
        error = getattr(result, "error", None)
        if error:
            self.errors = {error_field(error): error}
            self.results.pop(channel, None)
            return True
        if channel == "step":
            self.errors = {}
        self.results[channel] = result
        return True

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
        if step is not None and step.controller_id == self.design.controller_id:
            for key in _EFFECTIVE.get(name, ()):
                value = step.record.get(key)
                if isinstance(value, int | float) and math.isfinite(value) and value > 0:
                    return float(value)
        return None

    # ------------------------------------------------------------------ pins
    def pin(self) -> Pin:
        """Pin the current design with its step results (at most :data:`MAX_PINS`)."""
        step = self.results.get("step")
        if step is None or step.controller_id != self.design.controller_id:
            raise ValueError("pin: the current design has no results yet (or an error)")
        if len(self.pins) >= MAX_PINS:
            raise ValueError(f"pin: at most {MAX_PINS} pinned designs; unpin one first")
        self._pin_counter += 1
        p = Pin(self._pin_counter, self.design, step)
        self.pins.append(p)
        return p

    def unpin(self, key: int) -> None:
        """Remove the pin numbered ``key``."""
        self.pins = [p for p in self.pins if p.key != key]

    # ------------------------------------------------------------------ CLI
    def cli_args(self, command: str = "simulate", *, scenario: str | None = None,
                 plant: str = "nonlinear") -> list[str]:  # fmt: skip
        """The ``throttlelab`` arguments that reproduce the current view."""
        kw = self.design.spec_kwargs()
        cid = self.design.controller_id
        args = (
            [command] if command in ("design", "margins", "codegen") else [command, "--controller"]
        )
        args.append(cid)
        if self.params_file:
            args += ["--params", self.params_file]
        elif self.params_origin != "built-in DV-E5":
            args += ["--params", "studio_params.toml"]
        for name, value in kw.items():
            args += [CONTROLS[name].flag, repr(float(value))]
        if command == "simulate":
            args += ["--scenario", scenario or self.scenario, "--plant", plant,
                     "--seed", str(self.seed)]  # fmt: skip
        elif command == "montecarlo":
            args += ["--scenario", "step", "--sigma", repr(self.sigma), "--n", str(self.n_runs),
                     "--seed", str(self.seed)]  # fmt: skip
        return args

    def cli_commands(self) -> list[str]:
        """Command lines that reproduce everything the page shows for the current design."""

        def line(args: list[str]) -> str:
            return "throttlelab " + " ".join(args)

        out = [line(self.cli_args("simulate", scenario="step") + ["--out", "run.csv", "--json"]),
               line(self.cli_args("simulate", scenario="step", plant="linear"))]  # fmt: skip
        if self.scenario != "step":
            out.append(line(self.cli_args("simulate")))
        out += [line(self.cli_args("design") + ["--json"]),
                line(self.cli_args("margins") + ["--json"]),
                line(self.cli_args("montecarlo")),
                line(self.cli_args("montecarlo") + ["--tolerated-sigma"]),
                line(self.cli_args("codegen") + ["--out", "c_out"])]  # fmt: skip
        return out
