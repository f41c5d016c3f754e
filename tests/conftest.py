"""Shared fixtures of the test suite: the default valve and what is built from it.

The built-in parameter set, its linear model, the default step scenario and the baseline
PI design are built once per test session and handed out by these fixtures, instead of
being rebuilt in each test module. Everything handed out is immutable (frozen dataclasses),
so sharing one instance between tests cannot couple them. A module that needs the default
set while it is imported (a ``parametrize`` list, a module constant, a plain helper
function) still calls :func:`throttlelab.params.default_params` itself: fixtures exist only
inside tests.

The package modules are imported inside the fixtures, so that collecting a test file
that uses none of them (the air-path or measure tests, say) does not import the
controllers or the compiled simulator.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from throttlelab.controllers import ControllerDesign
    from throttlelab.linear import LinearModel
    from throttlelab.params import ThrottleParams
    from throttlelab.scenarios import Scenario

# Property tests draw the same examples on every run (CI included), so a red run can be
# rerun and a green one means the same thing each time; explore new examples with
# ``pytest --hypothesis-profile=explore`` (or ``--hypothesis-seed=N``).
try:
    from hypothesis import settings as _hypothesis_settings
except ImportError:  # the test extra brings it; without it those modules fail to import
    pass
else:
    _hypothesis_settings.register_profile("repeatable", derandomize=True)
    _hypothesis_settings.register_profile("explore", derandomize=False)
    _hypothesis_settings.load_profile("repeatable")

#: Settling-time specification of the baseline PI design used across the suite [s].
PI_SETTLING_TIME_S = 0.4


@pytest.fixture(scope="session")
def params() -> ThrottleParams:
    """The built-in default throttle (Bosch DV-E5 lumped values, ``data/default.toml``)."""
    from throttlelab.params import default_params

    return default_params()


@pytest.fixture(scope="session")
def linear_plant(params: ThrottleParams) -> LinearModel:
    """3rd-order linear model of ``params`` (states i [A], w [rad/s], th [rad]; input v [V])."""
    from throttlelab.linear import linear_model

    return linear_model(params)


@pytest.fixture(scope="session")
def step_scenario() -> Scenario:
    """The default ``step`` scenario (its built-in demand and duration, 1 ms sample time)."""
    from throttlelab.scenarios import build_scenario

    return build_scenario("step")


@pytest.fixture(scope="session")
def pi_design(params: ThrottleParams) -> ControllerDesign:
    """The baseline PI loop of the default throttle, designed for a 0.4 s settling time."""
    from throttlelab.controllers import design

    return design("pi", params, settling_time_s=PI_SETTLING_TIME_S)


# Markers. ``browser``: the tests that drive Chromium; ``rig``: the tests that run the
# virtual ECU's 1 kHz loop in its own process and talk to it over a bus or XCP; ``slow``:
# the modules whose tests fit models or run whole commands (tens of seconds each). The
# README's test command runs every test; ``-m "not slow and not browser"`` is the quick loop
# while editing. On the parallel run (pytest-xdist, ``-n auto --dist loadgroup`` in
# pyproject.toml) the rig tests share one worker, so that two real-time loops never compete
# for the two cores of a CI machine, and each browser module runs on one worker, in order.
_BROWSER_MODULES = {
    "test_studio_browser",
    "test_studio_browser_views",
    "test_studio_browser_pins_supply",
    "test_report_browser",
    "test_studio_rig",
}
_RIG_MODULES = {"test_rig", "test_xcp_can", "test_studio_rig", "test_hardening_rig"}
_SLOW_MODULES = (
    _BROWSER_MODULES
    | _RIG_MODULES
    | {
        "test_identify_fit",
        "test_identify_closed_loop",
        "test_identify_friction",
        "test_identify_intervals",
        "test_identify_sizing",
        "test_identify_per_log",
        "test_tutorial",
        "test_dask",
        "test_logs_formats",
        "test_fmu_win64",
    }
)


#: Expensive module-scoped fixtures, by module: the tests that use one run on one worker
#: (``--dist loadgroup`` hands every other test out on its own, so the tests sharing a
#: fixture would otherwise each build it on both workers: a fit of 2-4 minutes, the
#: tutorial notebook, a process pool whose workers load the kernels, the sliding-mode
#: margins by simulation).
_SHARED_FIXTURES = {
    "test_identify_intervals": {"matched_and_mismatched"},
    "test_identify_fit": {"noisy_fit"},
    "test_tutorial": {"executed"},
    "test_executor": {"pool", "reference"},
    "test_smc_margins": {"smc"},
}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        module = item.module.__name__.rsplit(".", 1)[-1] if item.module else ""
        if module in _BROWSER_MODULES:
            item.add_marker(pytest.mark.browser)
        if module in _RIG_MODULES:
            item.add_marker(pytest.mark.rig)
            item.add_marker(pytest.mark.xdist_group("rig"))
        elif module in _BROWSER_MODULES:
            # one page per module, its tests in file order (each starts from what the one
            # before left, as when run in one process): the whole module on one worker
            item.add_marker(pytest.mark.xdist_group(module))
        elif _SHARED_FIXTURES.get(module, set()) & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.xdist_group(f"{module}-fixtures"))
        if module in _SLOW_MODULES:
            item.add_marker(pytest.mark.slow)
    # the long units first: xdist hands out the groups (each one unit, on one worker) before
    # the single tests, the groups with the most tests first and ties in collection order,
    # then the single tests in collection order; ranked here, the ties go rig group, browser
    # modules, shared fits, and the single tests of the slow modules go before the quick
    # ones, so no long test is handed out last while the other worker has nothing left
    # (the order within a unit stays the collection order)
    items.sort(key=_rank_of)  # stable: collection order within a rank


def _rank_of(item: pytest.Item) -> int:
    """0 for the rig group, 1 a browser module, 2 a shared fixture's tests, 3 other slow
    tests, 4 the rest (the order :func:`pytest_collection_modifyitems` hands units out)."""
    group = item.get_closest_marker("xdist_group")
    name = group.args[0] if group is not None and group.args else None
    if name == "rig":
        return 0
    if name in _BROWSER_MODULES:
        return 1
    if name is not None:
        return 2
    return 3 if item.get_closest_marker("slow") is not None else 4


# ---------------------------------------------------------------- the kernels, compiled once
#: Compiles (or, with a warm cache, loads) the simulator's batch kernel and the stepped
#: loop's sample kernel, as the first simulation and the virtual ECU would.
_WARM_UP = """
from throttlelab.controllers import design
from throttlelab.params import default_params
from throttlelab.rig.ecu_loop import warm_up
from throttlelab.scenarios import build_scenario
from throttlelab.simulator import SimOptions, simulate
p = default_params()
d = design("pi", p, settling_time_s=0.4)
simulate(d, p, build_scenario("step", duration_s=1.1))
warm_up({"pi": d}, p, SimOptions())
"""


def pytest_configure(config: pytest.Config) -> None:
    """With test processes (pytest-xdist), start compiling the kernels at once in a process
    of its own, so that the worker processes and the commands the tests start find them in
    the cache (numba's cache of this source tree's kernels) instead of each compiling the
    same kernels, about 30 s of CPU a time on a first run: ``pytest_runtestloop`` waits for
    it, while the workers collect the tests."""
    if hasattr(config, "workerinput") or not config.getoption("numprocesses", None):
        return  # a worker, or one process: that process compiles what it needs
    if config.getoption("collectonly", False):
        return
    import subprocess
    import sys

    config._throttlelab_warm_up = subprocess.Popen(  # type: ignore[attr-defined]
        [sys.executable, "-c", _WARM_UP], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )


@pytest.hookimpl(tryfirst=True)
def pytest_runtestloop(session: pytest.Session) -> None:
    """Before the first test is handed out: the kernels' compile has ended (its errors,
    if any, are shown; the tests then report them where they occur)."""
    proc = getattr(session.config, "_throttlelab_warm_up", None)
    if proc is None:
        return
    _out, err = proc.communicate(timeout=1800)
    if proc.returncode != 0:
        print(f"\nthe kernels' warm-up failed ({proc.returncode}):\n{err.decode()[-2000:]}")
