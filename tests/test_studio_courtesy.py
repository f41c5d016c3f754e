"""The live lane's envelope gives way to a job the user waits for (issue 29, item 8).

Lockstep, no clock: the shared counter of user jobs is driven by hand and the envelope's
pauses are counted through the ``sleep`` it is given; its result is compared with the
CLI's ``monte_carlo`` call (``throttlelab montecarlo``: default blocks, automatic executor).
"""

from __future__ import annotations

import multiprocessing

import numpy as np
import pytest

from throttlelab import build_scenario, default_params, design
from throttlelab.robustness.montecarlo import monte_carlo
from throttlelab.simulator import SimOptions
from throttlelab.studio import compute, courtesy


@pytest.fixture
def counter():
    value = multiprocessing.get_context("spawn").Value("i", 0)
    courtesy.set_counter(value)
    yield value
    courtesy.set_counter(None)


def test_give_way_waits_exactly_while_a_job_is_in_flight(counter):
    sleeps: list[float] = []
    assert courtesy.give_way(sleep=sleeps.append) == 0.0 and sleeps == []
    courtesy.job_started()
    courtesy.job_started()
    assert courtesy.jobs_waiting() == 2

    def sleep(seconds: float) -> None:  # the jobs finish one per look, in lockstep
        sleeps.append(seconds)
        courtesy.job_finished()

    assert courtesy.give_way(sleep=sleep, poll_s=0.01) == pytest.approx(0.02)
    assert sleeps == [0.01, 0.01] and courtesy.jobs_waiting() == 0
    courtesy.job_finished()  # never below zero
    assert counter.value == 0


def test_the_envelope_pauses_between_blocks_and_equals_the_cli(counter, monkeypatch):
    params = default_params()
    spec = {"settling_time_s": 0.4, "sample_time_s": 1e-3}
    n = 2 * compute.ENVELOPE_BLOCK + 10  # three blocks
    looks: list[int] = []

    def give_way(**_):
        looks.append(courtesy.jobs_waiting())
        return 0.0

    monkeypatch.setattr(courtesy, "give_way", give_way)
    mc = compute.run_envelope(params, "pi", spec, sigma=0.1, n=n, seed=1)
    assert looks == [0, 0, 0, 0]  # once before the runs, then after each of three blocks
    ref = monte_carlo(
        design("pi", params, **spec),
        params,
        build_scenario("step", sample_time_s=1e-3),
        n=n,
        sigma=0.1,
        seed=1,
        options=SimOptions(plant="nonlinear", substeps=10),
    )
    assert mc.runs_sha256 == ref.runs_sha256
    np.testing.assert_array_equal(mc.angle_max_rad, ref.angle_max_rad)


def test_the_engine_counts_the_user_lane_only():
    from concurrent.futures import Future

    from throttlelab.studio import engine as engine_mod

    seen: list[tuple[str, int]] = []

    class Pool:
        def __init__(self, lane):
            self.lane = lane

        def submit(self, fn):
            seen.append((self.lane, courtesy.jobs_waiting()))
            f: Future = Future()
            self.future = f
            return f

    e = engine_mod.Engine(workers=False)
    e.workers = True
    e._pools = {lane: Pool(lane) for lane in e.LANES}
    counter = multiprocessing.get_context("spawn").Value("i", 0)
    courtesy.set_counter(counter)
    try:
        e._submit("live", abs, -1)
        e._submit("jobs", abs, -1)
        assert seen == [("live", 0), ("jobs", 1)] and counter.value == 1
        e._pools["jobs"].future.set_result(1)  # the job returns: the envelope resumes
        assert counter.value == 0
        e._submit("jobs", abs, -1)
        e._pools["jobs"].future.set_exception(RuntimeError("failed"))  # a failure too
        assert counter.value == 0
    finally:
        courtesy.set_counter(None)
    assert engine_mod.LANE_NICE["jobs"] <= engine_mod.LANE_NICE["live"]
