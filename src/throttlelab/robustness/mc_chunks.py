"""Monte Carlo in chunks: independent tasks for an executor, reduced in run order.

A Monte Carlo batch of ``n`` runs is split into consecutive chunks of runs
(:func:`~throttlelab.executor.chunk_ranges`, at most 10,000 runs each by default). A chunk
is one task, :func:`run_chunk`: it draws its own runs' parameters and noise seeds from
``(seed, run index)`` (:mod:`~throttlelab.robustness.perturb`: the draws of earlier runs
are never generated), simulates them block by block and measures each block
(:func:`~throttlelab.robustness.batch_measures.row_step_measures`), keeping only the
per-run measures and the chunk's envelope (per-sample min/max). :func:`combine` joins the
chunks **in run order**: the per-run arrays are concatenated, the envelopes reduced with
min/max (order-free, exact) and the counts summed (integers), so the result is bit for bit
the same whatever the executor, the number of workers and the chunk size.

Memory per worker and chunk: the trajectories of one block (``16 * block * R`` bytes for R
recorded samples: 65 MB for the default block of 2048 runs on the 2 s step scenario) plus
the chunk's per-run results (about 330 bytes per run: 7 measures, the 31-entry plant
vector, the noise seed and the sub-steps; 3.3 MB for 10,000 runs).

A heavily perturbed plant can need finer plant sub-steps than the options ask for (the
hard-stop spring with a small inertia ``Jx``): those rows, and only those, run with the
smallest sufficient number of sub-steps (recorded per run).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial
from typing import Any

import numpy as np

from ..controllers.base import ControllerDesign
from ..plant import PERTURBABLE_FIELDS, stable_substep_limits
from ..plant.vector import VMAX
from ..pole_choice import ideal_response
from ..scenarios import Scenario
from ..simulator import SimOptions, iter_batch
from .batch_measures import row_step_measures
from .perturb import apply_draws, noise_seeds, standard_draws

__all__ = ["RUN_FIELDS", "Chunk", "DrawJob", "combine", "run_chunk", "run_job", "simulate_rows"]

#: The per-run measures, in the order of the fingerprint (docs/scaleout.md).
RUN_FIELDS = (
    "settling_time_s", "overshoot_fraction", "max_ideal_difference_rad",
    "rms_ideal_difference_rad", "peak_voltage_V", "saturation_time_s", "final_error_rad",
)  # fmt: skip


@dataclass(frozen=True)
class DrawJob:
    """What every chunk of one Monte Carlo batch shares (picklable, sent with each task).

    Attributes
    ----------
    design : ControllerDesign
        The controller.
    nominal : ndarray, shape (len(PLANT_FIELDS),)
        Nominal plant vector.
    scenario : Scenario
        Demand and events.
    sigmas : ndarray, shape (10,)
        Relative standard deviation per perturbable parameter.
    seed : int
        Seed of the keyed draws and noise seeds.
    options : SimOptions
        Simulation options (angle and voltage recorded).
    block : int
        Runs per simulated block inside a chunk.
    """

    design: ControllerDesign
    nominal: np.ndarray
    scenario: Scenario
    sigmas: np.ndarray
    seed: int
    options: SimOptions
    block: int


@dataclass(frozen=True)
class Chunk:
    """The measured runs ``start .. start + m - 1`` of a batch (or several chunks joined).

    Attributes
    ----------
    start : int
        Index of the first run.
    per_run : dict of str to ndarray, shape (m,)
        The measures of :data:`RUN_FIELDS`.
    envelope : tuple of 4 ndarray, shape (R,)
        Per-sample min and max of angle [rad], min and max of voltage [V].
    time_s, ref_rad, ideal_rad : ndarray, shape (R,)
        Recorded time [s], demand [rad], ideal response [rad].
    plants : ndarray, shape (m, len(PLANT_FIELDS))
        The plant vectors simulated.
    noise : ndarray of uint64, shape (m,)
        Sensor-noise seeds.
    substeps : ndarray of int, shape (m,)
        Plant sub-steps per sample of each run.
    clipped : ndarray of int, shape (10,)
        Clipped values per perturbable parameter.
    n_runs_clipped, n_static_raised : int
        Runs with a clipped value, runs whose ``T_static`` was raised.
    simulation_s, measures_s : float
        Wall-clock time simulating and measuring [s] (summed over chunks).
    """

    start: int
    per_run: dict[str, np.ndarray]
    envelope: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    time_s: np.ndarray
    ref_rad: np.ndarray
    ideal_rad: np.ndarray
    plants: np.ndarray
    noise: np.ndarray
    substeps: np.ndarray
    clipped: np.ndarray
    n_runs_clipped: int
    n_static_raised: int
    simulation_s: float
    measures_s: float

    @property
    def n_runs(self) -> int:
        """Number of runs m."""
        return int(self.substeps.size)


def _row_substeps(P: np.ndarray, h: float, base: int) -> np.ndarray:
    limit = stable_substep_limits(P)
    with np.errstate(divide="ignore"):
        need = np.where(np.isfinite(limit), np.ceil(h / limit), 1.0)
    need = np.maximum(need, base).astype(np.int64)
    # guard the rounding of ceil: the simulator refuses h / s > limit
    need = np.where(h / need > limit, need + 1, need)
    return need


def _ideal(design: ControllerDesign, scenario: Scenario, t: np.ndarray) -> np.ndarray:
    if not scenario.has_step:
        return np.full_like(t, math.nan)
    return ideal_response(
        t,
        order=design.record.ideal_order or 3,  # open loop: no order of its own
        settling_time_s=design.spec.settling_time_s,
        initial=scenario.step_initial,
        final=scenario.step_final,
        t_step=scenario.step_time_s,
    )


def simulate_rows(
    job: DrawJob,
    z: np.ndarray,
    noise: np.ndarray,
    *,
    start: int = 0,
    on_block: Callable[[int], None] | None = None,
) -> Chunk:
    """Simulate and measure the plants of given draws ``z`` (runs ``start ..``).

    Parameters
    ----------
    job : DrawJob
        The batch.
    z : ndarray, shape (m, 10)
        Standard-normal draws of the runs.
    noise : ndarray of uint64, shape (m,)
        Sensor-noise seeds of the runs.
    start : int
        Index of the first run (recorded in the chunk).
    on_block : callable(done), optional
        Called after each block with the runs of this chunk done so far.

    Returns
    -------
    Chunk
    """
    m = z.shape[0]
    P, report = apply_draws(job.nominal, z, job.sigmas)
    substeps = _row_substeps(P, job.scenario.sample_time_s, job.options.substeps)
    per_run = {k: np.empty(m) for k in RUN_FIELDS}
    env: list[np.ndarray] | None = None
    grid: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # time, demand, ideal
    t_sim = t_meas = 0.0
    done = 0
    for s in np.unique(substeps):
        idx = np.flatnonzero(substeps == s)
        opts = replace(job.options, substeps=int(s))
        first = 0
        tic = time.perf_counter()
        blocks = iter_batch(
            job.design,
            P[idx],
            job.scenario,
            options=opts,
            seeds=noise[idx],
            block=job.block,
            reuse_outputs=True,
        )
        for b in blocks:
            tac = time.perf_counter()
            t_sim += tac - tic
            angle, voltage = b.signal("angle_rad"), b.signal("voltage_V")
            k = angle.shape[0]
            rows = idx[first : first + k]
            if grid is None:
                grid = (b.time_s, np.array(b.ref_rad), _ideal(job.design, job.scenario, b.time_s))
            t, ref, ideal = grid
            meas = row_step_measures(
                t, angle, voltage, ref, v_max=b.plants[:, VMAX], scenario=job.scenario, ideal=ideal
            )
            for name, v in meas.items():
                per_run[name][rows] = v
            lo_a, hi_a = angle.min(axis=0), angle.max(axis=0)
            lo_v, hi_v = voltage.min(axis=0), voltage.max(axis=0)
            if env is None:
                env = [lo_a, hi_a, lo_v, hi_v]
            else:
                env = [
                    np.minimum(env[0], lo_a),
                    np.maximum(env[1], hi_a),
                    np.minimum(env[2], lo_v),
                    np.maximum(env[3], hi_v),
                ]
            first += k
            done += k
            del b, meas, angle, voltage
            tic = time.perf_counter()
            t_meas += tic - tac
            if on_block is not None:
                on_block(done)
    assert env is not None and grid is not None
    t, ref, ideal = grid
    clipped = np.array([report.clipped_per_parameter[f] for f in PERTURBABLE_FIELDS])
    return Chunk(
        start=int(start),
        per_run=per_run,
        envelope=(env[0], env[1], env[2], env[3]),
        time_s=t,
        ref_rad=ref,
        ideal_rad=ideal,
        plants=P,
        noise=np.asarray(noise),
        substeps=substeps,
        clipped=clipped,
        n_runs_clipped=report.n_runs_clipped,
        n_static_raised=report.n_static_raised,
        simulation_s=t_sim,
        measures_s=t_meas,
    )


def run_chunk(task: tuple[DrawJob, range], on_block: Callable[[int], None] | None = None) -> Chunk:
    """One task: draw runs ``rows`` from ``(seed, run index)``, simulate and measure them."""
    job, rows = task
    z = standard_draws(len(rows), job.seed, start=rows.start)
    noise = noise_seeds(len(rows), job.seed, start=rows.start)
    return simulate_rows(job, z, noise, start=rows.start, on_block=on_block)


def combine(chunks: list[Chunk]) -> Chunk:
    """Join consecutive chunks in run order (envelopes by min/max, counts summed)."""
    chunks = sorted(chunks, key=lambda c: c.start)
    first = chunks[0]
    if len(chunks) == 1:
        return first
    expected = first.start
    for c in chunks:
        if c.start != expected:
            raise ValueError(f"chunks: runs {expected} .. {c.start - 1} are missing")
        expected += c.n_runs
    env = list(first.envelope)
    for c in chunks[1:]:
        env = [
            np.minimum(env[0], c.envelope[0]),
            np.maximum(env[1], c.envelope[1]),
            np.minimum(env[2], c.envelope[2]),
            np.maximum(env[3], c.envelope[3]),
        ]
    return Chunk(
        start=first.start,
        per_run={k: np.concatenate([c.per_run[k] for c in chunks]) for k in RUN_FIELDS},
        envelope=(env[0], env[1], env[2], env[3]),
        time_s=first.time_s,
        ref_rad=first.ref_rad,
        ideal_rad=first.ideal_rad,
        plants=np.concatenate([c.plants for c in chunks]),
        noise=np.concatenate([c.noise for c in chunks]),
        substeps=np.concatenate([c.substeps for c in chunks]),
        clipped=np.sum([c.clipped for c in chunks], axis=0),
        n_runs_clipped=sum(c.n_runs_clipped for c in chunks),
        n_static_raised=sum(c.n_static_raised for c in chunks),
        simulation_s=sum(c.simulation_s for c in chunks),
        measures_s=sum(c.measures_s for c in chunks),
    )


def run_job(
    job: DrawJob,
    n: int,
    *,
    executor: Any,
    chunk_size: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[Chunk, dict[str, Any]]:
    """Run the ``n`` runs of ``job`` in chunks through ``executor``; join them in run order.

    Parameters
    ----------
    job : DrawJob
        The batch.
    n : int
        Number of runs.
    executor : Executor
        Where the chunks run (:func:`~throttlelab.executor.get_executor`).
    chunk_size : int, optional
        Runs per chunk (default :func:`~throttlelab.executor.chunk_ranges`'s).
    progress : callable(done, total), optional
        Runs done so far and ``n``: after each block in-process, after each chunk otherwise.

    Returns
    -------
    tuple
        The joined :class:`Chunk` of all runs and the executor's description (kind,
        workers, chunk size, number of chunks).
    """
    from ..executor import chunk_ranges

    ranges = chunk_ranges(n, chunk_size, workers=executor.workers)
    tasks = [(job, r) for r in ranges]
    fn: Callable[[Any], Chunk] = run_chunk
    on_result = None
    if executor.kind == "inprocess" and progress is not None:
        state = {"base": 0}

        def on_block(done: int) -> None:
            progress(state["base"] + done, n)

        def next_chunk(_index: int, chunk: Chunk) -> None:
            state["base"] += chunk.n_runs

        fn, on_result = partial(run_chunk, on_block=on_block), next_chunk
    elif progress is not None:
        state = {"done": 0}

        def on_result(_index: int, chunk: Chunk) -> None:  # noqa: F811 (one of two branches)
            state["done"] += chunk.n_runs
            progress(state["done"], n)

    chunks = executor.map(fn, tasks, on_result=on_result)
    info = {**executor.describe(), "chunk_size": len(ranges[0]), "n_chunks": len(ranges)}
    return combine(chunks), info
