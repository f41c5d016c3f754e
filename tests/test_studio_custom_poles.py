"""A dragged pole set in the studio: the moved set, the design it gives, the CLI card's line.

The expected sets are written down from the drag (a point moved by a known amount; its
conjugate mirrored), and the expected gains come from ``design(..., poles_rad_s=...)``
and from ``throttlelab design ... --poles`` run in this process, not from the page.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import shlex

import numpy as np
import pytest

from throttlelab.cli import main
from throttlelab.controllers import DesignError, design, placed_poles
from throttlelab.studio.custom_poles import dragged_set, pair_indices
from throttlelab.studio.state import StudioState

H = 1e-3


def _shown(widget) -> bool:
    """A widget shown by its CSS display (the page shows and hides them so)."""
    return (widget.styles or {}).get("display", "") != "none"


def test_a_drag_moves_one_pole_its_conjugate_with_it_and_keeps_real_poles_real():
    s = np.array([-50 + 20j, -50 - 20j, -60.0, -1200.0])
    assert pair_indices(s) == [1, 0, -1, -1]
    # the pair's lower point dragged to -40 - 10j: the upper one mirrors it
    got = dragged_set(s, [-50, -40, -60, -1200], [20, -10, 0, 0], plane="s", h=H)
    assert got == (-40 + 10j, -40 - 10j, -60 + 0j, -1200 + 0j)
    # a single real pole dragged off the axis stays on it (its real part moved)
    got = dragged_set(s, [-50, -50, -70, -1200], [20, -20, 15, 0], plane="s", h=H)
    assert got == (-50 + 20j, -50 - 20j, -70 + 0j, -1200 + 0j)
    # one of a triple pole pulled off the axis: it and a twin become a complex pair
    t = np.array([-60.0, -60.0, -60.0, -1200.0])
    got = dragged_set(t, [-60, -55, -60, -1200], [0, 25, 0, 0], plane="s", h=H)
    assert sorted(got, key=lambda p: (p.real, p.imag)) == [-1200, -60, -55 - 25j, -55 + 25j]
    # on the z-plane the point is z = exp(s h): the pole is log(z) / h
    z_new = np.exp(-900.0 * H)
    got = dragged_set(t, [*np.exp(t[:3] * H), z_new], [0, 0, 0, 0], plane="z", h=H)
    assert got[:3] == (-60, -60, -60) and abs(got[3] - (-900.0)) < 1e-9


def test_the_pole_set_of_a_design_follows_and_the_cli_card_gives_its_gains(params):
    state = StudioState(params)
    state.select_controller("lsf-i")
    own = placed_poles(design("lsf-i", params, settling_time_s=0.1))
    moved = (*own[:3], -800.0)
    assert state.set_poles(moved) == {}
    spec = state.design.spec()
    assert np.allclose(spec.poles_rad_s, moved, rtol=1e-15)  # already slowest first
    line = next(c for c in state.cli_commands() if c.startswith("throttlelab design "))
    assert "--poles" in line and "--settling-time" not in line  # the CLI refuses it there
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["--quiet", *shlex.split(line)[1:]]) == 0
    gains = json.loads(out.getvalue())["gains"]
    api = design("lsf-i", params, sample_time_s=1e-3, poles_rad_s=moved).gains()
    assert gains == api
    assert "custom poles" in state.design.label()
    state.set_poles(None)
    assert "poles_rad_s" not in state.design.values


def test_a_set_the_spec_refuses_changes_nothing(params):
    state = StudioState(params)
    with pytest.raises(DesignError, match="pi does not place"):
        state.set_poles((-60.0, -60.0))
    state.select_controller("lsf-i")
    with pytest.raises(DesignError, match="poles_rad_s"):
        state.set_poles((-60.0, -60.0, 5.0, -1200.0))  # a pole in the right half-plane
    assert "poles_rad_s" not in state.design.values


@pytest.mark.skipif(importlib.util.find_spec("panel") is None, reason="needs panel")
def test_a_drag_on_the_map_redesigns_and_a_settling_time_gives_the_own_poles_back(params):
    from throttlelab.studio.app import Studio
    from throttlelab.studio.engine import Engine

    page = Studio(Engine(workers=False), params=params)
    page.n_runs.value = "20"
    page.controller.value = "lsf-i"
    assert not _shown(page.poles_note) and not _shown(page.own_poles)  # the own poles
    src = page.pole_figs["src_pz_placed"]
    data = dict(src.data)
    x = list(data["x"])
    fast = x[-1]
    x[-1] = -700.0
    src.data = {**data, "x": x}  # what the browser's PointDrawTool sends after a drag
    step = page.state.results["step"]
    assert np.allclose(placed_poles(step.design).real, [x[0]] * 3 + [-700.0])
    # shown by their CSS display (a change of visible lays out the whole page in BokehJS)
    assert "custom poles" in page.poles_note.object and _shown(page.poles_note)
    assert _shown(page.own_poles)
    assert "(custom poles in force)" in page.sliders["settling_time_s"].name
    # a drag into the right half-plane is refused under the map; the points go back
    data = dict(src.data)
    src.data = {**data, "x": [*data["x"][:3], 50.0]}
    assert "poles_rad_s" in page.pz_error.object and _shown(page.pz_error)
    assert src.data["x"][-1] == pytest.approx(-700.0)
    page.sliders["settling_time_s"].value = 0.2
    assert "poles_rad_s" not in page.state.design.values
    assert not _shown(page.poles_note) and not _shown(page.own_poles)
    step = page.state.results["step"]
    assert step.spec["settling_time_s"] == 0.2 and placed_poles(step.design)[-1].real != fast


def _ideal_peak(params, poles) -> float:
    """The peak voltage [V] of the 1.1 rad design step the linear plant needs to follow the
    closed loop with ``poles`` (unit DC gain): python-control's step response of
    ``den(s) / Kt * prod(-p) / prod(s - p)``, with ``den`` the plant's written out
    (``(La s + Ra)(Jx s^2 + kv s + ks) + Kt Ke s``)."""
    import control

    p = params
    den = np.polyadd(np.polymul([p.La, p.Ra], [p.Jx, p.kv, p.ks]), [0, p.Kt * p.Ke, 0])
    cl = np.real(np.poly(poles))
    t = np.linspace(0.0, 12.0 / np.min(-np.real(poles)), 200_001)
    _, v = control.step_response(control.tf(den * cl[-1] / p.Kt, cl), t)
    return 1.1 * float(np.max(np.abs(v)))


def test_the_supply_check_of_a_pole_set_is_that_of_its_settling_time(params):
    from throttlelab.controllers.common import ideal_voltage_peak, poles_voltage_peak
    from throttlelab.pole_choice import exact_pole

    # four poles at the exact settling pole are the settling time's own ideal response
    p = exact_pole(4, 0.1)
    assert poles_voltage_peak(params, [-p] * 4) == pytest.approx(
        ideal_voltage_peak(params, 0.1), rel=1e-3
    )
    for poles in ([-63, -63, -150, -1259], [-50 + 20j, -50 - 20j, -60, -800]):
        assert poles_voltage_peak(params, poles) == pytest.approx(
            _ideal_peak(params, poles), rel=1e-3
        )


def test_a_pole_set_beyond_the_supply_is_not_valid_as_the_cli_refuses_it(params):
    """Issue 29 leftover: a custom set needing more than the supply is refused as a
    settling time is: the design not valid, the message naming the voltage; the CLI card
    keeps the last valid design's commands; ``design --poles`` refuses the set alike."""
    state = StudioState(params)
    state.select_controller("lsf-i")
    good = state.validate()
    assert good == {}
    from throttlelab.studio import compute

    step = compute.run_step(params, "lsf-i", state.design.spec_kwargs())
    assert state.accept("step", state.generation("step"), step)
    own = placed_poles(step.design)
    far = (own[0], own[1], -150.0, own[3])  # one of the triple pole dragged far left
    need = _ideal_peak(params, far)
    assert need > params.v_max  # the premise: the set needs more than the supply
    errors = state.set_poles(far)
    why = errors["poles_rad_s"]
    assert why.startswith(f"poles_rad_s: these poles need about {need:.1f} V on the 1.1 rad")
    assert f"more than the +/-{params.v_max} V supply" in why
    assert state.stale_reason() == why
    card = state.cli_commands()
    assert card[0] == f"# not valid: {why}"
    design_line = next(c for c in card if c.startswith("throttlelab design "))
    assert "--poles" not in design_line  # the last valid design's, not the refused set's
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["--quiet", *shlex.split(design_line)[1:]]) == 0
    assert json.loads(out.getvalue())["gains"] == step.gains
    # the CLI refuses the set with the same reason, naming --poles
    from throttlelab.controllers import format_poles

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["--quiet", "design", "lsf-i", "--poles", format_poles(far)])
    assert code == 2
    assert err.getvalue().strip() == "throttlelab: error: " + why.replace("poles_rad_s", "--poles")
    # the design's own poles back: valid again
    assert state.set_poles(None) == {}
