"""Tests of throttlelab.plotting: what the figures hold, and drawing into a kept figure.

The data on the axes is checked against the run it was drawn from (the arrays of the
``SimResult``), and a figure drawn into again (``into=``) against a new figure of the
same run, byte for byte as PNG (Agg drawing is deterministic).
"""

from __future__ import annotations

import io

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from throttlelab import design, simulate  # noqa: E402
from throttlelab.params import default_params  # noqa: E402
from throttlelab.plotting import plot_envelope, plot_run  # noqa: E402
from throttlelab.robustness.montecarlo import monte_carlo  # noqa: E402
from throttlelab.scenarios import build_scenario  # noqa: E402
from throttlelab.simulator import SimOptions  # noqa: E402


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=60)
    return buf.getvalue()


@pytest.fixture(scope="module")
def runs():
    params = default_params()
    d_pi = design("pi", params, settling_time_s=0.3)
    d_lsf = design("lsf-i", params, settling_time_s=0.1)
    return {
        "step": simulate(d_pi, params, build_scenario("step")),
        "wire": simulate(d_lsf, params, build_scenario("wire-break", duration_s=1.5)),
        "no_current": simulate(
            d_lsf,
            params,
            build_scenario("step", duration_s=2.5),
            options=SimOptions(signals=("angle_rad", "voltage_V")),
        ),
        "mc_pi": monte_carlo(d_pi, params, build_scenario("step"), n=8, sigma=0.1, seed=3),
        "mc_lsf": monte_carlo(d_lsf, params, build_scenario("step"), n=8, sigma=0.1, seed=4),
    }


def test_run_figure_holds_the_runs_signals(runs):
    r = runs["step"]
    fig = plot_run(r, title="t")
    ax_th, ax_v, ax_i = fig.axes
    by_label = {line.get_label(): line for line in ax_th.lines}
    np.testing.assert_array_equal(by_label["angle"].get_ydata(), r.angle_rad)
    np.testing.assert_array_equal(by_label["demand"].get_ydata(), r.ref_rad)
    np.testing.assert_array_equal(ax_i.lines[0].get_ydata(), r.current_A)
    assert fig.get_suptitle() == "t"


@pytest.mark.parametrize(
    "order",
    [("step", "wire"), ("wire", "step"), ("step", "no_current"), ("no_current", "wire")],
)
def test_a_run_drawn_into_a_kept_figure_is_the_picture_of_a_new_one(runs, order):
    """The wire-break run has a fault line and annotation, the step run neither, and one
    run records no current (its panel stays empty, with a new axes' limits): whatever the
    kept figure held before is gone, and its limits follow the new run."""
    assert runs["wire"].fault is not None and runs["wire"].fault.any()
    assert runs["step"].fault is None or not runs["step"].fault.any()
    first, second = (runs[k] for k in order)
    kept = plot_run(first, title="first")
    again = plot_run(second, title="second", into=kept)
    assert again is kept
    assert _png(again) == _png(plot_run(second, title="second"))
    lo, hi = again.axes[1].get_ylim()
    assert lo <= np.min(second.voltage_V) and hi >= np.max(second.voltage_V)
    if second.current_A is None:
        assert again.axes[2].get_ylim() == (0.0, 1.0)


def test_an_envelope_drawn_into_a_kept_figure_is_the_picture_of_a_new_one(runs):
    kept = plot_envelope(runs["mc_pi"], title="pi")
    again = plot_envelope(runs["mc_lsf"], title="lsf-i", into=kept)
    assert _png(again) == _png(plot_envelope(runs["mc_lsf"], title="lsf-i"))
    assert len(again.axes[0].collections) == 1  # the one envelope, not the earlier one too


def test_into_a_figure_of_another_layout_is_refused(runs):
    envelope = plot_envelope(runs["mc_pi"])
    with pytest.raises(ValueError, match="into: expected a figure with 3 panels, got 2"):
        plot_run(runs["step"], into=envelope)
