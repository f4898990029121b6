"""Monte Carlo robustness runs of a fixed DOB/RFOB design.

The controller (its nominal and identified values and gains) is kept; the
*true* plant and environment are drawn at random around the nominal ones,
every run is simulated with :func:`rfob_cli.simulation.run.simulate`'s loop and
judged against the *designed* model of eq. (28) (built once from the nominal
plant and environment) with :func:`rfob_cli.simulation.run.validate`'s criteria.

Runs are simulated in batches (:func:`run_batch`), spread over threads (the
C kernel is called through ctypes, which releases the GIL, so two threads use
two cores) or over a Dask cluster (:mod:`rfob_cli.simulation.distributed`).  Run ``i``'s
draws come from Philox counter blocks ``2 i``, ``2 i + 1`` under the key
``seed``: they depend only on ``(seed, i)``, so every run's result is the same
whatever the batching, the number of workers or the machine that ran it.  The
outcomes are folded in as batches finish (:class:`Aggregate`): the memory of
a campaign is bounded independently of the number of runs unless the per-run
arrays are asked for.
"""

from __future__ import annotations

import math
import os
import time as _time
from dataclasses import replace
from typing import Callable, Optional

import numpy as np

from rfob_cli.simulation import kernel as simkernel
from rfob_cli.errors import InvalidInputError
from rfob_cli.loop.validation import MAX_CAMPAIGN_SUBSTEPS, invalid, within_work
from rfob_cli.simulation.run import (
    ClosedLoopModel, Environment, Loop, Plant, Reference, Sensor,
    SimulationSettings, ValidationTolerance, result_from_run, _defaults, _suspects, _validate,
    _validate_against, initial_state, kernel_parameters)
from rfob_cli.records import frozen

__all__ = ["MonteCarloSpec", "MonteCarloCase", "MonteCarloResult", "Campaign", "BatchOutcome",
           "run_batch", "check_runs",
           "monte_carlo"]


@frozen
class MonteCarloSpec:
    """How the true system is drawn.

    Attributes
    ----------
    n_runs : int
        Number of runs (>= 1).
    seed : int
        Key of the Philox generator of the draws, ``0 <= seed < 2**64``.
    mass_tolerance : float
        True mass uniform in ``M (1 +- tol)``, ``0 <= tol < 1``.
    thrust_tolerance : float
        True ``K_F`` uniform in ``K_F (1 +- tol)``, ``0 <= tol < 1``.
    stiffness_range_n_per_m : (float, float) or None
        ``K_env`` log-uniform in ``[lo, hi]`` (``0 < lo <= hi``); None keeps
        the nominal.
    damping_range_n_s_per_m : (float, float) or None
        ``D_env`` uniform in ``[lo, hi]`` (``0 <= lo <= hi``).
    coulomb_range_n : (float, float) or None
        ``k_clmb`` uniform in ``[lo, hi]``.
    """

    n_runs: int = 100
    seed: int = 0
    mass_tolerance: float = 0.1
    thrust_tolerance: float = 0.0
    stiffness_range_n_per_m: Optional[tuple] = None
    damping_range_n_s_per_m: Optional[tuple] = None
    coulomb_range_n: Optional[tuple] = None


@frozen
class MonteCarloCase:
    """One drawn system and its outcome.

    Attributes
    ----------
    index : int
    plant : Plant
    environment : Environment
    validated : bool
    diverged : bool
    overshoot_percent : float
        Overshoot of ``F_load_hat`` (inf for a diverged run).
    reasons : tuple of str
    """

    index: int
    plant: Plant
    environment: Environment
    validated: bool
    diverged: bool
    overshoot_percent: float
    reasons: tuple


@frozen(eq=False)
class MonteCarloResult:
    """Summary of a batch.

    Attributes
    ----------
    n_runs, n_validated, n_diverged : int
    fraction_validated : float
    worst_overshoot_percent : float
        Largest overshoot of ``F_load_hat`` (inf if any run diverged).
    worst_case : MonteCarloCase
        The run with that overshoot (first diverged run, if any).
    mass_kg, thrust_n_per_a, stiffness_n_per_m, damping_n_s_per_m,
    coulomb_n : ndarray
        Drawn parameters per run.
        (None without ``keep_runs``, like the other per-run arrays.)
    validated, diverged : ndarray of bool
    overshoot_percent, rms_deviation_n, impact_force_n : ndarray
    samples_simulated : int
        Total controller samples simulated.
    workers : int
    wall_time_s : float
    model : ClosedLoopModel
        The designed model all runs are judged against.
    spec : MonteCarloSpec
    """

    n_runs: int
    n_validated: int
    n_diverged: int
    fraction_validated: float
    worst_overshoot_percent: float
    worst_case: MonteCarloCase
    mass_kg: np.ndarray
    thrust_n_per_a: np.ndarray
    stiffness_n_per_m: np.ndarray
    damping_n_s_per_m: np.ndarray
    coulomb_n: np.ndarray
    validated: np.ndarray
    diverged: np.ndarray
    overshoot_percent: np.ndarray
    rms_deviation_n: np.ndarray
    impact_force_n: np.ndarray
    samples_simulated: int
    workers: int
    wall_time_s: float
    model: ClosedLoopModel
    spec: MonteCarloSpec

    def summary(self) -> dict:
        """Plain scalars (for JSON / tables)."""
        w = self.worst_case
        return {
            "n_runs": self.n_runs, "n_validated": self.n_validated,
            "n_diverged": self.n_diverged,
            "fraction_validated": self.fraction_validated,
            "worst_overshoot_percent": self.worst_overshoot_percent,
            "worst_case": {
                "index": w.index, "mass_kg": w.plant.mass_kg,
                "thrust_n_per_a": w.plant.thrust_coefficient_n_per_a,
                "coulomb_n": w.plant.coulomb_friction_n,
                "stiffness_n_per_m": w.environment.stiffness_n_per_m,
                "damping_n_s_per_m": w.environment.damping_n_s_per_m,
                "validated": w.validated, "diverged": w.diverged,
                "reasons": list(w.reasons)},
            "samples_simulated": self.samples_simulated,
            "workers": self.workers, "wall_time_s": self.wall_time_s,
        }


def _check_spec(spec: MonteCarloSpec):
    def fail(name, value, allowed):
        invalid(f"monte_carlo.{name}", value, allowed)

    if isinstance(spec.n_runs, bool) or not isinstance(
            spec.n_runs, (int, np.integer)) or not 1 <= spec.n_runs <= 10**7:
        fail("n_runs", spec.n_runs, "an integer in [1, 1e7]")
    if isinstance(spec.seed, bool) or not isinstance(
            spec.seed, (int, np.integer)) or not 0 <= spec.seed < 2**64:
        fail("seed", spec.seed, "an integer in [0, 2**64)")
    for name in ("mass_tolerance", "thrust_tolerance"):
        v = getattr(spec, name)
        if not (isinstance(v, (int, float)) and 0 <= v < 1):
            fail(name, v, "0 <= value < 1")
    for name, lo_min, open_lo in (("stiffness_range_n_per_m", 0.0, True),
                                  ("damping_range_n_s_per_m", 0.0, False),
                                  ("coulomb_range_n", 0.0, False)):
        r = getattr(spec, name)
        if r is None:
            continue
        try:
            lo, hi = (float(r[0]), float(r[1]))
            ok = len(r) == 2
        except (TypeError, ValueError, IndexError):
            ok = False
        if not ok or not (math.isfinite(lo) and math.isfinite(hi)) or \
                lo > hi or lo < lo_min or (open_lo and lo == lo_min):
            fail(name, r, f"(lo, hi) with {lo_min:g} {'<' if open_lo else '<='}"
                 " lo <= hi, finite")


RUNS_PER_TASK = 512
"""Runs a distributed task simulates (about half a second of one core at the defaults)."""
_CHECK_CHUNK = 65536  # runs drawn and screened at a time (~5 MB of draws)
_DRAWS_PER_RUN = 8  # uniforms reserved per run: two Philox blocks (five used)


def _draw(spec, plant, env, start, stop):
    """The drawn parameters of runs ``start .. stop - 1``.

    Run ``i`` takes the uniforms of Philox counter blocks ``2 i`` and
    ``2 i + 1`` under the key ``spec.seed``: its draws depend only on
    ``(seed, i)``, never on how the runs are batched or distributed.
    """
    n = stop - start
    u = np.random.Generator(np.random.Philox(
        key=int(spec.seed), counter=2 * int(start))).random((n, _DRAWS_PER_RUN))
    m = plant.mass_kg * (1 + spec.mass_tolerance * (2.0 * u[:, 0] - 1.0))
    kf = plant.thrust_coefficient_n_per_a * (
        1 + spec.thrust_tolerance * (2.0 * u[:, 1] - 1.0))
    if spec.stiffness_range_n_per_m is None:
        k = np.full(n, float(env.stiffness_n_per_m))
    else:
        lo, hi = (math.log(float(x)) for x in spec.stiffness_range_n_per_m)
        k = np.exp(lo + (hi - lo) * u[:, 2])
    if spec.damping_range_n_s_per_m is None:
        d = np.full(n, float(env.damping_n_s_per_m))
    else:
        lo, hi = (float(x) for x in spec.damping_range_n_s_per_m)
        d = lo + (hi - lo) * u[:, 3]
    if spec.coulomb_range_n is None:
        c = np.full(n, float(plant.coulomb_friction_n))
    else:
        lo, hi = (float(x) for x in spec.coulomb_range_n)
        c = lo + (hi - lo) * u[:, 4]
    return m, kf, k, d, c


@frozen
class Campaign:
    """Everything a batch of runs needs (picklable: sent to distributed workers).

    Attributes
    ----------
    loop : Loop
    spec : MonteCarloSpec
    plant, environment : Plant, Environment
        Nominal true system the draws vary.
    reference : Reference
    settings : SimulationSettings
    sensor : Sensor
    ideal_velocity : bool
    model : ClosedLoopModel
    tolerance : ValidationTolerance
    backend : str
    """

    loop: Loop
    spec: MonteCarloSpec
    plant: Plant
    environment: Environment
    reference: Reference
    settings: SimulationSettings
    sensor: Sensor
    ideal_velocity: bool
    model: ClosedLoopModel
    tolerance: ValidationTolerance
    backend: str = "auto"

    def systems(self, start: int, stop: int) -> tuple:
        """Drawn ``(plants, environments)`` of runs ``start .. stop - 1``."""
        m, kf, k, d, c = _draw(self.spec, self.plant, self.environment, start, stop)
        plants = [replace(self.plant, mass_kg=float(m[j]),
                          thrust_coefficient_n_per_a=float(kf[j]),
                          coulomb_friction_n=float(c[j])) for j in range(stop - start)]
        envs = [replace(self.environment, stiffness_n_per_m=float(k[j]),
                        damping_n_s_per_m=float(d[j])) for j in range(stop - start)]
        return plants, envs


@frozen(eq=False)
class BatchOutcome:
    """The outcome of runs ``start .. stop - 1`` of a campaign.

    Attributes
    ----------
    start, stop : int
    columns : dict of str to ndarray
        Per run: ``mass_kg``, ``thrust_n_per_a``, ``stiffness_n_per_m``,
        ``damping_n_s_per_m``, ``coulomb_n``, ``validated``, ``diverged``,
        ``overshoot_percent``, ``rms_deviation_n``, ``impact_force_n``.
    samples : int
        Controller samples simulated.
    worst : MonteCarloCase
        The batch's run of largest overshoot (NaN counts as -inf; the first
        such run on ties).
    """

    start: int
    stop: int
    columns: dict
    samples: int
    worst: MonteCarloCase


_COLUMNS = ("mass_kg", "thrust_n_per_a", "stiffness_n_per_m", "damping_n_s_per_m",
            "coulomb_n", "validated", "diverged", "overshoot_percent",
            "rms_deviation_n", "impact_force_n")


def check_runs(campaign: Campaign) -> None:
    """Validate every drawn system before anything is simulated.

    The draws are screened in bulk (:func:`~rfob_cli.simulation.run._suspects`,
    the checks of ``_validate`` that read a drawn value): ~0.1 s for 1e6 runs,
    where validating each run's objects took ~35 s before the first one
    started.  Only a suspect run is validated one by one, for its message.

    Raises
    ------
    InvalidInputError
        The first run (lowest index) outside the simulator's limits.
    """
    c = campaign
    for lo in range(0, c.spec.n_runs, _CHECK_CHUNK):
        hi = min(c.spec.n_runs, lo + _CHECK_CHUNK)
        m, kf, k, d, cl = _draw(c.spec, c.plant, c.environment, lo, hi)
        for j in np.flatnonzero(_suspects(c.plant, c.settings, m, kf, k, d, cl)):
            plants, envs = c.systems(lo + int(j), lo + int(j) + 1)
            try:
                _validate(plants[0], envs[0], c.loop, c.reference, c.sensor, c.settings, c.ideal_velocity)
            except InvalidInputError as exc:
                raise InvalidInputError(f"monte_carlo run {lo + j}: {exc}") from None


def run_batch(campaign: Campaign, start: int, stop: int) -> BatchOutcome:
    """Simulate runs ``start .. stop - 1`` of ``campaign`` (after :func:`check_runs`).

    A module-level function of picklable arguments, so that a distributed
    worker can run it; each run's numbers depend only on the campaign and
    the run's index.

    Parameters
    ----------
    campaign : Campaign
    start, stop : int
        ``0 <= start < stop <= campaign.spec.n_runs``.

    Returns
    -------
    BatchOutcome
    """
    c = campaign
    plants, envs = c.systems(start, stop)
    m, kf, k, d, cl = _draw(c.spec, c.plant, c.environment, start, stop)
    n_b = stop - start
    ts = c.settings.sample_time_s
    n = c.settings.n_samples
    ref = c.reference.sample(np.arange(n) * ts)
    ym_full = c.model.response(ref, ts)
    s0 = initial_state(c.environment, c.settings)
    cache: dict = {}
    validated = np.zeros(n_b, dtype=bool)
    diverged = np.zeros(n_b, dtype=bool)
    over = np.full(n_b, np.nan)
    rms = np.full(n_b, np.nan)
    impact = np.full(n_b, np.nan)
    reasons = [()] * n_b
    samples = 0
    per_call = runs_per_call(n)
    for lo in range(0, n_b, per_call):
        idx = range(lo, min(n_b, lo + per_call))
        P = np.stack([kernel_parameters(plants[j], envs[j], c.loop, c.settings,
                                        c.reference.scale(), c.sensor, c.ideal_velocity)
                      for j in idx])
        S = np.tile(s0, (len(idx), 1))
        noises = None
        if c.sensor.noise_std_m > 0:
            noises = np.stack([
                np.random.default_rng(c.sensor.seed + start + j).standard_normal(n)
                * c.sensor.noise_std_m for j in idx])
        runs = simkernel.run_batch(P, S, n, ref, noises, backend=c.backend)
        for row, (j, run) in enumerate(zip(idx, runs)):
            res = result_from_run(run, P[row], plants[j], envs[j], c.loop, c.reference,
                                  c.sensor, c.settings, 0.0, c.ideal_velocity)
            rep = _validate_against(res, c.model, c.tolerance, ym_full, cache)
            validated[j] = rep.validated
            diverged[j] = res.diverged
            samples += run.n_done
            impact[j] = res.impact_force_n
            rms[j] = rep.rms_deviation_estimate_n
            if res.diverged:
                over[j] = math.inf
            elif rep.estimate_info is not None:
                over[j] = rep.estimate_info.overshoot_percent
            reasons[j] = rep.reasons
    jw = int(np.argmax(np.where(np.isnan(over), -np.inf, over)))
    worst = MonteCarloCase(start + jw, plants[jw], envs[jw], bool(validated[jw]),
                           bool(diverged[jw]), float(over[jw]), reasons[jw])
    columns = dict(zip(_COLUMNS, (m, kf, k, d, cl, validated, diverged, over, rms, impact)))
    return BatchOutcome(start, stop, columns, int(samples), worst)


def runs_per_call(n_samples: int) -> int:
    """Runs one kernel call advances (its outputs within ~40 MB)."""
    return max(2, min(16, int(4e7 // (len(simkernel.OUTPUT_NAMES) * 8 * max(n_samples, 1)))))


def batches(n_runs: int, size: int) -> list:
    """``(start, stop)`` of consecutive batches of at most ``size`` runs."""
    return [(lo, min(n_runs, lo + size)) for lo in range(0, n_runs, size)]


def _key(case: MonteCarloCase) -> tuple:
    over = case.overshoot_percent
    return (-math.inf if math.isnan(over) else over, -case.index)


class Aggregate:
    """Batch outcomes folded in as they arrive, in any order.

    Counts, the worst case and the samples need memory independent of the
    number of runs; the per-run columns are kept only with ``keep_runs``.
    The result does not depend on the order of arrival.
    """

    def __init__(self, n_runs: int, keep_runs: bool) -> None:
        self.n_runs = n_runs
        self.done = 0
        self.n_validated = 0
        self.n_diverged = 0
        self.samples = 0
        self.worst: Optional[MonteCarloCase] = None
        self.columns = None
        if keep_runs:
            self.columns = {name: np.full(n_runs, np.nan) for name in _COLUMNS}
            self.columns["validated"] = np.zeros(n_runs, dtype=bool)
            self.columns["diverged"] = np.zeros(n_runs, dtype=bool)

    def add(self, b: BatchOutcome) -> None:
        """Fold in one batch."""
        self.done += b.stop - b.start
        self.n_validated += int(b.columns["validated"].sum())
        self.n_diverged += int(b.columns["diverged"].sum())
        self.samples += b.samples
        if self.worst is None or _key(b.worst) > _key(self.worst):
            self.worst = b.worst
        if self.columns is not None:
            for name, col in self.columns.items():
                col[b.start:b.stop] = b.columns[name]

    def result(self, workers: int, wall: float, model: ClosedLoopModel,
               spec: MonteCarloSpec) -> "MonteCarloResult":
        """The campaign's :class:`MonteCarloResult` (every batch added)."""
        if self.done != self.n_runs:
            raise RuntimeError(f"{self.done} of {self.n_runs} runs aggregated")
        cols = self.columns or dict.fromkeys(_COLUMNS)
        w = self.worst
        return MonteCarloResult(
            n_runs=self.n_runs, n_validated=self.n_validated, n_diverged=self.n_diverged,
            fraction_validated=self.n_validated / self.n_runs,
            worst_overshoot_percent=w.overshoot_percent, worst_case=w,
            **{name: cols[name] for name in _COLUMNS},
            samples_simulated=self.samples, workers=workers, wall_time_s=wall,
            model=model, spec=spec)


def _threads(workers: int) -> Callable:
    """A runner on ``workers`` threads, at most ``2 workers`` batches in flight."""
    def run(fn, campaign, spans):
        spans = iter(spans)
        if workers == 1:
            for s in spans:
                yield fn(campaign, *s)
            return
        from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait

        with ThreadPoolExecutor(max_workers=workers) as pool:
            pending = set()
            for s in spans:
                pending.add(pool.submit(fn, campaign, *s))
                if len(pending) >= 2 * workers:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for f in done:
                        yield f.result()
            for f in pending:
                yield f.result()
    return run


def monte_carlo(loop: Loop, spec: MonteCarloSpec,
                plant: Optional[Plant] = None,
                environment: Optional[Environment] = None,
                reference: Optional[Reference] = None,
                settings: Optional[SimulationSettings] = None,
                sensor: Optional[Sensor] = None, *,
                ideal_velocity: bool = False,
                model: Optional[ClosedLoopModel] = None,
                tolerance: Optional[ValidationTolerance] = None,
                workers: Optional[int] = None,
                backend: str = "auto",
                progress: Optional[Callable[[int], None]] = None,
                runner: Optional[Callable] = None,
                batch_size: Optional[int] = None,
                keep_runs: bool = True,
                ) -> MonteCarloResult:
    """Simulate ``spec.n_runs`` drawn systems under one controller.

    Parameters
    ----------
    loop : Loop
        The controller, kept fixed for every run.
    spec : MonteCarloSpec
    plant, environment : Plant, Environment, optional
        Nominal true system (default: the loop's); draws vary it as
        ``spec`` says.  Run ``i``'s draws depend only on ``(spec.seed, i)``.
    ideal_velocity : bool, optional
        As for :func:`~rfob_cli.simulation.run.simulate`.
    reference, settings, sensor
        As for :func:`~rfob_cli.simulation.run.simulate` (sensor noise is
        re-seeded per run with ``sensor.seed + index``).
    model : ClosedLoopModel, optional
        Designed model; default from the nominal plant and environment.
    tolerance : ValidationTolerance, optional
    workers : int, optional
        Threads (default ``min(2, os.cpu_count())``; 1: serial).
    backend : {"auto", "c", "python"}
    progress : callable, optional
        Called with the number of runs just finished, after each batch
        (from the calling thread); for a progress bar.
    runner : callable, optional
        ``runner(run_batch, campaign, spans)``: yields the
        :class:`BatchOutcome` of each ``(start, stop)`` span, in any order
        (e.g. :func:`rfob_cli.simulation.distributed.runner`); default: ``workers``
        threads of this process.  Per-run results do not depend on it.
    batch_size : int, optional
        Runs per batch (default: one kernel call's, :data:`RUNS_PER_TASK`
        with a ``runner``).
    keep_runs : bool, optional
        Keep the per-run arrays (memory grows with ``n_runs``); False leaves
        them None and keeps only the counts and the worst case.

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    InvalidInputError
        Bad spec, or a drawn system outside the simulator's limits (message
        names the run and parameter); every run is checked before any is
        simulated.

    Examples
    --------
    >>> from rfob_cli import MonteCarloSpec, SimulationSettings, design, monte_carlo
    >>> spec = MonteCarloSpec(n_runs=4, seed=1, mass_tolerance=0.1)
    >>> res = monte_carlo(design().loop, spec, settings=SimulationSettings(duration_s=0.2))
    >>> res.n_runs, res.n_validated, res.n_diverged
    (4, 4, 0)
    """
    plant, environment, reference, settings, sensor = _defaults(
        loop, plant, environment, reference, settings, sensor)
    tol = ValidationTolerance() if tolerance is None else tolerance
    _check_spec(spec)
    _validate(plant, environment, loop, reference, sensor, settings, ideal_velocity)
    if workers is None:
        workers = min(2, os.cpu_count() or 1)
    for name, value in (("workers", workers), ("batch_size", batch_size)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise InvalidInputError(
                f"{name} = {value!r} is invalid: allowed an integer >= 1")
    if model is None:
        model = ClosedLoopModel.from_loop(loop, plant, environment)
    within_work("monte_carlo.n_runs", "runs x samples x sub-steps",
                float(spec.n_runs) * settings.n_samples * settings.substeps, MAX_CAMPAIGN_SUBSTEPS)
    campaign = Campaign(loop, spec, plant, environment, reference, settings, sensor,
                        bool(ideal_velocity), model, tol, backend)
    check_runs(campaign)
    if batch_size is None:
        batch_size = RUNS_PER_TASK if runner is not None else runs_per_call(settings.n_samples)
    agg = Aggregate(spec.n_runs, keep_runs)
    t0 = _time.perf_counter()
    run = runner if runner is not None else _threads(workers)
    for outcome in run(run_batch, campaign, batches(spec.n_runs, batch_size)):
        agg.add(outcome)
        if progress is not None:
            progress(outcome.stop - outcome.start)
    wall = _time.perf_counter() - t0
    return agg.result(workers, wall, model, spec)
