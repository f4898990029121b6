"""Monte Carlo robustness runs of a fixed DOB/RFOB design.

The controller (its nominal and identified values and gains) is kept; the
*true* plant and environment are drawn at random around the nominal ones,
every run is simulated with :func:`rfob_cli.simulation.run.simulate`'s loop and
judged against the *designed* model of eq. (28) (built once from the nominal
plant and environment) with :func:`rfob_cli.simulation.run.validate`'s criteria.

Runs are spread over threads: the C kernel is called through ctypes, which
releases the GIL, so two threads use two cores.  The draws depend only on
``seed`` (not on the number of workers).
"""

from __future__ import annotations

import math
import os
import time as _time
from dataclasses import dataclass, replace
from typing import Callable, Optional

import numpy as np

from rfob_cli.simulation import kernel as simkernel
from rfob_cli.errors import InvalidInputError
from rfob_cli.loop.validation import invalid
from rfob_cli.simulation.run import (
    ClosedLoopModel, Environment, Loop, Plant, Reference, Sensor,
    SimulationSettings, ValidationTolerance, result_from_run, _defaults, _validate,
    _validate_against, initial_state, kernel_parameters, model_response)

__all__ = ["MonteCarloSpec", "MonteCarloCase", "MonteCarloResult",
           "monte_carlo"]


@dataclass(frozen=True)
class MonteCarloSpec:
    """How the true system is drawn.

    Attributes
    ----------
    n_runs : int
        Number of runs (>= 1).
    seed : int
        Seed of ``numpy.random.default_rng``.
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


@dataclass(frozen=True)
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


@dataclass(frozen=True, eq=False)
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
            spec.seed, (int, np.integer)) or spec.seed < 0:
        fail("seed", spec.seed, "an integer >= 0")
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


def _draw(spec, plant, env, rng):
    n = spec.n_runs
    m = plant.mass_kg * (1 + spec.mass_tolerance * rng.uniform(-1, 1, n))
    kf = plant.thrust_coefficient_n_per_a * (
        1 + spec.thrust_tolerance * rng.uniform(-1, 1, n))
    if spec.stiffness_range_n_per_m is None:
        k = np.full(n, float(env.stiffness_n_per_m))
    else:
        lo, hi = spec.stiffness_range_n_per_m
        k = np.exp(rng.uniform(math.log(lo), math.log(hi), n))
    if spec.damping_range_n_s_per_m is None:
        d = np.full(n, float(env.damping_n_s_per_m))
    else:
        d = rng.uniform(*spec.damping_range_n_s_per_m, n)
    if spec.coulomb_range_n is None:
        c = np.full(n, float(plant.coulomb_friction_n))
    else:
        c = rng.uniform(*spec.coulomb_range_n, n)
    return m, kf, k, d, c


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
                progress: Optional[Callable[[int], None]] = None
                ) -> MonteCarloResult:
    """Simulate ``spec.n_runs`` drawn systems under one controller.

    Parameters
    ----------
    loop : Loop
        The controller, kept fixed for every run.
    spec : MonteCarloSpec
    plant, environment : Plant, Environment, optional
        Nominal true system (default: the loop's); draws vary it as
        ``spec`` says.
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
        Called with the number of runs just finished, after each chunk
        (from the worker threads); for a progress bar.

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    InvalidInputError
        Bad spec, or a drawn system outside the simulator's limits (message
        names the run and parameter).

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
    if isinstance(workers, bool) or not isinstance(workers, int) or \
            workers < 1:
        raise InvalidInputError(
            f"workers = {workers!r} is invalid: allowed an integer >= 1")
    if model is None:
        model = ClosedLoopModel.from_loop(loop, plant, environment)
    rng = np.random.default_rng(spec.seed)
    m, kf, k, d, c = _draw(spec, plant, environment, rng)
    n_runs = spec.n_runs
    plants = [replace(plant, mass_kg=float(m[i]),
                      thrust_coefficient_n_per_a=float(kf[i]),
                      coulomb_friction_n=float(c[i])) for i in range(n_runs)]
    envs = [replace(environment, stiffness_n_per_m=float(k[i]),
                    damping_n_s_per_m=float(d[i])) for i in range(n_runs)]
    for i in range(n_runs):
        try:
            _validate(plants[i], envs[i], loop, reference, sensor,
                      settings, ideal_velocity)
        except InvalidInputError as exc:
            raise InvalidInputError(f"monte_carlo run {i}: {exc}") from None
    ts = settings.sample_time_s
    n = settings.n_samples
    ref = reference.sample(np.arange(n) * ts)
    ym_full = model_response(model, ref, ts)
    s0 = initial_state(environment, settings)
    cache: dict = {}

    validated = np.zeros(n_runs, dtype=bool)
    diverged = np.zeros(n_runs, dtype=bool)
    over = np.full(n_runs, np.nan)
    rms = np.full(n_runs, np.nan)
    impact = np.full(n_runs, np.nan)
    reasons = [()] * n_runs
    samples = np.zeros(n_runs, dtype=np.int64)

    runs_per_call = max(2, min(16, int(4e7 // (
        len(simkernel.OUTPUT_NAMES) * 8 * max(n, 1)))))

    def chunk(idx):
        idx = [int(i) for i in idx]
        P = np.stack([kernel_parameters(plants[i], envs[i], loop,
                                        settings, reference.scale(), sensor,
                                        ideal_velocity)
                      for i in idx])
        S = np.tile(s0, (len(idx), 1))
        noises = None
        if sensor.noise_std_m > 0:
            noises = np.stack([
                np.random.default_rng(sensor.seed + i).standard_normal(n)
                * sensor.noise_std_m for i in idx])
        runs = simkernel.run_batch(P, S, n, ref, noises, backend=backend)
        for row, (i, run) in enumerate(zip(idx, runs)):
            res = result_from_run(run, P[row], plants[i], envs[i],
                                  loop, reference, sensor, settings,
                                  0.0, ideal_velocity)
            rep = _validate_against(res, model, tol, ym_full, cache)
            validated[i] = rep.validated
            diverged[i] = res.diverged
            samples[i] = run.n_done
            impact[i] = res.impact_force_n
            rms[i] = rep.rms_deviation_estimate_n
            if res.diverged:
                over[i] = math.inf
            elif rep.estimate_info is not None:
                over[i] = rep.estimate_info.overshoot_percent
            reasons[i] = rep.reasons
        if progress is not None:
            progress(len(idx))

    t0 = _time.perf_counter()
    n_chunks = -(-n_runs // runs_per_call)
    chunks = np.array_split(np.arange(n_runs), n_chunks)
    if workers == 1 or n_chunks == 1:
        for c in chunks:
            chunk(c)
    else:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(chunk, chunks))
    wall = _time.perf_counter() - t0

    finite_over = np.where(np.isnan(over), -np.inf, over)
    iw = int(np.argmax(finite_over))
    worst = MonteCarloCase(iw, plants[iw], envs[iw], bool(validated[iw]),
                           bool(diverged[iw]), float(over[iw]), reasons[iw])
    nv = int(validated.sum())
    return MonteCarloResult(
        n_runs=n_runs, n_validated=nv, n_diverged=int(diverged.sum()),
        fraction_validated=nv / n_runs,
        worst_overshoot_percent=float(over[iw]), worst_case=worst,
        mass_kg=m, thrust_n_per_a=kf, stiffness_n_per_m=k,
        damping_n_s_per_m=d, coulomb_n=c, validated=validated,
        diverged=diverged, overshoot_percent=over, rms_deviation_n=rms,
        impact_force_n=impact, samples_simulated=int(samples.sum()),
        workers=workers, wall_time_s=wall, model=model, spec=spec)
