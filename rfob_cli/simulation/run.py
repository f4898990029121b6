"""Sampled-data simulation of DOB/RFOB robust force control.

Simulates the loop of Fig. 4 of Sariyildiz & Ohnishi (2014): a DOB inner
loop (Fig. 1), a RFOB (Fig. 3) and the proportional force controller
``a_des = C_f (F_ref - F_hat_load)`` (docs/paper-notes.md, "Conventions"), on a true plant
and environment that may differ from the values the controller assumes, and
compares the result with the designed closed-loop model of eq. (28).

Model and discretisation choices
--------------------------------
Plant (eq. (40), friction eq. (41))::

    M x'' = K_F I + F_ext - F_load - F_frc,
    F_frc = k_vsc v + k_clmb tanh(v / v_s)

``F_ext`` (``Plant.external_force_n``, default 0) is a constant external
force along ``+x``: for a vertical axis whose ``+x`` points *down*, towards
the environment (Fig. 10), gravity is ``F_ext = +M g``.  The identification
of eq. (42) then sees ``F_d = -F_ext``; the RFOB may subtract an estimate
of it, ``Controller.disturbance_hat_n`` (``F_d_hat``, default 0, see below).

``tanh(v/v_s)`` is the smooth approximation of the Coulomb term of eq. (41);
``v_s`` (``Plant.coulomb_smoothing_m_per_s``, default 1e-3 m/s) is the
velocity at which 76 % of ``k_clmb`` is reached.

Environment (eq. (6), ``x_env`` fixed, ``x_env' = 0``)::

    F_load = D v + K (x - x_env)

``contact="unilateral"`` (default): the force acts only for
``x >= x_env`` and is clamped to ``>= 0`` (a wall pushes, it never pulls,
even while the damper would pull on the way out).  ``contact="bilateral"``:
the linear spring-damper always acts (a probe glued to the environment); this
is the setting in which eq. (28) holds exactly.

Time base: the controller runs every ``Ts`` (default 1e-4 s, Table II);
current is held constant over a sample (zero-order hold); the plant is
integrated with ``N`` (default 10) sub-steps ``h = Ts/N`` of semi-implicit
(symplectic) Euler ``v += h a(x, v); x += h v``.  Its global error is first
order in ``h``: for the reference design (M = 0.025 kg, K = 6500 N/m,
D = 2 N s/m, ``sqrt(K/M) h = 5.1e-3``, with a 1 mm approach, unilateral
contact and Coulomb friction 0.05 N) the traces of a 0.3 s, 1 N step run with
N = 10 differ from an N = 1000 run by at most 3e-4 N in the true force and
1e-4 N in ``F_load_hat`` (bound asserted: 1e-3 N and 3e-4 N), and the
difference scales like 1/N
(``tests/test_simulation.py::test_integrator_error_bound``).

Measurement: position ``y = Q(x + n)``, ``n`` seeded Gaussian noise (0:
off) before ``Q``, rounding to the encoder resolution (0: off), as an
encoder or an ADC measures (until kernel version 5, ``Q(x) + n``).  Velocity is the
pseudo-derivative ``g_v s/(s + g_v)`` of ``y``, discretised with the
triangle-hold (ramp-invariant) equivalent::

    v_hat[k] = e_v v_hat[k-1] + (1 - e_v) (y[k] - y[k-1]) / Ts,
    e_v = exp(-g_v Ts)

which is exact for a position that is linear between samples and tends to
the backward difference as ``g_v -> inf``.  ``velocity_cutoff_rad_s=inf``
bypasses the filter: ``v_hat`` is the true sampled velocity ("ideal velocity
measurement" of eq. (1)).

Observers, each a first-order low-pass ``g/(s + g)`` discretised exactly for
a piecewise-constant input (ZOH)::

    q[k+1] = exp(-g Ts) q[k] + (1 - exp(-g Ts)) u[k]

DOB (Fig. 1): ``u = K_Fn I + g_D M_mn v_hat``,
``F_dis_hat = q_D - g_D M_mn v_hat``.
RFOB (Fig. 3): ``u = K_F_hat I + g_R M_hat v_hat``,
``F_load_hat = q_R - g_R M_hat v_hat - F_frc_hat(v_hat) - F_d_hat`` with
``F_d_hat`` the identified constant disturbance of eq. (42) and
``F_frc_hat`` the controller's friction model (same form as the plant's),
subtracted after the low-pass filter (as specified for this tool; with the
default ``F_frc_hat = 0`` the placement does not matter), so
``alpha = M_mn K_F/(M K_Fn)`` and ``beta = M_mn K_F_hat/(M_hat K_Fn)`` (eq.
(8)) can differ, and ``g_RFOB`` may differ from ``g_DOB``.

Controller: ``I = (M_mn a_des + F_dis_hat)/K_Fn`` (Fig. 1), optionally
saturated to ``|I| <= I_max``; the observers see the saturated current.

Approach and contact: with ``initial_gap_m > 0`` the plant starts at rest at
``x_env - gap`` under position control (Table II gains ``K_P = 1200``,
``K_V = 90``) towards ``x_target = x_env + approach_overtravel_m`` (default
1 mm past the wall, so that contact is reached with nonzero speed), or
towards a per-sample position reference ``x_t[k]`` when one is given
(``simulate(..., position_reference=...)``: e.g. an excitation motion in
free space before the approach, :mod:`rfob_cli.adaptive.engine`).  The
switch to force control happens at the first controller sample with
``x >= x_env`` (an ideal contact detector) and is permanent; the force
reference is then played from its start (``F_ref[k - k_contact]``).  The
impact force is the peak true environment force, sampled at sub-step
resolution, over the whole contact phase (``impact_window_s = None``,
default; a number limits it to that window) from the start of that sample
(the sub-steps of the previous sample, during which the wall was first
touched, are not included: the force there is below ``K * v * Ts``), with
the time of the sample in which it occurs.  (Until version 0.1.0 the window
was a fixed 10 ms, which under-reported the peak by 6-33 % on heavy plants,
where it comes up to 28 ms after contact.)  With ``initial_gap_m = 0`` the run starts in contact and
in force control.

Implementation: the loop runs in the C kernel ``_simkernel.c`` (ctypes,
GIL released) or, when it is not compiled, in the line-by-line Python copy
:func:`rfob_cli.simulation.kernel.run_loop_python` (about 30x slower); both agree to
~1e-12 relative.  Batches (:mod:`rfob_cli.simulation.montecarlo`) advance two runs in
lock-step per thread.

Divergence: after each sample the kernel checks ``|x| <= x_bound``
(1e3 m), ``|v| <= v_bound`` (1e6 m/s), ``|I| <= I_bound`` (1e9 A) and
``|F_load_hat|, |F_dis_hat|, |F_load| <= F_bound``
(``1e6 * max(1 N, max |F_ref|)``); a failed or non-finite check stops the
run, which is reported with time, signal, value and an estimated
exponential growth rate.  The kernel is C (or plain Python floats), so no
numpy overflow warning can occur.

Input limits (validated in :func:`simulate`, raising
:class:`~rfob_cli.errors.InvalidInputError`):

* ``g Ts <= 0.5`` for ``g`` in g_DOB, g_RFOB and (finite) g_v: the observers
  are exact for a held input, but the loop they close is designed in
  continuous time; beyond half a radian per sample the sampled loop is no
  longer a faithful image of the design (0.1 for Table I: g_v = 1000 rad/s,
  Ts = 0.1 ms).
* ``omega h <= 0.2`` for each plant rate ``omega`` in ``sqrt(K/M)``,
  ``(D + k_vsc)/M`` and ``k_clmb/(v_s M)`` (slope of the smoothed Coulomb
  term): semi-implicit Euler is stable for ``omega h < 2`` but its error is
  ``O(omega h)``; 0.2 keeps the force error at a few per cent in the worst
  case and far below that at the defaults.
* ``Ts < duration``, ``1 <= N <= 100000``, ``duration / Ts <= 1e8``.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import asdict, replace
from typing import Any, ClassVar, Optional

import numpy as np

from rfob_cli.simulation import kernel as simkernel
from rfob_cli.errors import InvalidInputError
from rfob_cli.loop.discretization import controller_coefficients
from rfob_cli.loop.model import Environment, Loop, Plant
from rfob_cli.loop.polynomials import eq28_coefficients
from rfob_cli.loop.validation import (MAX_RUN_SUBSTEPS, ParameterError, implementation, invalid, number,
                                      within_memory, within_work)
from rfob_cli.numerics.linalg import discrete_response, expm
from rfob_cli.numerics.stepinfo import StepInfo, step_info
from rfob_cli.records import frozen

__all__ = [
    "Plant",
    "Environment",
    "Reference",
    "true_alpha",
    "result_from_run",
    "Sensor",
    "SimulationSettings",
    "Divergence",
    "SimulationResult",
    "ClosedLoopModel",
    "ValidationTolerance",
    "ValidationReport",
    "simulate",
    "validate_inputs",
    "validate",
    "kernel_parameters",
    "initial_state",
    "model_response",
    "SampledLoopModel",
    "load_profile_csv",
    "MAX_G_TS",
    "MAX_OMEGA_H",
]

#: Largest allowed ``g * Ts`` for g_DOB, g_RFOB and finite g_v.
MAX_G_TS = 0.5
#: Largest allowed plant rate times sub-step, ``omega * Ts / N``.
MAX_OMEGA_H = 0.2
_MAX_SAMPLES = 100_000_000
TRACE_COLUMNS = (("t_s", "time_s", "t"), ("position_m", "position_m", "x"),
                 ("velocity_m_per_s", "velocity_m_s", "v"), ("force_ref_n", "force_ref_n", "F_ref"),
                 ("force_load_n", "force_load_n", "F_load"), ("force_load_hat_n", "force_load_hat_n", "F_load_hat"),
                 ("force_dis_hat_n", "force_dis_hat_n", "F_dis_hat"), ("current_a", "current_a", "I"),
                 ("velocity_hat_m_per_s", "velocity_hat_m_s", "v_hat"))
"""The recorded traces: CSV column, :class:`SimulationResult` field and kernel channel of each, in the
CSV's order (:data:`CSV_COLUMNS`)."""
CSV_COLUMNS = tuple(name for name, _, _ in TRACE_COLUMNS) + ("force_model_n", "phase")
"""The columns of a run's CSV (:meth:`SimulationResult.columns`): the traces, then the model and the phase."""

TRACE_BYTES_PER_SAMPLE = 144
"""Memory of a run per controller sample: the kernel's outputs and what is derived from them (measured 134 B)."""


# --------------------------------------------------------------------------
# configuration dataclasses
# --------------------------------------------------------------------------

_REF_KINDS = ("step", "ramp", "square", "profile")


@frozen
class Reference:
    """Force reference ``F_ref(tau)``, ``tau`` = time since contact.

    Attributes
    ----------
    kind : {"step", "ramp", "square", "profile"}
        step: ``A`` for ``tau >= delay``; ramp: ``A min(1, tau/ramp_time)``
        (a saturated ramp, so it settles); square: ``A`` for the first half
        of each ``period``, 0 for the second; profile: linear interpolation
        of ``(profile_time_s, profile_force_n)``, held at the end values.
    amplitude_n : float
        ``A`` (default 1 N; nonzero).
    ramp_time_s, period_s, delay_s : float
        Shape parameters (delay shifts every kind but profile).
    profile_time_s, profile_force_n : tuple of float
        User profile (increasing times).
    """

    kind: str = "step"
    amplitude_n: float = 1.0
    ramp_time_s: float = 0.05
    period_s: float = 0.2
    delay_s: float = 0.0
    profile_time_s: tuple = ()
    profile_force_n: tuple = ()

    def sample(self, tau: np.ndarray) -> np.ndarray:
        """Values at times ``tau`` (s since the start of force control)."""
        tau = np.asarray(tau, dtype=np.float64)
        a = float(self.amplitude_n)
        if self.kind == "profile":
            pt = np.asarray(self.profile_time_s, dtype=np.float64)
            pf = np.asarray(self.profile_force_n, dtype=np.float64)
            return np.interp(tau, pt, pf)
        s = tau - self.delay_s
        if self.kind == "step":
            return np.where(s >= 0.0, a, 0.0)
        if self.kind == "ramp":
            return a * np.clip(s / self.ramp_time_s, 0.0, 1.0)
        # square: high for the first half period, starting at s = 0
        phase = np.mod(s, self.period_s)
        return np.where((s >= 0.0) & (phase < 0.5 * self.period_s), a, 0.0)

    def final_value(self) -> float:
        """Value the reference settles to (last profile value for profile)."""
        if self.kind == "profile":
            return float(self.profile_force_n[-1])
        if self.kind == "square":
            return math.nan
        return float(self.amplitude_n)

    def scale(self) -> float:
        """``max |F_ref|``: the force scale of tolerances."""
        if self.kind == "profile":
            return float(np.max(np.abs(self.profile_force_n)))
        return abs(float(self.amplitude_n))


@frozen
class Sensor:
    """Position measurement: the controller reads ``y = Q(x + n)``.

    The noise ``n`` comes before the quantiser ``Q``, as in an encoder (its
    counts are of a position that vibrates) or an ADC (the analog noise is
    sampled with the signal): with noise below half a step the reading stays
    on the encoder's lattice.

    Attributes
    ----------
    encoder_resolution_m : float
        Quantisation step of ``Q``, rounding to the nearest multiple (0: off).
    noise_std_m : float
        Standard deviation of the Gaussian noise ``n`` (0: off).
    seed : int
        Seed of ``numpy.random.default_rng`` for the noise.
    """

    encoder_resolution_m: float = 0.0
    noise_std_m: float = 0.0
    seed: int = 0


@frozen
class SimulationSettings:
    """Time base, approach and divergence bounds.

    Attributes
    ----------
    duration_s : float
        Simulated time (> Ts).
    sample_time_s : float or None
        Controller period ``Ts``: the loop's (:attr:`Loop.sample_time_s`,
        Table II: 0.1 ms).  None (default) takes it from the loop; a value
        must equal it (the loop is the one source of the sample time).
    substeps : int
        Plant sub-steps per sample ``N``.
    initial_gap_m : float
        Initial distance to the wall (0: start in contact).
    approach_overtravel_m : float
        Position target of the approach, past the wall (> 0).
    impact_window_s : float or None
        Window after contact in which the impact force is taken; None
        (default): the whole contact phase.
    position_bound_m, velocity_bound_m_s, current_bound_a : float
        Divergence bounds.
    force_bound_n : float or None
        Divergence bound on forces; ``None``: ``1e6 max(1, max|F_ref|)``.
    """

    duration_s: float = 1.0
    sample_time_s: Optional[float] = None
    substeps: int = 10
    initial_gap_m: float = 0.0
    approach_overtravel_m: float = 1e-3
    impact_window_s: Optional[float] = None
    position_bound_m: float = 1e3
    velocity_bound_m_s: float = 1e6
    current_bound_a: float = 1e9
    force_bound_n: Optional[float] = None

    @property
    def n_samples(self) -> int:
        """Number of controller samples, ``round(duration / Ts)``."""
        return int(round(self.duration_s / self.sample_time_s))


@frozen
class Divergence:
    """How and when a run was stopped as unstable.

    Attributes
    ----------
    time_s : float
        Time of the sample at which a bound was crossed.
    signal : str
        ``position``, ``velocity``, ``current``, ``F_load_hat``,
        ``F_dis_hat`` or ``F_load``.
    value : float
        Its value then (may be inf/nan).
    bound : float
        The bound crossed.
    nonfinite : bool
        Whether the value was inf/NaN.
    growth_rate_per_s : float
        Estimated exponential growth rate of ``|signal|`` (fit of the log of
        its running maximum over the last six decades of growth; ``nan``
        when not estimable).
    """

    time_s: float
    signal: str
    value: float
    bound: float
    nonfinite: bool
    growth_rate_per_s: float

    @property
    def message(self) -> str:
        """One-line human-readable description."""
        how = "became non-finite" if self.nonfinite else \
            f"reached {self.value:.3g} (bound {self.bound:.3g})"
        gr = ("" if not math.isfinite(self.growth_rate_per_s) else
              f", growing at about {self.growth_rate_per_s:.3g} 1/s")
        return f"diverged at t = {self.time_s:.6g} s: {self.signal} {how}{gr}"


@frozen(eq=False)
class SimulationResult:
    """Traces and events of one run; arrays have one entry per sample.

    Attributes
    ----------
    time_s, position_m, velocity_m_s, velocity_hat_m_s : ndarray
        ``t``, true ``x``, true ``v``, measured ``v_hat``.
    force_ref_n, force_load_n, force_load_hat_n, force_dis_hat_n : ndarray
        ``F_ref`` (0 before contact), true ``F_load``, RFOB estimate,
        DOB estimate.
    current_a : ndarray
        Applied (saturated) current ``I``.
    contact_index : int
        Sample of the switch to force control (-1: never).
    contact_time_s : float
        Its time (nan: never).
    impact_force_n : float
        Peak true force after contact, over the whole contact phase or
        ``impact_window_s`` (nan: no contact).
    impact_time_s : float
        Start of the sample in which that peak occurs (nan: no contact).
    divergence : Divergence or None
    plant, environment : Plant, Environment
        The true system.
    loop : Loop
        The controller's loop (its ``sample_time_s`` the one simulated).
    ideal_velocity : bool
        Whether ``v_m = x'`` replaced the pseudo-derivative.
    reference, sensor, settings
        The inputs.
    backend : str
        ``"c"`` or ``"python"``.
    wall_time_s : float
        Time spent in the loop.
    """

    time_s: np.ndarray
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    velocity_hat_m_s: np.ndarray
    force_ref_n: np.ndarray
    force_load_n: np.ndarray
    force_load_hat_n: np.ndarray
    force_dis_hat_n: np.ndarray
    current_a: np.ndarray
    contact_index: int
    contact_time_s: float
    impact_force_n: float
    impact_time_s: float
    divergence: Optional[Divergence]
    plant: Plant
    environment: Environment
    loop: Loop
    ideal_velocity: bool
    reference: Reference
    sensor: Sensor
    settings: SimulationSettings
    backend: str
    wall_time_s: float

    @property
    def diverged(self) -> bool:
        """Whether the run was stopped as unstable."""
        return self.divergence is not None

    def columns(self, model_force_n: Optional[np.ndarray] = None) -> dict:
        """Per-sample columns (name with unit suffix -> array) for CSV.

        ``force_load_n`` is the true force (what a load cell measures),
        ``force_model_n`` the eq. (28) model from contact (nan before, and
        without a model), ``phase`` 0 free / 1 contact: ``rfob identify``
        reads the file back.
        """
        n = self.time_s.size
        model = np.full(n, np.nan)
        kc = self.contact_index
        if model_force_n is not None and kc >= 0:
            # the model is played from contact, like the reference
            model[kc:kc + model_force_n.size] = model_force_n[:n - kc]
        phase = np.zeros(n)
        if self.contact_index >= 0:
            phase[self.contact_index:] = 1.0
        return dict(zip(CSV_COLUMNS, [getattr(self, trace) for _, trace, _ in TRACE_COLUMNS] + [model, phase]))

    def summary(self) -> dict:
        """Plain scalars (for JSON / tables): events, final values, alpha
        and beta; floats may be nan (e.g. no contact)."""
        return run_summary(self, int(self.time_s.size), float(self.force_load_n[-1]),
                           float(self.force_load_hat_n[-1]))


def run_summary(run, samples: int, final_force_load_n: float, final_force_load_hat_n: float) -> dict:
    """The scalars of :meth:`SimulationResult.summary` of ``run`` (a result or a streamed run's
    :class:`~rfob_cli.simulation.stream.SimulationSummary`), given its sample count and last forces."""
    d = run.divergence
    return {
        "backend": run.backend,
        "samples": samples,
        "duration_s": float(samples * run.settings.sample_time_s),
        "alpha": true_alpha(run.loop, run.plant),
        "beta": run.loop.beta,
        "contact_time_s": run.contact_time_s,
        "impact_force_n": run.impact_force_n,
        "impact_time_s": run.impact_time_s,
        "final_force_load_n": final_force_load_n,
        "final_force_load_hat_n": final_force_load_hat_n,
        "diverged": d is not None,
        "divergence": None if d is None else {
            "time_s": d.time_s, "signal": d.signal, "value": d.value,
            "bound": d.bound, "nonfinite": d.nonfinite,
            "growth_rate_per_s": d.growth_rate_per_s,
            "message": d.message},
        "wall_time_s": run.wall_time_s,
    }


# --------------------------------------------------------------------------
# validation of inputs (the one place)
# --------------------------------------------------------------------------

def true_alpha(loop: Loop, plant: Plant) -> float:
    """``alpha = M_mn K_F / (M_m K_Fn)`` of the loop on the true plant (eq. (1))."""
    return (loop.nominal_mass_kg * plant.thrust_coefficient_n_per_a
            / (plant.mass_kg * loop.nominal_thrust_n_per_a))


def validate_inputs(loop: Loop, plant: Plant, environment: Environment, reference: Reference,
                    sensor: Sensor, settings: SimulationSettings, ideal_velocity: bool = False, *,
                    streamed: bool = False) -> None:
    """Check the inputs of :func:`simulate` without running it (with ``streamed``, those of
    :func:`rfob_cli.simulation.stream.simulate_streamed`: no memory limit).

    Raises
    ------
    InvalidInputError
        The first value outside the simulator's limits, named.

    Examples
    --------
    >>> from rfob_cli import Environment, Plant, Reference, Sensor, SimulationSettings, design
    >>> loop = design().loop
    >>> validate_inputs(loop, Plant(0.025, 0.5), Environment(6500.0, 2.0), Reference(),
    ...                 Sensor(), SimulationSettings(substeps=0))
    Traceback (most recent call last):
    ...
    rfob_cli.errors.ParameterError: settings.substeps: 0 is invalid: allowed an integer in [1, 100000]
    """
    plant, environment, reference, settings, sensor = _defaults(
        loop, plant, environment, reference, settings, sensor)
    _validate(plant, environment, loop, reference, sensor, settings, ideal_velocity, memory=not streamed)


def _suspects(plant, st, mass, thrust, stiffness, damping, coulomb) -> np.ndarray:
    """Runs of a campaign that :func:`_validate` may refuse, as a boolean mask (vectorised).

    The systems of a Monte Carlo campaign differ from its validated nominal
    plant and environment only in ``mass``, ``thrust``, ``coulomb``
    (friction), ``stiffness`` and ``damping`` (arrays, one entry a run);
    this mirrors every check of :func:`_validate` that reads them (their
    ranges and the rates against ``Ts/N``).  A run outside the mask passes
    :func:`_validate`; one inside is checked by it, for its message.
    """
    h = st.sample_time_s / st.substeps
    with np.errstate(all="ignore"):
        ok = (np.isfinite(mass) & (mass > 0) & np.isfinite(thrust) & (thrust > 0)
              & np.isfinite(coulomb) & (coulomb >= 0) & np.isfinite(stiffness) & (stiffness >= 0)
              & np.isfinite(damping) & (damping >= 0))
        for _, _, w, _ in _rates(mass, stiffness, damping, coulomb, plant.viscous_friction_n_s_per_m,
                                 plant.coulomb_smoothing_m_per_s):
            ok &= ~(w * h > MAX_OMEGA_H)
    return ~ok


def _rates(mass, stiffness, damping, coulomb, kv, vs):
    """The rates a sub-step must resolve, ``(parameter, value, rate, what)``: sqrt(K/M), (D + k_vsc)/M and
    k_clmb/(v_s M), of scalars (:func:`_validate`) or of a campaign's drawn arrays (:func:`_suspects`)."""
    return (("environment.stiffness_n_per_m", stiffness, np.sqrt(stiffness / mass), "sqrt(K/M)"),
            ("environment.damping_n_s_per_m", damping, (damping + kv) / mass, "(D + k_vsc)/M"),
            ("plant.coulomb_friction_n", coulomb, coulomb / (vs * mass), "k_clmb/(v_s M)"))


def _validate(plant, env, ctrl, ref, sensor, st, ideal_velocity=False, memory=True):
    for t, typ in ((plant, Plant), (env, Environment), (ctrl, Loop),
                   (ref, Reference), (sensor, Sensor),
                   (st, SimulationSettings)):
        if not isinstance(t, typ):
            raise InvalidInputError(
                f"expected a {typ.__name__}, got {type(t).__name__}")
    m = number("plant.mass_kg", plant.mass_kg, lo=0, lo_open=True)
    number("plant.thrust_coefficient_n_per_a",
         plant.thrust_coefficient_n_per_a, lo=0, lo_open=True)
    kv = number("plant.viscous_friction_n_s_per_m",
              plant.viscous_friction_n_s_per_m, lo=0)
    kc = number("plant.coulomb_friction_n", plant.coulomb_friction_n, lo=0)
    vs = number("plant.coulomb_smoothing_m_per_s",
              plant.coulomb_smoothing_m_per_s, lo=0, lo_open=True)
    number("plant.external_force_n", plant.external_force_n)
    k = number("environment.stiffness_n_per_m", env.stiffness_n_per_m, lo=0)
    d = number("environment.damping_n_s_per_m", env.damping_n_s_per_m, lo=0)
    number("environment.position_m", env.position_m)
    if env.contact not in ("unilateral", "bilateral"):
        invalid("environment.contact", env.contact,
              "'unilateral' or 'bilateral'")
    for name in ("mass_kg", "thrust_n_per_a", "alpha", "beta",
                 "g_dob_rad_s", "g_rfob_rad_s",
                 "c_f_per_kg", "coulomb_smoothing_hat_m_per_s"):
        number(f"loop.{name}", getattr(ctrl, name), lo=0, lo_open=True)
    gv = number("loop.g_v_rad_s", ctrl.g_v_rad_s, lo=0, lo_open=True, allow_inf=True)
    number("loop.current_limit_a", ctrl.current_limit_a, lo=0,
         lo_open=True, allow_inf=True)
    for name in ("viscous_friction_hat_n_s_per_m", "coulomb_friction_hat_n",
                 "position_kp_per_s2", "position_kv_per_s"):
        number(f"loop.{name}", getattr(ctrl, name), lo=0)
    number("loop.disturbance_hat_n", ctrl.disturbance_hat_n)
    implementation(ctrl)

    dur = number("settings.duration_s", st.duration_s, lo=0, lo_open=True)
    ts = number("settings.sample_time_s", st.sample_time_s, lo=0, lo_open=True)
    if ts >= dur:
        invalid("settings.sample_time_s", st.sample_time_s,
              f"< settings.duration_s = {dur:g}")
    if dur / ts > _MAX_SAMPLES:
        invalid("settings.duration_s", st.duration_s,
              f"<= {_MAX_SAMPLES:g} samples of Ts = {ts:g} s")
    if isinstance(st.substeps, bool) or not isinstance(
            st.substeps, (int, np.integer)) or not 1 <= st.substeps <= 100000:
        invalid("settings.substeps", st.substeps, "an integer in [1, 100000]")
    # the run's traces in memory, and its work, bounded before it starts
    if memory:  # a streamed run (rfob_cli.simulation.stream) holds one chunk
        within_memory("settings.duration_s", f"samples (Ts = {ts:g} s)", dur / ts, TRACE_BYTES_PER_SAMPLE)
    within_work("settings.substeps", "samples x sub-steps", dur / ts * st.substeps, MAX_RUN_SUBSTEPS)
    number("settings.initial_gap_m", st.initial_gap_m, lo=0)
    number("settings.approach_overtravel_m", st.approach_overtravel_m, lo=0,
         lo_open=True)
    if st.impact_window_s is not None:
        number("settings.impact_window_s", st.impact_window_s, lo=0)
    for name in ("position_bound_m", "velocity_bound_m_s", "current_bound_a"):
        number(f"settings.{name}", getattr(st, name), lo=0, lo_open=True,
             allow_inf=True)
    if st.force_bound_n is not None:
        number("settings.force_bound_n", st.force_bound_n, lo=0, lo_open=True,
             allow_inf=True)

    # sampling limits
    for name, g in (("loop.g_dob_rad_s", ctrl.g_dob_rad_s),
                    ("loop.g_rfob_rad_s", ctrl.g_rfob_rad_s),
                    ("loop.g_v_rad_s", math.inf if ideal_velocity else gv)):
        if math.isfinite(g) and g * ts > MAX_G_TS:
            invalid(name, g, f"<= {MAX_G_TS:g}/Ts = {MAX_G_TS / ts:g} rad/s "
                  f"(g Ts <= {MAX_G_TS:g} with Ts = {ts:g} s; reduce "
                  "settings.sample_time_s)")
    h = ts / st.substeps
    for name, val, w, what in _rates(m, k, d, kc, kv, vs):
        if w * h > MAX_OMEGA_H:
            invalid(name, val, f"{what} * Ts/N <= {MAX_OMEGA_H:g} (now "
                  f"{w * h:.3g}; increase settings.substeps or reduce "
                  "settings.sample_time_s)")

    # reference
    if ref.kind not in _REF_KINDS:
        invalid("reference.kind", ref.kind, f"one of {_REF_KINDS}")
    if ref.kind == "profile":
        pt = np.asarray(ref.profile_time_s, dtype=np.float64)
        pf = np.asarray(ref.profile_force_n, dtype=np.float64)
        if pt.ndim != 1 or pt.size < 1 or pt.shape != pf.shape:
            invalid("reference.profile_time_s", f"<{pt.size} values>",
                  "as many times as forces, at least one")
        if not (np.all(np.isfinite(pt)) and np.all(np.isfinite(pf))):
            invalid("reference.profile_force_n", "<non-finite entry>",
                  "finite numbers")
        if pt.size > 1 and not np.all(np.diff(pt) > 0):
            invalid("reference.profile_time_s", "<not increasing>",
                  "strictly increasing times")
        if not np.any(pf != 0):
            invalid("reference.profile_force_n", "<all zero>",
                  "at least one nonzero force")
    else:
        a = number("reference.amplitude_n", ref.amplitude_n)
        if a == 0:
            invalid("reference.amplitude_n", ref.amplitude_n, "nonzero")
        number("reference.delay_s", ref.delay_s, lo=0)
        if ref.kind == "ramp":
            number("reference.ramp_time_s", ref.ramp_time_s, lo=0, lo_open=True)
        if ref.kind == "square":
            p = number("reference.period_s", ref.period_s, lo=0, lo_open=True)
            if p < 2 * ts:
                invalid("reference.period_s", ref.period_s,
                      f">= 2 Ts = {2 * ts:g} s")
    number("sensor.encoder_resolution_m", sensor.encoder_resolution_m, lo=0)
    number("sensor.noise_std_m", sensor.noise_std_m, lo=0)
    if isinstance(sensor.seed, bool) or not isinstance(
            sensor.seed, (int, np.integer)) or sensor.seed < 0:
        invalid("sensor.seed", sensor.seed, "an integer >= 0")


# --------------------------------------------------------------------------
# simulation
# --------------------------------------------------------------------------

def kernel_parameters(plant: Plant, env: Environment, ctrl: Loop,
                      settings: SimulationSettings, ref_scale: float = 1.0,
                      sensor: Sensor = Sensor(), ideal_velocity: bool = False) -> np.ndarray:
    """Flat parameter vector of :mod:`rfob_cli.simulation.kernel` (no validation).

    The one place where a :class:`Loop` becomes the kernel's coefficients.
    """
    ts = float(ctrl.sample_time_s if settings.sample_time_s is None else settings.sample_time_s)
    gv = float(ctrl.g_v_rad_s)
    ideal = ideal_velocity or not math.isfinite(gv)
    fb = settings.force_bound_n
    if fb is None:
        fb = 1e6 * max(1.0, abs(ref_scale))
    co = controller_coefficients(replace(ctrl, sample_time_s=ts), ideal_velocity=ideal)
    vals = {
        "M": plant.mass_kg, "KF": plant.thrust_coefficient_n_per_a,
        "kv_frc": plant.viscous_friction_n_s_per_m,
        "kc_frc": plant.coulomb_friction_n,
        "inv_vs": 1.0 / plant.coulomb_smoothing_m_per_s,
        "K_env": env.stiffness_n_per_m, "D_env": env.damping_n_s_per_m,
        "x_env": env.position_m,
        "unilateral": 1.0 if env.contact == "unilateral" else 0.0,
        "M_mn": ctrl.nominal_mass_kg, "K_Fn": ctrl.nominal_thrust_n_per_a,
        "M_hat": ctrl.identified_mass_kg,
        "K_F_hat": ctrl.identified_thrust_n_per_a,
        "g_D": ctrl.g_dob_rad_s, "g_R": ctrl.g_rfob_rad_s,
        "e_D": co.dob.pole, "e_R": co.rfob.pole,
        "ideal_v": 1.0 if ideal else 0.0,
        "e_v": co.velocity.pole,
        "Ts": ts, "C_f": ctrl.c_f_per_kg,
        "kv_hat": ctrl.viscous_friction_hat_n_s_per_m,
        "kc_hat": ctrl.coulomb_friction_hat_n,
        "inv_vs_hat": 1.0 / ctrl.coulomb_smoothing_hat_m_per_s,
        "I_max": ctrl.current_limit_a,
        "K_P": ctrl.position_kp_per_s2, "K_V": ctrl.position_kv_per_s,
        "x_target": env.position_m + settings.approach_overtravel_m,
        "quant": sensor.encoder_resolution_m,
        "substeps": float(settings.substeps),
        "impact_samples": float(int(round(settings.duration_s / ts)) if settings.impact_window_s is None
                                else int(round(settings.impact_window_s / ts))),
        "x_bound": settings.position_bound_m,
        "v_bound": settings.velocity_bound_m_s,
        "I_bound": settings.current_bound_a, "F_bound": fb,
        "F_ext": plant.external_force_n,
        "Fd_hat": ctrl.disturbance_hat_n,
        "b0_D": co.dob.b0, "b1_D": co.dob.b1, "b0_R": co.rfob.b0, "b1_R": co.rfob.b1,
        "b_v": co.velocity.gain,
        "den_force": co.force_denominator_n_per_a, "den_approach": co.approach_denominator_n_per_a,
        "delay": float(co.delay_samples),
    }
    return np.array([float(vals[nm]) for nm in simkernel.PARAM_NAMES])


def initial_state(env: Environment, settings: SimulationSettings
                  ) -> np.ndarray:
    """Plant at rest at ``x_env - gap``, filters at rest; force control
    from the start when the gap is 0."""
    x0 = env.position_m - settings.initial_gap_m
    mode = 1.0 if settings.initial_gap_m == 0 else 0.0
    return np.array([x0, 0.0, x0, 0.0, 0.0, 0.0, mode] + [0.0] * simkernel.MAX_DELAY)


_SIGNAL_TRACE = {"position": "x", "velocity": "v", "current": "I",
                 "F_load_hat": "F_load_hat", "F_dis_hat": "F_dis_hat",
                 "F_load": "F_load"}


def _growth_rate(t, s):
    """Exponential growth rate of |s| from the log of its running maximum
    over (at most) its last six decades of growth."""
    a = np.abs(np.asarray(s, dtype=np.float64))
    a = a[np.isfinite(a)]
    if a.size < 3:
        return math.nan
    tt = t[:a.size]
    env = np.maximum.accumulate(a)
    top = env[-1]
    if not top > 0:
        return math.nan
    idx = np.flatnonzero(env >= top * 1e-6)
    i0 = int(idx[0])
    if tt[-1] - tt[i0] <= 0 or env[i0] <= 0:
        return math.nan
    with np.errstate(all="ignore"):
        return float(math.log(top / env[i0]) / (tt[-1] - tt[i0]))


def _defaults(loop, plant, environment, reference, settings, sensor):
    # what simulate() and monte_carlo() take when an input is not given; the
    # sample time is the loop's (settings may repeat it, not contradict it)
    settings = SimulationSettings() if settings is None else settings
    if settings.sample_time_s is None:
        settings = replace(settings, sample_time_s=loop.sample_time_s)
    elif settings.sample_time_s != loop.sample_time_s:
        raise ParameterError("settings.sample_time_s",
                             f"{settings.sample_time_s!r} differs from the loop's sample time "
                             f"loop.sample_time_s = {loop.sample_time_s!r}: set it on the Loop "
                             "(dataclasses.replace(loop, sample_time_s=...))")
    return (loop.plant() if plant is None else plant,
            loop.environment() if environment is None else environment,
            Reference() if reference is None else reference,
            settings,
            Sensor() if sensor is None else sensor)


def simulate(loop: Loop, plant: Optional[Plant] = None,
             environment: Optional[Environment] = None,
             reference: Optional[Reference] = None,
             settings: Optional[SimulationSettings] = None,
             sensor: Optional[Sensor] = None, *,
             ideal_velocity: bool = False,
             backend: str = "auto",
             position_reference=None) -> SimulationResult:
    """Simulate the sampled DOB/RFOB force-control loop of Fig. 4.

    Parameters
    ----------
    loop : Loop
        What the controller assumes, and its gains.
    plant, environment : Plant, Environment, optional
        The true system (eqs. (6), (40), (41)); default: the loop's own
        (:meth:`Loop.plant`, :meth:`Loop.environment`).
    ideal_velocity : bool, optional
        ``v_m = x'`` instead of the pseudo-derivative ``g_v``.
    reference : Reference, optional
        Force reference (default: 1 N step at contact).
    settings : SimulationSettings, optional
        Time base, approach, bounds (defaults: 1 s, Ts = 0.1 ms, N = 10,
        start in contact).
    sensor : Sensor, optional
        Quantisation and noise (default: ideal).
    backend : {"auto", "c", "python"}
        Loop implementation (``auto``: C if compiled, else Python).
    position_reference : array_like, shape (n_samples,), optional
        Position reference ``x_t[k]`` (m) of the approach mode, one value
        per controller sample, replacing the constant target
        ``x_env + approach_overtravel_m`` (finite values).

    Returns
    -------
    SimulationResult

    Raises
    ------
    InvalidInputError
        A parameter is out of range (see the module docstring for limits).

    Examples
    --------
    >>> from rfob_cli import design, simulate, SimulationSettings
    >>> d = design()
    >>> r = simulate(d.loop, settings=SimulationSettings(duration_s=0.3))
    >>> r.diverged, round(float(r.force_load_n[-1]), 3)
    (False, 1.0)
    """
    plant, environment, reference, settings, sensor = _defaults(
        loop, plant, environment, reference, settings, sensor)
    _validate(plant, environment, loop, reference, sensor, settings, ideal_velocity)
    if backend not in ("auto", "c", "python"):
        invalid("backend", backend, "'auto', 'c' or 'python'")
    ts = settings.sample_time_s
    n = settings.n_samples
    params = kernel_parameters(plant, environment, loop, settings,
                               reference.scale(), sensor, ideal_velocity)
    xref = None
    if position_reference is not None:
        xref = np.asarray(position_reference, dtype=np.float64).reshape(-1)
        if xref.shape != (n,):
            invalid("position_reference", f"<{xref.size} values>",
                  f"one value per sample ({n})")
        if not np.all(np.isfinite(xref)):
            invalid("position_reference", "<non-finite entry>",
                  "finite numbers")
    ref = reference.sample(np.arange(n) * ts)
    noise = None
    if sensor.noise_std_m > 0:
        noise = np.random.default_rng(sensor.seed).standard_normal(n)
        noise *= sensor.noise_std_m
    t0 = _time.perf_counter()
    run = simkernel.run_loop(params, initial_state(environment, settings), n,
                             ref, noise, backend=backend, position_ref=xref)
    wall = _time.perf_counter() - t0
    return result_from_run(run, params, plant, environment, loop,
                           reference, sensor, settings, wall, ideal_velocity)


def divergence_of(run, params, ts: float, growth_rate) -> Optional[Divergence]:
    """The :class:`Divergence` of a kernel run (None: it did not diverge); ``growth_rate(signal)``
    the growth rate of the signal that crossed its bound (:func:`_growth_rate` of its trace)."""
    if not run.reason:
        return None
    signal = simkernel.REASONS[run.reason]
    bound = params[simkernel.param_index(
        {"position": "x_bound", "velocity": "v_bound",
         "current": "I_bound"}.get(signal, "F_bound"))]
    k_bad = run.n_done if signal in ("position", "velocity") else run.n_done - 1
    return Divergence(time_s=k_bad * ts, signal=signal, value=run.bad_value, bound=float(bound),
                      nonfinite=run.nonfinite, growth_rate_per_s=growth_rate(signal))


def result_from_run(run, params, plant, env, ctrl, ref, sensor, st, wall,
                    ideal_velocity=False) -> SimulationResult:
    """A :class:`SimulationResult` from one kernel run (for batch runners)."""
    o = run.outputs
    ts = st.sample_time_s

    def growth(signal):
        tr = o.get(_SIGNAL_TRACE[signal])
        if tr is None:
            return math.nan
        if signal in ("position", "velocity"):
            # the recorded traces hold the state at the start of each
            # sample; append the offending end-of-sample value
            tr = np.append(tr, run.bad_value)
            tt = np.arange(tr.size) * ts
        else:
            tt = o["t"]
        return _growth_rate(tt, tr)

    div = divergence_of(run, params, ts, growth)
    kc = run.k_contact
    return SimulationResult(
        **{trace: o[channel] for _, trace, channel in TRACE_COLUMNS},
        contact_index=kc, contact_time_s=kc * ts if kc >= 0 else math.nan,
        impact_force_n=run.impact_force if kc >= 0 else math.nan,
        impact_time_s=run.impact_k * ts if kc >= 0 and run.impact_k >= 0 else math.nan,
        divergence=div, plant=plant, environment=env,
        loop=ctrl, ideal_velocity=bool(ideal_velocity),
        reference=ref, sensor=sensor, settings=st, backend=run.backend,
        wall_time_s=wall)


# --------------------------------------------------------------------------
# designed closed-loop model, eq. (28)
# --------------------------------------------------------------------------

@frozen
class ClosedLoopModel:
    """Designed closed loop ``F_hat_load / F_ref`` of eq. (28), with the
    ``M_m`` factor of the numerator restored (docs/paper-notes.md, misprint 1)::

        C_f M alpha g (D s + K)
        ----------------------------------------------------------------
        M s^3 + (M alpha g + D) s^2 + (C_f M alpha g D + K) s + C_f M alpha g K

    DC gain 1 whenever ``K > 0`` (for ``K = 0`` it reduces to eq. (12)).

    Attributes
    ----------
    mass_kg, alpha_g_rad_s, force_gain_per_kg : float
        ``M_m``, ``alpha g``, ``C_f``.
    damping_n_s_per_m, stiffness_n_per_m : float
        ``D_env``, ``K_env``.
    """

    mass_kg: float
    alpha_g_rad_s: float
    force_gain_per_kg: float
    damping_n_s_per_m: float
    stiffness_n_per_m: float

    @classmethod
    def from_loop(cls, loop: Loop, plant: Optional[Plant] = None,
                  environment: Optional[Environment] = None) -> "ClosedLoopModel":
        """Eq. (28) of a loop, on its design plant and environment by
        default (``alpha g`` = the loop's ``alpha`` on that plant times
        ``g_DOB``)."""
        plant = loop.plant() if plant is None else plant
        environment = loop.environment() if environment is None else environment
        return cls(plant.mass_kg,
                   true_alpha(loop, plant) * loop.g_dob_rad_s,
                   loop.c_f_per_kg,
                   environment.damping_n_s_per_m,
                   environment.stiffness_n_per_m)

    def _monic(self):
        m, ag, cf = self.mass_kg, self.alpha_g_rad_s, self.force_gain_per_kg
        d, k = self.damping_n_s_per_m, self.stiffness_n_per_m
        den = np.array([1.0, *eq28_coefficients(m, ag, cf, d, k)])
        num = np.array([cf * ag * d, cf * ag * k])
        return num, den

    def numerator(self) -> np.ndarray:
        """Numerator coefficients (descending powers), eq. (28)."""
        return self._monic()[0] * self.mass_kg

    def denominator(self) -> np.ndarray:
        """Denominator coefficients (descending powers), eq. (28)."""
        return self._monic()[1] * self.mass_kg

    def poles(self) -> np.ndarray:
        """Closed-loop poles (rad/s) of ``F_hat_load / F_ref``.

        With ``K = 0`` the root ``s = 0`` of the cubic cancels the zero of
        ``D s`` (the unregulated position mode) and is left out: the force
        loop is eq. (12)."""
        den = self._monic()[1]
        if self.stiffness_n_per_m == 0.0:
            den = den[:-1]
        return np.roots(den)

    def state_space(self):
        """Controllable-canonical ``(A, B, C)`` (strictly proper, D = 0)."""
        num, den = self._monic()
        a = np.zeros((3, 3))
        a[0, 1] = a[1, 2] = 1.0
        a[2, :] = -den[:0:-1]
        b = np.array([0.0, 0.0, 1.0])
        c = np.array([num[1], num[0], 0.0])
        return a, b, c

    def response(self, f_ref, sample_time_s: float) -> np.ndarray:
        """Output at the sample instants for ``f_ref`` held over each
        sample (exact ZOH discretisation), zero initial state."""
        return model_response(self, f_ref, sample_time_s)

    def true_response(self, f_ref, sample_time_s: float) -> np.ndarray:
        """What the true force is compared with: eq. (28) describes ``F_hat_load`` only, the same
        response (the true force legitimately leads it, :class:`ValidationTolerance`)."""
        return self.response(f_ref, sample_time_s)

    label: ClassVar[str] = "eq. (28) model"
    """How reports name this model."""
    column: ClassVar[str] = "eq. (28) model"
    """Its column heading in tables."""
    kind: ClassVar[str] = "eq28"
    """Its key in JSON (``result.judged_against``)."""
    reason_name: ClassVar[str] = "model (28)"
    unstable_name: ClassVar[str] = "designed model (28)"
    """How the reasons of a :class:`ValidationReport` name it (as since version 1)."""


@frozen(eq=False)
class SampledLoopModel:
    """The implemented loop's linear sampled model, as the reference of :func:`validate`.

    The closed loop the kernel runs (:func:`rfob_cli.analysis.sampled.sampled_loop`: the plant
    integrated by the kernel's sub-steps, the velocity filter, DOB and RFOB as discretised, the
    computation delay) on the *design* plant and environment, linear, from rest: its output is the
    ``F_load_hat`` the kernel records.  A linear run on the design plant follows it to rounding
    (~1e-11 of the step); what a simulation adds to it (plant mismatch, friction, saturation,
    noise, the impact of an approach, a unilateral contact) is what the deviation measures.

    Attributes
    ----------
    sampled : SampledLoop
        The model (its ``loop`` carries the sample time).
    """

    sampled: Any
    label: ClassVar[str] = "sampled-loop model"
    column: ClassVar[str] = "sampled loop"
    kind: ClassVar[str] = "sampled"
    reason_name: ClassVar[str] = "the sampled-loop model"
    unstable_name: ClassVar[str] = "the sampled-loop model"

    @classmethod
    def from_loop(cls, loop: Loop, *, substeps: int = 10, ideal_velocity: bool = False) -> "SampledLoopModel":
        """The model of ``loop`` as :func:`simulate` runs it (``substeps`` plant sub-steps a sample).

        The RFOB's friction and disturbance models are left out: the design plant has neither, and
        where the true plant has them the models cancel them (their mismatch is what a run adds).
        """
        from rfob_cli.analysis.sampled import sampled_loop

        ideal = replace(loop, viscous_friction_hat_n_s_per_m=0.0, coulomb_friction_hat_n=0.0, disturbance_hat_n=0.0)
        return cls(sampled_loop(ideal, ideal_velocity=ideal_velocity, substeps=substeps, margins=False))

    def poles(self) -> np.ndarray:
        """s-equivalents ``ln(z)/Ts`` of the closed-loop poles [rad/s]; the poles at ``z = 0`` (the
        measurement and delay-line states, pure delays) are left out."""
        return np.array([p for p, z in zip(self.sampled.poles_s, self.sampled.poles_z) if z != 0], dtype=complex)

    def response(self, f_ref, sample_time_s: float) -> np.ndarray:
        """``F_load_hat`` at the samples for ``f_ref`` (one value a sample), from rest.

        Raises
        ------
        ValueError
            ``sample_time_s`` is not the model's sample time.
        """
        self._check(sample_time_s)
        return self.sampled.response(f_ref, estimate=True)

    def true_response(self, f_ref, sample_time_s: float) -> np.ndarray:
        """The true force ``F_load = K x + D v`` at the samples, from rest (as :meth:`response`)."""
        self._check(sample_time_s)
        return self.sampled.response(f_ref)

    def _check(self, sample_time_s: float) -> None:
        ts = self.sampled.sample_time_s
        if not abs(float(sample_time_s) - ts) <= 1e-12 * ts:
            raise ValueError(f"the sampled-loop model runs at Ts = {ts:g} s, not {sample_time_s:g} s")


def _discretise(model: ClosedLoopModel, ts: float):
    a, b, c = model.state_space()
    # balance the companion form: z = (w^2 x1, w x2, x3) with w the poles' scale makes every entry
    # O(w) (the companion matrix itself spans w^0..w^3, which costs digits in the exponential)
    w = float(abs(np.prod(np.roots(np.r_[1.0, -a[2, ::-1]]))) ** (1.0 / 3.0)) or 1.0
    t = np.array([w * w, w, 1.0])
    a = a * t[:, None] / t[None, :]
    b = b * t
    c = c / t
    aug = np.zeros((4, 4))
    aug[:3, :3] = a * ts
    aug[:3, 3] = b * ts
    e = expm(aug)
    return e[:3, :3], e[:3, 3], c


def model_response(model: ClosedLoopModel, f_ref, sample_time_s: float
                   ) -> np.ndarray:
    """Sampled response of eq. (28) to a held input, numpy only.

    The model's canonical state space is discretised exactly for a held
    input (ZOH, matrix exponential by scaling and squaring) and its response
    evaluated in blocks (:func:`rfob_cli.numerics.linalg.discrete_response`):
    exact whatever the poles, repeated ones included.  (Until version 0.1.0
    this used partial fractions, which lose every digit when poles nearly
    coincide: ``eta = 1, xi = 1`` gives a triple pole, and a model overshoot
    of 8.6e7 % was reported for it.)
    """
    u = np.asarray(f_ref, dtype=np.float64).reshape(-1)
    phi, gam, c = _discretise(model, float(sample_time_s))
    return discrete_response(phi, gam, c, u)


# --------------------------------------------------------------------------
# validation against the model
# --------------------------------------------------------------------------

@frozen
class ValidationTolerance:
    """Acceptance limits of :func:`validate`, as fractions of ``max|F_ref|``.

    Defaults: RMS deviation from the eq. (28) response <= 5 %, maximum
    deviation <= 20 % (loose enough for the impact transient of an approach
    and for the hidden modes at ``s = -g`` that a finite ``g_v`` excites),
    steady-state error <= 2 % (the 2 % settling band), and the response must
    have settled (stayed in the band) over at least the last 10 % of the
    force-control window.  The deviation limits apply to the RFOB estimate
    ``F_load_hat``, the output eq. (28) describes.  The true force is held
    to the steady-state and settling criteria only: even in the ideal case
    (alpha = beta, g_DOB = g_RFOB = g, ideal velocity) ``F_load_hat =
    g/(s+g) F_load``, so the true force's transient legitimately leads the
    model (by ~7 % of the step for the reference design) and includes the
    impact of an approach; its deviations are reported, not judged.
    The sampled loop of the reference design with ideal velocity meets the
    model to ~61 Ts x the step (0.6 % at Ts = 0.1 ms), far inside these.
    """

    rms_fraction: float = 0.05
    max_fraction: float = 0.20
    steady_state_fraction: float = 0.02
    settling_band: float = 0.02
    settled_tail_fraction: float = 0.10


@frozen(eq=False)
class ValidationReport:
    """Simulated force (estimate and true) against a model (eq. (28) or the sampled loop).

    Attributes
    ----------
    validated : bool
        All criteria met.
    reasons : tuple of str
        Why not (empty when validated).
    model : ClosedLoopModel or SampledLoopModel
        The model judged against (its ``label`` names it).
    model_poles : ndarray
    time_s : ndarray
        Time since contact of the compared samples.
    model_force_n : ndarray
        Model response on those samples.
    estimate_info, true_info, model_info : StepInfo or None
        Step metrics of ``F_load_hat``, ``F_load`` and the model (None for
        square references or a diverged run).
    rms_deviation_estimate_n, max_deviation_estimate_n : float
    rms_deviation_true_n, max_deviation_true_n : float
        Deviations from the model over the force-control window.
    steady_state_error_n : float
        ``F_ref_final - mean(F_load_hat over the last 5 %)``.
    force_scale_n : float
        ``max|F_ref|``, the scale of the tolerances.
    tolerance : ValidationTolerance
    divergence : Divergence or None
    """

    validated: bool
    reasons: tuple
    model: ClosedLoopModel
    model_poles: np.ndarray
    time_s: np.ndarray
    model_force_n: np.ndarray
    estimate_info: Optional[StepInfo]
    true_info: Optional[StepInfo]
    model_info: Optional[StepInfo]
    rms_deviation_estimate_n: float
    max_deviation_estimate_n: float
    rms_deviation_true_n: float
    max_deviation_true_n: float
    steady_state_error_n: float
    force_scale_n: float
    tolerance: ValidationTolerance
    divergence: Optional[Divergence]

    def summary(self) -> dict:
        """Plain scalars (for JSON / tables); the step metrics under
        :class:`StepInfo`'s field names."""
        return {
            "validated": self.validated,
            "reasons": list(self.reasons),
            "model_poles": [complex(p) for p in self.model_poles],
            "rms_deviation_estimate_n": self.rms_deviation_estimate_n,
            "max_deviation_estimate_n": self.max_deviation_estimate_n,
            "rms_deviation_true_n": self.rms_deviation_true_n,
            "max_deviation_true_n": self.max_deviation_true_n,
            "steady_state_error_n": self.steady_state_error_n,
            "force_scale_n": self.force_scale_n,
            "estimate": None if self.estimate_info is None else asdict(self.estimate_info),
            "true": None if self.true_info is None else asdict(self.true_info),
            "model": None if self.model_info is None else asdict(self.model_info),
        }


def validate(result: SimulationResult,
             model: Optional[ClosedLoopModel] = None,
             tolerance: Optional[ValidationTolerance] = None
             ) -> ValidationReport:
    """Compare a run with a model of the designed loop.

    Parameters
    ----------
    result : SimulationResult
    model : ClosedLoopModel or SampledLoopModel, optional
        The model the run must follow: the paper's eq. (28)
        (:class:`ClosedLoopModel`) or the implemented loop's linear sampled
        model (:class:`SampledLoopModel`, what ``rfob simulate`` judges by
        default); default :meth:`ClosedLoopModel.from_loop` of the run's own
        plant, environment and controller.
    tolerance : ValidationTolerance, optional

    Returns
    -------
    ValidationReport
        Not validated when the run diverged, never reached contact, the
        model is unstable, a deviation exceeds its tolerance, the steady-state
        error is too large or the response does not settle.

    Examples
    --------
    >>> from rfob_cli import ClosedLoopModel, design, simulate, validate, SimulationSettings
    >>> loop = design().loop
    >>> rep = validate(simulate(loop, settings=SimulationSettings(duration_s=0.3)), ClosedLoopModel.from_loop(loop))
    >>> rep.validated, rep.reasons
    (True, ())
    """
    if model is None:
        model = ClosedLoopModel.from_loop(result.loop, result.plant, result.environment)
    tol = ValidationTolerance() if tolerance is None else tolerance
    return _validate_against(result, model, tol, None)


def _validate_against(result, model, tol, ym_full, cache=None):
    """:func:`validate` with an optional precomputed model response
    ``ym_full`` to the reference played from contact, and a ``cache`` dict
    for the model's poles and step metrics (batches: one model, many runs).
    """
    if cache is None:
        cache = {}
    poles = cache.get("poles")
    if poles is None:
        poles = cache["poles"] = model.poles()
    reasons = _early_reasons(model, poles, result.divergence, result.contact_index, result.time_s.size)
    scale = result.reference.scale()
    if result.diverged or not _judgeable(result.contact_index, result.time_s.size):
        return _unjudged(reasons, model, poles, scale, tol, result.divergence)
    kc = result.contact_index
    ts = result.settings.sample_time_s
    fr = result.force_ref_n[kc:]
    fh = result.force_load_hat_n[kc:]
    ft = result.force_load_n[kc:]
    tau = np.arange(fr.size) * ts
    if ym_full is None:
        ym = model.response(fr, ts)
    else:
        ym = ym_full[:fr.size]
    if isinstance(model, ClosedLoopModel):
        yt = ym
    elif ym_full is None:
        yt = model.true_response(fr, ts)
    else:  # a batch: one reference played from contact, the true response computed once
        if cache.get("true") is None or cache["true"].size < fr.size:
            cache["true"] = model.true_response(result.reference.sample(np.arange(ym_full.size) * ts), ts)
        yt = cache["true"][:fr.size]
    dh, dt = fh - ym, ft - yt
    rms_h, max_h = float(np.sqrt(np.mean(dh * dh))), float(np.max(np.abs(dh)))
    rms_t, max_t = float(np.sqrt(np.mean(dt * dt))), float(np.max(np.abs(dt)))
    final = result.reference.final_value()
    steps = None
    if math.isfinite(final):
        tail = max(1, int(0.05 * fh.size))
        kw = dict(initial_value=0.0, final_value=final, reference=final,
                  settling_threshold=tol.settling_band,
                  settled_tail_fraction=tol.settled_tail_fraction)
        info_h = _measured_final(step_info(tau, fh, **kw), fh, tail, final)
        info_t = _measured_final(step_info(tau, ft, **kw), ft, tail, final)
        key = ("info", ym.size)
        info_m = cache.get(key)
        if info_m is None:
            info_m = cache[key] = _measured_final(step_info(tau, ym, **kw), ym, tail, final)
        steps = (info_h, info_t, info_m)
    return _judged(reasons, model, poles, scale, tol, tau, ym, (rms_h, max_h, rms_t, max_t), final, steps)


MIN_CONTACT_SAMPLES = 2
"""Samples of force control (from contact on) a run needs to be compared with the model."""


def _judgeable(contact_index: int, n_samples: int) -> bool:
    """Whether the run reached contact with at least :data:`MIN_CONTACT_SAMPLES` samples left."""
    return 0 <= contact_index <= n_samples - MIN_CONTACT_SAMPLES


def _early_reasons(model, poles, divergence, contact_index, n_samples) -> list:
    """The reasons of a :class:`ValidationReport` known before the traces are compared."""
    reasons = []
    if not np.all(poles.real < 0):
        reasons.append(f"{model.unstable_name} is not stable: poles "
                       + ", ".join(f"{p:.4g}" for p in poles))
    if divergence is not None:
        reasons.append("unstable: " + divergence.message)
    if contact_index < 0:
        reasons.append("no contact: force control never started")
    elif not _judgeable(contact_index, n_samples):
        reasons.append(f"contact at the last {n_samples - contact_index} sample(s): too little force control "
                       f"to compare with the model (at least {MIN_CONTACT_SAMPLES}); simulate longer")
    return reasons


def _unjudged(reasons, model, poles, scale, tol, divergence) -> "ValidationReport":
    """The report of a run that diverged or never reached contact."""
    nan, empty = math.nan, np.empty(0)
    return ValidationReport(False, tuple(reasons), model, poles, empty, empty, None, None, None,
                            nan, nan, nan, nan, nan, scale, tol, divergence)


def _judged(reasons, model, poles, scale, tol, tau, ym, deviations, final, steps) -> "ValidationReport":
    """The report of a run compared from contact: ``deviations`` (RMS, max of F_load_hat; RMS, max
    of F_load) from the model, ``steps`` the step metrics (F_load_hat, F_load, model; their
    steady-state values the means of the last 5 %) or None (no final reference)."""
    rms_h, max_h, rms_t, max_t = deviations
    for what, val, lim in (("RMS deviation of F_load_hat", rms_h,
                            tol.rms_fraction),
                           ("max deviation of F_load_hat", max_h,
                            tol.max_fraction)):
        if not val <= lim * scale:
            reasons.append(f"deviates from {model.reason_name}: {what} = {val:.3g} N "
                           f"> {lim:g} x {scale:.3g} N")
    info_h = info_t = info_m = None
    sse = math.nan
    if steps is not None:
        info_h, info_t, info_m = steps
        sse = info_h.steady_state_error
        if not abs(sse) <= tol.steady_state_fraction * scale:
            reasons.append(f"steady-state error {sse:.3g} N exceeds "
                           f"{tol.steady_state_fraction:g} x {scale:.3g} N")
        sse_t = info_t.steady_state_error
        if not abs(sse_t) <= tol.steady_state_fraction * scale:
            reasons.append(f"steady-state error of the true force "
                           f"{sse_t:.3g} N exceeds "
                           f"{tol.steady_state_fraction:g} x {scale:.3g} N")
        for what, info in (("F_load_hat", info_h), ("true F_load", info_t)):
            if not info.settled:
                reasons.append(
                    f"does not settle: {what} not within "
                    f"{100 * tol.settling_band:g} % of {final:g} N over the "
                    f"last {100 * tol.settled_tail_fraction:g} % of the run")
    return ValidationReport(not reasons, tuple(reasons), model, poles, tau, ym,
                            info_h, info_t, info_m, rms_h, max_h, rms_t, max_t,
                            sse, scale, tol, None)


# --------------------------------------------------------------------------
# profile CSV
# --------------------------------------------------------------------------

def _measured_final(info: StepInfo, y: np.ndarray, tail: int, reference: float) -> StepInfo:
    """Rise, settling and overshoot are measured against the reference (the
    commanded force); the steady-state value is what the signal reached, the
    mean of its last ``tail`` samples, and the error is reference minus it."""
    from dataclasses import replace

    value = float(np.mean(y[-tail:]))
    return replace(info, steady_state_value=value, steady_state_error=reference - value)


def load_profile_csv(path) -> Reference:
    """Read a force profile ``time_s, force_n`` from a CSV file.

    Accepted: comma (or semicolon / whitespace) separated, two numeric
    columns; an optional header line whose cells are not numbers; blank lines
    and lines starting with ``#`` ignored.  Times must be finite, >= 0 and
    strictly increasing; forces finite, not all zero.

    Returns
    -------
    Reference
        ``kind="profile"``.

    Raises
    ------
    rfob_cli.errors.DataError
        Unreadable file, wrong number of columns, non-numeric or non-finite
        cell, non-increasing time; the message gives file, line and column.

    Examples
    --------
    >>> import os, tempfile
    >>> from rfob_cli import load_profile_csv
    >>> path = os.path.join(tempfile.mkdtemp(), 'ref.csv')
    >>> _ = open(path, 'w').write('t,F_ref\\n0,0\\n0.1,1\\n0.2,1\\n')
    >>> ref = load_profile_csv(path)
    >>> ref.kind, ref.profile_force_n
    ('profile', (0.0, 1.0, 1.0))
    """
    from rfob_cli.errors import DataError

    try:
        with open(path, encoding="utf-8-sig") as fh:
            lines = fh.read().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: cannot read profile: {exc}") from None
    times, forces = [], []
    header_done = False
    cols = ("time_s", "force_n")
    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        sep = "," if "," in line else (";" if ";" in line else None)
        cells = [c.strip() for c in line.split(sep)]
        if len(cells) != 2:
            raise DataError(f"{path}: line {lineno}: expected 2 columns "
                            f"(time_s, force_n), found {len(cells)}")
        vals = []
        bad = None
        for col, cell in enumerate(cells, start=1):
            try:
                vals.append(float(cell))
            except ValueError:
                bad = (col, cell)
                break
        if bad is not None:
            if not header_done and not times:
                header_done = True   # a header line
                continue
            raise DataError(f"{path}: line {lineno}, column {bad[0]} "
                            f"({cols[bad[0] - 1]}): {bad[1]!r} is not a "
                            "number")
        header_done = True
        for col, val in enumerate(vals, start=1):
            if not math.isfinite(val):
                raise DataError(f"{path}: line {lineno}, column {col} "
                                f"({cols[col - 1]}): {val!r} is not finite")
        if vals[0] < 0:
            raise DataError(f"{path}: line {lineno}, column 1 (time_s): "
                            f"{vals[0]!r} is negative")
        if times and not vals[0] > times[-1]:
            raise DataError(f"{path}: line {lineno}, column 1 (time_s): "
                            f"{vals[0]!r} does not increase (previous "
                            f"{times[-1]!r})")
        times.append(vals[0])
        forces.append(vals[1])
    if not times:
        raise DataError(f"{path}: no data rows (expected time_s, force_n)")
    if not any(f != 0 for f in forces):
        raise DataError(f"{path}: column 2 (force_n): all forces are zero")
    return Reference(kind="profile", profile_time_s=tuple(times),
                     profile_force_n=tuple(forces))
