"""Adaptive RFOB force control, Fig. 6: identify, then re-design by Sec. IV.

The engine of ``rfob adapt``.  A scenario is simulated on the sampled loop
of :mod:`rfob_cli.simulation.run` (C kernel, or its Python twin) while the
identification of Sec. V runs on every sample:

1. free motion under position control (Table II: ``K_P = 1200``,
   ``K_V = 90``), tracking a multisine *excitation* well away from the wall,
   while the plant ``delta_nc = [M_m, k_vsc, k_clmb, F_d]`` is identified
   (eq. (42), RLS with forgetting and projection, eqs. (43)-(44));
   once the estimates converge the DOB and RFOB take the identified plant:
   ``M_mn = alpha M_hat`` (``K_Fn = K_F``), RFOB mass ``M_hat``, friction
   ``k_vsc_hat``, ``k_clmb_hat`` and constant disturbance ``F_d_hat``
   (``beta = alpha``, docs/paper-notes.md, "Convention: perfect identification");
2. an approach at constant speed (a position ramp past the wall), contact
   (ideal detector ``x >= x_env``, as the simulator), force control
   ``a_des = C_f (F_ref - F_load_hat)`` while the environment
   ``delta_c = [D_env, K_env, F_d]`` is identified (eq. (45), RLS eqs.
   (46)-(47)) from the RFOB estimate formed with the identified plant;
3. once the environment estimates converge -- but not within
   ``no_update_window_s`` after contact (the impact transient, Sec. V and
   Fig. 12a: "the parameters should be updated when they converge", "not
   updated during the transition"), and only after ``contact_hold_s`` of
   uninterrupted contact (a re-design during a bounce would start the
   slower loop in free space) -- the loop is re-designed by Sec. IV:
   ``design(make_inputs(design_env, mass=M_hat, d_env=D_hat, k_env=K_hat,
   gv=g_v, alpha=alpha))``; ``alpha`` is the scenario's, so
   ``g_DOB = g_RFOB = (alpha g)/alpha`` and the new ``C_f`` are applied.

Each kind of update happens at most once per free / contact episode.

Identification, as run "online"
-------------------------------
The regressors are those of :mod:`rfob_cli.identification.identify` (same
definitions and options, :class:`~rfob_cli.identification.identify.IdentificationOptions`):
``u = K_Fn (I_{k-1} + I_k)/2`` (ZOH pairing), central differences of the
*measured* position for ``x''`` and ``x'``, a Savitzky-Golay derivative
over ``+-m`` samples inside ``sigma(x') = tanh(x'/v_s)``, every channel
through the same low-pass ``(lambda/(s + lambda))^n`` started at rest at
the start of every usable stretch, and the RLS is the helper's
:func:`~rfob_cli.identification.identify.recursive_least_squares` (projection
``"conditional"`` by default).  A row refers to sample ``k`` and needs the
measurements up to ``k + m``: online, its estimate is available at sample
``k + m`` and a controller update computed from it is applied from sample
``k + d``, ``d = m + 1`` (one sample of computation).  With the defaults
(2 ms window, Ts = 0.1 ms) ``m = 10``, ``d = 11`` (1.1 ms).

Rows used (each regression restarts at the start of its episode, i.e.
of each stretch of position or force control).  Plant (eq. (42)): every
sample of the stencil ``k-m..k+m`` under position control and away from
the wall (measured ``y < x_env``).
Environment (eq. (45)): every sample of the stencil under force control and
in contact (``y >= x_env``: a bounce leaves rows out; the ideal contact
detector of the simulator).  Rows within ``transition_guard_s`` *after*
the start of such a stretch are skipped (the stretch is only known to have
started, not to be about to end: the guard is causal, unlike the two-sided
guard of the off-line :func:`~rfob_cli.identification.identify.identify`).  The
environment regression's output
``u_c = F[u] - F[rho_nc]^T delta_nc_applied`` uses the plant the
controller applies in that episode (the RFOB's own plant).

Bounds of the projection (a priori, so that they are causal): unless set in
the options, mass ``[0.1, 10] M_0``, ``k_vsc`` in ``[0, 10 M_0 g_v]``,
``k_clmb`` in ``[0, F_max]``, ``F_d`` in ``[-F_max, F_max]`` with ``M_0``
the initial mass estimate and ``F_max = K_Fn I_max`` (``I_max`` the
current limit, or ``100 M_0 g`` without one); ``D_env`` in
``[0, 10 M_0 g_v]``, ``K_env`` in ``[0, 100 M_0 g_v^2]``, offset within
``+-(F_max + K_max (|x_env| + 0.1 m))``.

Convergence test (causal): at row ``j`` every estimate has stayed within
``rtol * max(|delta_j|, scale_j)`` of ``delta_j`` over the last
``convergence_hold_s`` of rows (``rtol = convergence_rtol``, ``scale_j =
RMS(u)/RMS(rho_i)`` over the rows so far: the change that moves the
predicted force by ``rtol`` of its RMS), the rows of that window excite the
regression (condition number of the correlation matrix of the centred
non-constant regressors ``<= excitation_condition_max``, and the position
spread of the window above ten encoder steps), and ``j`` is at least
``min_identification_s`` after the start of the free episode (plant) or
``no_update_window_s`` after contact (environment).  A stalled estimate
(no excitation) therefore never counts as converged.

Simulation in segments, and why it equals the online loop
---------------------------------------------------------
Identification is causal and the controller changes only at an update, so
the online scheme is simulated exactly in segments.  From the committed
state at sample ``k0`` the kernel runs the current controller to the next
scheduled event (a commanded release to position control, or the end);
the identification runs over the committed log plus this trial; the first
update whose row is available after ``k0`` is found; the kernel is re-run
from ``k0`` to that sample (deterministic: the same samples, and the state
there), the controller is switched and the loop continues.  The samples
before an update depend only on data before it (causality), so the result
is the online loop's, sample for sample.  Trials are run with a
look-ahead (1 s, doubled while nothing happens, reset after an update; in
force control once the episode's re-design is done, straight to the next
scheduled event), which bounds the simulation wasted past an update.  One
qualification: the helper's RLS takes ``Gamma(0)`` isotropic in coordinates
normalised by the statistics (column means and RMS) of the rows it is
given, so its prior -- ``1/initial_covariance = 1e-6`` of a normalised row
-- depends on rows later than the current one.  Without projection events
this moves the estimates by ``~1e-6 / n`` relative after ``n`` rows; with
events in the first, wild updates of the weak prior, the *shape* of
``Gamma(0)`` changes which components are frozen there and the effect
decays only with the forgetting memory (measured: ~5e-4 relative).  The
decisions (a 1 % band held for 0.3 s) are insensitive to either.
``tests/test_adaptive.py`` checks the engine against a brute-force online
loop written from this docstring (kernel stepped one sample per call, each
row filtered and put through a sequential information-form RLS of eq. (43)
as soon as its last measurement is in, the convergence test on every row,
updates from the next sample) on two 0.3 s scenarios (free motion with a
plant update, then contact; contact with a re-design), with projection off
and negligible priors: same update samples, identical samples (bit for
bit) up to the first update, estimates to 1e-6 and trajectories to 1e-6
after it.

The *fixed* design (:func:`run_fixed`) is the same scenario with the
environment re-design disabled: the plant is identified in free motion and
applied with ``alpha = beta = 2``, ``g = 500``, ``C_f = 1.25`` -- exactly the
paper's Fig. 11(b) ("the plant parameters are identified in free motion,
and DOB and RFOB are designed by using alpha = 2 and beta = 2").
:func:`run_comparison` computes both, sharing the common prefix (the two
runs are identical up to the re-design).

Scenarios
---------
:func:`scenario_horizontal` (default; Fig. 11(b) against Fig. 12): Table II
horizontal axis, ``M = 3.02 kg``, ``K_F = 0.5 N/A``, ``g_v = 1000 rad/s``,
``Ts = 0.1 ms``; friction ``k_vsc = 4 N s/m``, ``k_clmb = 1 N``; a stiff
environment (an aluminium box: ``K = 2e4 N/m``, ``D = 5 N s/m``);
initial mass estimate 2.5 kg (no friction model); current limit 5 A
(2.5 N, a small linear motor).  With the convention of docs/paper-notes.md the Fig. 11(b)
design (``alpha g = 1000``, ``C_f = 1.25``) is unstable in eq. (28) for
``K > ~2.7e3 N/m`` at ``D = 2`` (~6.8e3 at the scenario's ``D = 5``) and violates (5); the current limit turns the unstable
linear loop into a bounded oscillation (the rig's Fig. 11(b)).  Timing:
4 s of multisine excitation 15 mm from the wall, a 10 mm/s approach (contact
at about 5.6 s), a 2 N force step from contact, 15 s in all.
:func:`scenario_vertical` (Fig. 10): ``M = 0.81 kg``, gravity along the
axis, force control (a sponge) from 0 to 5 s with a nominal plant, a
commanded release to position control with excitation (the plant is
identified, gravity included in ``F_d``) and a new approach, force control
again from about 10 s with the identified plant; ``g = 500 rad/s``,
``C_f = 5``, ``alpha = 1`` (no environment re-design, as the paper).

Results (``tests/test_adaptive.py``; ``benchmarks/bench_adapt.py``).
Horizontal: plant applied at 1.001 s (``M = 3.0192 kg``, ``k_vsc =
4.000``, ``k_clmb = 1.000``), contact at 5.575 s, re-design at 6.678 s
(``D = 5.62 N s/m``, ``K = 2.002e4 N/m``: ``alpha g = 500 rad/s``, ``g =
250 rad/s``, ``C_f = 2.222e-3 1/kg``; on the true values ``design`` gives
``500`` and ``2.219e-3``).  Late (last 2 s) peak-to-peak force: fixed
0.305 N (a 22 Hz limit cycle, envelope decay ~0.1/s, not settled, mean
error 0.086 N), adaptive 1e-10 N (settled 1.83 s after contact, error
1e-5 N); the impact peak, 3.74 N (87 % over 2 N), is common to both.
Vertical: ``M = 0.8102 kg``, ``F_d = -7.943 N`` (``-M g``), force error
1.08 N before the identification, 3e-4 N (mean of the last second) after.
Speed (2-core Xeon, C kernel): :func:`run_comparison` of the default
scenario ~0.27 s in-process (0.42 s with both runs' estimate traces).
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field, replace
from typing import Callable, Optional

import numpy as np

from rfob_cli.simulation import kernel as simkernel
from rfob_cli.identification.identify import (IdentificationOptions,
                                              recursive_least_squares)
from rfob_cli.identification.regressors import channels, sigma_half_width
from rfob_cli.loop.model import Env, Loop
from rfob_cli.simulation.run import (Environment, Plant, Reference, true_alpha,
                                 Sensor, SimulationSettings,
                                 kernel_parameters)
from rfob_cli.loop.validation import ParameterError
from rfob_cli.loop.validation import number
from rfob_cli.records import frozen

__all__ = [
    "Excitation",
    "AdaptiveScenario",
    "UpdateEvent",
    "Episode",
    "AdaptiveResult",
    "ResponseMetrics",
    "Comparison",
    "scenario_horizontal",
    "scenario_vertical",
    "run_adaptive",
    "run_fixed",
    "run_comparison",
    "response_metrics",
    "compare",
    "approach_path",
    "FrictionLimitCycle",
    "friction_limit_cycle",
    "GRAVITY_M_S2",
    "ESTIMATE_NAMES",
]

#: Standard gravity [m/s^2] of the vertical scenario.
GRAVITY_M_S2 = 9.80665

#: Per-sample estimate traces of :class:`AdaptiveResult` (eqs. (42), (45)).
ESTIMATE_NAMES = ("mass_kg", "viscous_friction_n_s_per_m",
                  "coulomb_friction_n", "disturbance_n",
                  "damping_n_s_per_m", "stiffness_n_per_m", "offset_n")

_RECORD = ("x", "F_ref", "F_load", "F_load_hat", "I")
#: First look-ahead of a trial kernel run [s] (doubled while no update is
#: found, reset after one): bounds the simulation wasted past an update.
_LOOKAHEAD_S = 1.0


# --------------------------------------------------------------------------
# scenario
# --------------------------------------------------------------------------

@frozen
class Excitation:
    """Multisine position excitation in free motion.

    ``x_e(t) = w(t) sum_i a_i sin(2 pi f_i (t - t_0) + phi_i)`` for
    ``t_0 <= t <= t_0 + T``, ``w`` a raised-cosine fade-in and fade-out of
    ``fade_s``; 0 outside.  Added to the waypoint path.

    Attributes
    ----------
    start_s, duration_s : float
        ``t_0`` and ``T`` [s].
    amplitudes_m, frequencies_hz, phases_rad : tuple of float
        ``a_i`` [m], ``f_i`` [Hz], ``phi_i`` [rad] (same length).
    fade_s : float
        Fade time [s] (``2 fade_s <= T``).
    """

    start_s: float = 0.0
    duration_s: float = 4.0
    amplitudes_m: tuple = (3e-3, 1e-3, 3e-4)
    frequencies_hz: tuple = (0.5, 1.7, 3.1)
    phases_rad: tuple = (0.0, 1.1, 2.0)
    fade_s: float = 0.25

    def sample(self, t: np.ndarray) -> np.ndarray:
        """``x_e`` at times ``t`` [s]."""
        t = np.asarray(t, dtype=np.float64)
        s = t - self.start_s
        on = (s >= 0.0) & (s <= self.duration_s)
        x = np.zeros_like(t)
        for a, f, p in zip(self.amplitudes_m, self.frequencies_hz,
                           self.phases_rad):
            x += a * np.sin(2.0 * math.pi * f * s + p)
        w = np.ones_like(t)
        if self.fade_s > 0:
            r = np.clip(np.minimum(s, self.duration_s - s) / self.fade_s,
                        0.0, 1.0)
            w = 0.5 - 0.5 * np.cos(math.pi * r)
        return np.where(on, w * x, 0.0)


@frozen
class AdaptiveScenario:
    """Everything :func:`run_adaptive` needs (SI units).

    Attributes
    ----------
    name : str
        Label (``"horizontal"``, ``"vertical"``, ...).
    plant : Plant
        The true plant, friction (eq. (41)) and constant external force
        (``external_force_n``: gravity ``+M g`` when ``+x`` points down,
        towards the environment).
    environment : Environment
        The true environment (eq. (6)).
    initial_mass_kg : float
        ``M_hat`` before identification (DOB ``M_mn = alpha M_hat``, RFOB
        mass ``M_hat``, no friction model).
    initial_disturbance_hat_n : float
        ``F_d_hat`` of the RFOB before identification (e.g. ``-M_0 g``).
    alpha : float
        ``alpha = M_mn K_F/(M_m K_Fn)`` of every design (and ``beta``).
    g_rad_s, force_gain_per_kg : float
        Initial ``g_DOB = g_RFOB`` [rad/s] and ``C_f`` [1/kg].
    velocity_cutoff_rad_s : float
        ``g_v`` [rad/s] of the pseudo-derivative and of the re-design.
    current_limit_a : float
        ``I_max`` [A] (``inf``: none).
    position_kp_per_s2, position_kv_per_s : float
        Position PD (Table II: 1200, 90).
    reference : Reference
        Force reference from each contact (``tau = 0`` at contact).
    duration_s, sample_time_s : float
        Horizon and ``Ts`` [s].
    substeps : int
        Plant sub-steps per sample.
    initial_position_m : float
        Start position relative to ``x_env`` (<= 0; 0: start in contact
        under force control).
    waypoints_time_s, waypoints_position_m : tuple of float
        Piecewise-linear position path (relative to ``x_env``, held beyond
        its ends) of the position-control phases.
    excitation : Excitation or None
        Multisine added to the path.
    release_times_s : tuple of float
        Times at which force control is commanded back to position control
        (Fig. 10: 5 s).
    sensor : Sensor
        Encoder quantisation and noise.
    identification : IdentificationOptions
        Forgetting, projection, filter, guards, convergence band and hold,
        bounds (``thrust_n_per_a`` and ``gv_rad_s`` are taken from the
        plant and ``velocity_cutoff_rad_s``).
    design_env : str
        Environment model of the re-design (``"stiff-damping"``,
        ``"stiff"`` or ``"damping"``).
    design_objective, design_min_damping
        Objective and damping floor of the re-design (as ``rfob design
        --objective``/``--min-damping``; default ``fast``, floor 0.4).
    identify_plant, redesign_environment : bool
        Enable the plant update and the Sec. IV re-design.
    min_identification_s : float
        Earliest plant update after the start of a free episode [s].
    no_update_window_s : float
        No re-design within this time after contact [s].
    excitation_condition_max : float
        Largest condition number of the window's regressor correlation for
        the convergence test.
    contact_hold_s : float
        Apply a re-design only at a sample that ends at least this long a
        stretch of uninterrupted contact (measured ``y >= x_env``; 0: no
        condition): a re-design during the bouncing of the impact
        transient would start the new, slower loop in free space.
    """

    name: str = "custom"
    plant: Plant = Plant(3.02, 0.5, viscous_friction_n_s_per_m=4.0,
                         coulomb_friction_n=1.0)
    environment: Environment = Environment(2e4, 5.0)
    initial_mass_kg: float = 2.5
    initial_disturbance_hat_n: float = 0.0
    alpha: float = 2.0
    g_rad_s: float = 500.0
    force_gain_per_kg: float = 1.25
    velocity_cutoff_rad_s: float = 1000.0
    current_limit_a: float = 5.0
    position_kp_per_s2: float = 1200.0
    position_kv_per_s: float = 90.0
    reference: Reference = Reference(amplitude_n=2.0)
    duration_s: float = 15.0
    sample_time_s: float = 1e-4
    substeps: int = 10
    initial_position_m: float = -0.015
    waypoints_time_s: tuple = (0.0, 4.0, 5.6)
    waypoints_position_m: tuple = (-0.015, -0.015, 0.001)
    excitation: Optional[Excitation] = Excitation()
    release_times_s: tuple = ()
    sensor: Sensor = Sensor(encoder_resolution_m=1e-7)
    identification: IdentificationOptions = IdentificationOptions(
        nominal_mass_kg=2.5, transition_guard_s=0.005,
        convergence_rtol=0.01, convergence_hold_s=0.3)
    design_env: str = "stiff-damping"
    design_objective: str = "fast"
    design_min_damping: Optional[float] = None
    identify_plant: bool = True
    redesign_environment: bool = True
    min_identification_s: float = 1.0
    no_update_window_s: float = 0.5
    excitation_condition_max: float = 1e6
    contact_hold_s: float = 0.3

    @property
    def n_samples(self) -> int:
        """``round(duration / Ts)``."""
        return int(round(self.duration_s / self.sample_time_s))

    def settings(self) -> SimulationSettings:
        """The simulator settings of the scenario."""
        return SimulationSettings(
            duration_s=self.duration_s, sample_time_s=self.sample_time_s,
            substeps=self.substeps,
            initial_gap_m=max(0.0, -float(self.initial_position_m)))

    def position_reference(self) -> np.ndarray:
        """Per-sample position reference ``x_t[k]`` [m] (absolute)."""
        t = np.arange(self.n_samples) * self.sample_time_s
        x = np.interp(t, np.asarray(self.waypoints_time_s, float),
                      np.asarray(self.waypoints_position_m, float))
        if self.excitation is not None:
            x = x + self.excitation.sample(t)
        return self.environment.position_m + x

    def controller(self, mass_hat_kg: float, viscous_hat: float = 0.0,
                   coulomb_hat: float = 0.0, disturbance_hat: float = 0.0,
                   g_rad_s: Optional[float] = None,
                   force_gain_per_kg: Optional[float] = None,
                   d_env: Optional[float] = None,
                   k_env: Optional[float] = None) -> Loop:
        """The loop with identified plant ``mass_hat_kg`` etc.:
        ``M_m = M_hat``, ``M_mn = alpha M_hat``, ``K_Fn = K_F_hat = K_F``
        (``beta = alpha``); the environment is the scenario's unless
        given."""
        kf = self.plant.thrust_coefficient_n_per_a
        g = self.g_rad_s if g_rad_s is None else g_rad_s
        env = self.environment
        return Loop(
            env=Env(self.design_env), mass_kg=mass_hat_kg, thrust_n_per_a=kf,
            g_v_rad_s=self.velocity_cutoff_rad_s,
            d_env_n_s_per_m=(env.damping_n_s_per_m if d_env is None else d_env),
            k_env_n_per_m=(env.stiffness_n_per_m if k_env is None else k_env),
            alpha=self.alpha, beta=self.alpha, g_dob_rad_s=g, g_rfob_rad_s=g,
            c_f_per_kg=(self.force_gain_per_kg
                        if force_gain_per_kg is None
                        else force_gain_per_kg),
            sample_time_s=self.sample_time_s,
            viscous_friction_hat_n_s_per_m=viscous_hat,
            coulomb_friction_hat_n=coulomb_hat,
            coulomb_smoothing_hat_m_per_s=(
                self.identification.coulomb_smoothing_m_per_s),
            current_limit_a=self.current_limit_a,
            position_kp_per_s2=self.position_kp_per_s2,
            position_kv_per_s=self.position_kv_per_s,
            disturbance_hat_n=disturbance_hat)

    def initial_controller(self) -> Loop:
        """Controller before any identification."""
        return self.controller(self.initial_mass_kg,
                               disturbance_hat=self.initial_disturbance_hat_n)


def scenario_horizontal(**changes) -> AdaptiveScenario:
    """The paper's horizontal-axis experiment (Table II, Fig. 11(b) vs 12).

    See the module docstring for the numbers; keyword arguments replace
    fields of :class:`AdaptiveScenario`.

    Examples
    --------
    >>> from rfob_cli import scenario_horizontal
    >>> sc = scenario_horizontal(duration_s=10.0)
    >>> sc.name, sc.plant.mass_kg, sc.duration_s
    ('horizontal', 3.02, 10.0)
    """
    return replace(AdaptiveScenario(name="horizontal"), **changes)


def scenario_vertical(**changes) -> AdaptiveScenario:
    """The paper's vertical-axis experiment (Fig. 10).

    ``M = 0.81 kg``, ``K_F = 0.5 N/A``, gravity ``F_ext = +M g`` (``+x``
    down, towards a sponge at ``x_env = 0``: ``K = 2000 N/m``,
    ``D = 20 N s/m``), friction ``k_vsc = 1 N s/m``, ``k_clmb = 0.3 N``.
    Force control (2 N step) from 0 to 5 s with the nominal plant
    ``M_0 = 0.7 kg`` and gravity compensated with it (``F_d_hat = -M_0 g``,
    a force error of ``(M - M_0) g = 1.08 N``), release to position control
    at 5 s: retract (1 mm at once, to 10 mm in 0.5 s), multisine
    excitation 5.6-8.6 s, approach
    at 10 mm/s (contact at about 10 s), force control with the identified
    plant to 15 s.  ``alpha = 1``, ``g = 500 rad/s``, ``C_f = 5``, current
    limit 30 A (holding the mass against gravity takes ``M g/K_F = 15.9
    A``); no environment re-design.

    Examples
    --------
    >>> from rfob_cli import scenario_vertical
    >>> sc = scenario_vertical()
    >>> sc.name, sc.plant.mass_kg, sc.alpha
    ('vertical', 0.81, 1.0)
    """
    m = 0.81
    base = AdaptiveScenario(
        name="vertical",
        plant=Plant(m, 0.5, viscous_friction_n_s_per_m=1.0,
                    coulomb_friction_n=0.3,
                    external_force_n=m * GRAVITY_M_S2),
        environment=Environment(2000.0, 20.0),
        initial_mass_kg=0.7,
        initial_disturbance_hat_n=-0.7 * GRAVITY_M_S2,
        alpha=1.0, g_rad_s=500.0, force_gain_per_kg=5.0,
        current_limit_a=30.0,
        initial_position_m=0.0,
        waypoints_time_s=(5.0, 5.5, 8.9, 9.95),
        waypoints_position_m=(-0.001, -0.010, -0.010, 0.0005),
        excitation=Excitation(start_s=5.6, duration_s=3.0,
                              amplitudes_m=(2e-3, 8e-4, 3e-4),
                              frequencies_hz=(0.9, 2.3, 4.1)),
        release_times_s=(5.0,),
        identification=IdentificationOptions(
            nominal_mass_kg=0.7, transition_guard_s=0.005,
            convergence_rtol=0.01, convergence_hold_s=0.3),
        redesign_environment=False,
        min_identification_s=1.0,
    )
    return replace(base, **changes)


# --------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------

@frozen
class UpdateEvent:
    """One change of the controller (or of the commanded mode).

    Attributes
    ----------
    kind : str
        ``"plant"`` (identified plant applied), ``"environment"`` (Sec. IV
        re-design applied), ``"redesign-skipped"`` (the estimates converged
        but no feasible design exists; nothing changed) or ``"release"``
        (commanded switch to position control).
    sample : int
        First sample with the new controller.
    time_s : float
        ``sample * Ts``.
    row_time_s : float
        Time of the identification row whose estimate triggered it (nan for
        a release); ``time_s - row_time_s`` is the online latency.
    estimates : dict
        The estimates used (eq. (42) or (45) names), SI units.
    controller : Loop
        The controller's loop from ``sample`` on.
    design : Design or None
        The Sec. IV design (environment updates).
    note : str
        Human-readable summary.
    """

    kind: str
    sample: int
    time_s: float
    row_time_s: float
    estimates: dict
    controller: Loop
    design: object = None
    note: str = ""


@frozen
class Episode:
    """A stretch of one control mode.

    Attributes
    ----------
    mode : str
        ``"position"`` or ``"force"``.
    start_sample, end_sample : int
        ``[start, end)``.
    start_s, end_s : float
    """

    mode: str
    start_sample: int
    end_sample: int
    start_s: float
    end_s: float


@frozen(eq=False)
class AdaptiveResult:
    """Traces and events of :func:`run_adaptive` (one entry per sample).

    Attributes
    ----------
    scenario : AdaptiveScenario
    adaptive : bool
        Whether the environment re-design was enabled.
    time_s, position_m, force_ref_n, force_load_n, force_load_hat_n,
    current_a : ndarray
        ``t``, true ``x``, ``F_ref``, true ``F_load``, RFOB estimate,
        applied current.
    position_ref_m : ndarray
        Commanded position (meaningful under position control).
    mode : ndarray of int8
        1 under force control, 0 under position control.
    estimates : dict of str to ndarray (property)
        :data:`ESTIMATE_NAMES`: the online estimate available at each
        sample (held; nan before the first row of its regression; each
        regression restarts at the start of its episode); computed on
        first access.
    estimate_source : callable or None
        Computes ``estimates`` (internal).
    alpha_g_rad_s, force_gain_per_kg : ndarray
        Applied ``alpha g_DOB`` (alpha of the true plant: ``M_mn K_F/(M
        K_Fn) g``) and ``C_f``.
    updates : tuple of UpdateEvent
    episodes : tuple of Episode
    contact_samples : tuple of int
        Samples of each switch to force control.
    final_controller : Loop
    final_design : Design or None
        Last Sec. IV design applied.
    diverged : bool
    divergence_message : str
    delay_samples : int
        ``d``: latency from an identification row to its use.
    backend : str
    kernel_calls : int
    wall_time_s : float
    """

    scenario: AdaptiveScenario
    adaptive: bool
    time_s: np.ndarray
    position_m: np.ndarray
    position_ref_m: np.ndarray
    force_ref_n: np.ndarray
    force_load_n: np.ndarray
    force_load_hat_n: np.ndarray
    current_a: np.ndarray
    mode: np.ndarray
    estimate_source: Optional[Callable[[], dict]] = field(repr=False,
                                                         default=None)
    alpha_g_rad_s: np.ndarray = field(repr=False, default=None)
    force_gain_per_kg: np.ndarray = field(repr=False, default=None)
    updates: tuple = ()
    episodes: tuple = ()
    contact_samples: tuple = ()
    final_controller: Optional[Loop] = None
    final_design: object = None
    diverged: bool = False
    divergence_message: str = ""
    delay_samples: int = 0
    backend: str = ""
    kernel_calls: int = 0
    wall_time_s: float = 0.0

    @property
    def estimates(self) -> dict:
        """Per-sample online estimates (:data:`ESTIMATE_NAMES`), computed
        on first access (one identification pass over the whole log) and
        cached."""
        cache = self.__dict__.get("_estimates")
        if cache is None:
            src = self.estimate_source
            n = self.time_s.size
            cache = (src() if src is not None else
                     {nm: np.full(n, math.nan) for nm in ESTIMATE_NAMES})
            object.__setattr__(self, "_estimates", cache)
        return cache

    def columns(self, estimates: bool = True) -> dict:
        """Per-sample columns (name with unit suffix -> array) for CSV
        export: time, positions, forces, current, mode, applied
        ``alpha g`` and ``C_f``, and (``estimates=True``) the estimate
        traces."""
        cols = {
            "t_s": self.time_s, "position_m": self.position_m,
            "position_ref_m": self.position_ref_m,
            "force_ref_n": self.force_ref_n, "force_load_n": self.force_load_n,
            "force_load_hat_n": self.force_load_hat_n,
            "current_a": self.current_a,
            "mode": self.mode.astype(np.float64),
            "alpha_g_rad_s": self.alpha_g_rad_s,
            "c_f_per_kg": self.force_gain_per_kg,
        }
        if estimates:
            cols.update(self.estimates)
        return cols

    def update(self, kind: str) -> Optional[UpdateEvent]:
        """Last update of ``kind`` (None if none)."""
        ev = [u for u in self.updates if u.kind == kind]
        return ev[-1] if ev else None

    def final_estimates(self) -> dict:
        """Last value of every estimate trace."""
        return {k: float(v[-1]) for k, v in self.estimates.items()}

    def summary(self) -> dict:
        """Plain scalars (JSON)."""
        fc = self.final_controller
        sc = self.scenario
        return {
            "scenario": sc.name,
            "adaptive": self.adaptive,
            "samples": int(self.time_s.size),
            "duration_s": float(self.time_s.size * sc.sample_time_s),
            "contact_times_s": [k * sc.sample_time_s
                                for k in self.contact_samples],
            "updates": [{"kind": u.kind, "time_s": u.time_s,
                         "row_time_s": u.row_time_s,
                         "estimates": u.estimates, "note": u.note}
                        for u in self.updates],
            "final_loop": fc.as_dict(),
            "final_estimates": self.final_estimates(),
            "diverged": self.diverged,
            "divergence": self.divergence_message or None,
            "delay_samples": self.delay_samples,
            "backend": self.backend,
            "kernel_calls": self.kernel_calls,
            "wall_time_s": self.wall_time_s,
        }


# --------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------

def _validate(sc: AdaptiveScenario) -> None:
    from rfob_cli.simulation import run as _sim

    if not isinstance(sc, AdaptiveScenario):
        raise ParameterError("scenario", f"expected an AdaptiveScenario, got "
                             f"{type(sc).__name__}")
    if not isinstance(sc.identification, IdentificationOptions):
        raise ParameterError("identification", "expected "
                             "IdentificationOptions, got "
                             f"{type(sc.identification).__name__}")
    number("sample_time_s", sc.sample_time_s, lo=0, lo_open=True)  # first: the ranges below divide by it
    number("initial_mass_kg", sc.initial_mass_kg, lo=0, lo_open=True)
    number("initial_disturbance_hat_n", sc.initial_disturbance_hat_n)
    number("alpha", sc.alpha, lo=0, lo_open=True)
    number("g_rad_s", sc.g_rad_s, lo=0, lo_open=True)
    number("force_gain_per_kg", sc.force_gain_per_kg, lo=0, lo_open=True)
    number("current_limit_a", sc.current_limit_a, lo=0, lo_open=True,
         allow_inf=True)
    number("initial_position_m", sc.initial_position_m, hi=0.0)
    number("min_identification_s", sc.min_identification_s, lo=0)
    number("no_update_window_s", sc.no_update_window_s, lo=0)
    number("excitation_condition_max", sc.excitation_condition_max, lo=1)
    number("contact_hold_s", sc.contact_hold_s, lo=0)
    if sc.design_env not in ("stiff-damping", "stiff", "damping"):
        raise ParameterError("design_env", f"{sc.design_env!r} is invalid: "
                             "allowed 'stiff-damping', 'stiff' or 'damping'")
    from rfob_cli.synthesis.objective import make_objective

    make_objective(sc.design_objective, min_damping=sc.design_min_damping)
    wt = np.asarray(sc.waypoints_time_s, dtype=np.float64)
    wp = np.asarray(sc.waypoints_position_m, dtype=np.float64)
    if wt.ndim != 1 or wt.size < 1 or wt.shape != wp.shape:
        raise ParameterError("waypoints_time_s", f"<{wt.size} values> is "
                             "invalid: allowed as many times as positions, "
                             "at least one")
    if not (np.all(np.isfinite(wt)) and np.all(np.isfinite(wp))):
        raise ParameterError("waypoints_position_m", "<non-finite entry> is "
                             "invalid: allowed finite numbers")
    if wt.size > 1 and not np.all(np.diff(wt) > 0):
        raise ParameterError("waypoints_time_s", "<not increasing> is "
                             "invalid: allowed strictly increasing times")
    for t in sc.release_times_s:
        number("release_times_s", t, lo=0, lo_open=True, hi=sc.duration_s)
    ex = sc.excitation
    if ex is not None:
        number("excitation.start_s", ex.start_s, lo=0)
        d = number("excitation.duration_s", ex.duration_s, lo=0, lo_open=True)
        number("excitation.fade_s", ex.fade_s, lo=0, hi=d / 2)
        if not (len(ex.amplitudes_m) == len(ex.frequencies_hz)
                == len(ex.phases_rad)):
            raise ParameterError("excitation.amplitudes_m", "invalid: allowed"
                                 " as many amplitudes, frequencies and phases")
        for a in ex.amplitudes_m:
            number("excitation.amplitudes_m", a)
        for f in ex.frequencies_hz:
            number("excitation.frequencies_hz", f, lo=0, lo_open=True,
                 hi=0.05 / sc.sample_time_s)
        for p in ex.phases_rad:
            number("excitation.phases_rad", p)
    # plant, environment, controller, reference, sensor, settings: the
    # simulator's own checks (ParameterError naming the field)
    _sim.validate_inputs(sc.initial_controller(), sc.plant, sc.environment,
                         sc.reference, sc.sensor, sc.settings())
    if sc.n_samples < 100:
        raise ParameterError("duration_s", f"{sc.duration_s!r} is invalid: "
                             f"allowed >= 100 Ts = {100 * sc.sample_time_s:g}"
                             " s")


# --------------------------------------------------------------------------
# identification rows
# --------------------------------------------------------------------------

def _usable_rows(flag, m, guard):
    """Rows whose stencil ``k-m..k+m`` is all ``flag`` and that lie at
    least ``guard`` samples after the start of their stretch (causal)."""
    n = flag.size
    f = flag.astype(np.int64)
    c = np.concatenate([[0], np.cumsum(f)])
    ok = np.zeros(n, dtype=bool)
    if n > 2 * m:
        k = np.arange(m, n - m)
        ok[m:n - m] = (c[k + m + 1] - c[k - m]) == 2 * m + 1
    # start of the current stretch of flag
    start = np.where(flag & ~np.concatenate([[False], flag[:-1]]),
                     np.arange(n), 0)
    start = np.maximum.accumulate(start)
    ok &= (np.arange(n) - start) >= max(guard, m)
    return ok


def _segments(idx):
    """Runs of consecutive sample indices in sorted ``idx`` as slices of
    ``idx``."""
    if idx.size == 0:
        return []
    br = np.flatnonzero(np.diff(idx) != 1) + 1
    a = np.concatenate([[0], br])
    b = np.concatenate([br, [idx.size]])
    return list(zip(a.tolist(), b.tolist()))


def _filtered(raw, idx, opt, ts):
    out = np.empty((idx.size, raw.shape[1]))
    for a, b in _segments(idx):
        out[a:b] = simkernel.lowpass_rows(raw[idx[a]:idx[a] + (b - a)],
                                          opt.filter_cutoff_rad_s, ts,
                                          opt.filter_order)
    return out


def _rolling(a, w, fn):
    """``fn``-reduction (np.maximum / np.minimum) over the last ``w`` rows
    (inclusive) along axis 0 (van Herk / Gil-Werman, O(n))."""
    n = a.shape[0]
    if w <= 1 or n == 0:
        return a.copy()
    nb = -(-n // w)
    pad = nb * w - n
    fill = -np.inf if fn is np.maximum else np.inf
    ap = np.concatenate([a, np.full((pad,) + a.shape[1:], fill)])
    blk = ap.reshape((nb, w) + a.shape[1:])
    pre = fn.accumulate(blk, axis=1).reshape(ap.shape)
    suf = fn.accumulate(blk[:, ::-1], axis=1)[:, ::-1].reshape(ap.shape)
    out = pre[:n].copy()
    j = np.arange(n)
    lo = j - w + 1
    ok = lo >= 0
    out[ok] = fn(suf[lo[ok]], pre[j[ok]])
    # rows with fewer than w predecessors: reduce from 0 (prefix)
    head = fn.accumulate(a[:min(n, w)], axis=0)
    out[:min(n, w)] = head
    return out


@dataclass
class _Phase:
    """One regression over a set of rows."""

    idx: np.ndarray           # sample index of each row
    rho: np.ndarray
    y: np.ndarray
    est: np.ndarray
    const_col: int


def _run_rls(rho, y, opt, forgetting, lo, hi, init, const_col):
    init = np.minimum(np.maximum(np.asarray(init, float), lo), hi)
    run = recursive_least_squares(
        rho, y, forgetting=forgetting, lower=lo, upper=hi, initial=init,
        projection=opt.projection,
        initial_covariance=opt.initial_covariance,
        constant_column=const_col)
    return run.estimates


def _first_converged(ph: _Phase, opt, hold_rows, k_first, k_lo, k_hi, delay,
                     cond_max, x_floor, x_col, allowed=None):
    """First row ``j`` passing the convergence test (module docstring)
    whose update sample ``idx[j] + delay`` lies in ``[k_lo, k_hi)`` and
    whose row sample is ``>= k_first``.  Returns ``j`` or -1."""
    n, p = ph.est.shape
    if n <= hold_rows:
        return -1
    est = ph.est
    w = hold_rows + 1
    hi_ = _rolling(est, w, np.maximum)
    lo_ = _rolling(est, w, np.minimum)
    cy = np.cumsum(ph.y * ph.y)
    cr = np.cumsum(ph.rho * ph.rho, axis=0)
    cnt = np.arange(1, n + 1, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.sqrt(cy / cnt)[:, None] / np.sqrt(cr / cnt[:, None])
    scale = np.where(np.isfinite(scale), scale, 0.0)
    tol = opt.convergence_rtol * np.maximum(np.abs(est), scale)
    band = np.all((hi_ - est <= tol) & (est - lo_ <= tol), axis=1)
    band[:hold_rows] = False
    ks = ph.idx + delay
    band &= (ph.idx >= k_first) & (ks >= k_lo) & (ks < k_hi)
    if allowed is not None:
        inside = ks < allowed.size
        band &= inside & allowed[np.where(inside, ks, 0)]
    cand = np.flatnonzero(band)
    if cand.size == 0:
        return -1
    # excitation of the window, from cumulative sums of products
    cols = [c for c in range(p) if c != ph.const_col]
    r = ph.rho[:, cols]
    q = len(cols)
    c1 = np.vstack([np.zeros((1, q)), np.cumsum(r, axis=0)])
    c2 = np.concatenate([np.zeros((1, q, q)),
                         np.cumsum(r[:, :, None] * r[:, None, :], axis=0)])
    a = cand - hold_rows
    b = cand + 1
    cnt_w = float(hold_rows + 1)
    mean = (c1[b] - c1[a]) / cnt_w
    cov = (c2[b] - c2[a]) / cnt_w - mean[:, :, None] * mean[:, None, :]
    d = np.sqrt(np.maximum(np.diagonal(cov, axis1=1, axis2=2), 0.0))
    good = np.all(d > 0, axis=1)
    if x_col is not None:
        xs = ph.rho[:, x_col]
        ptp = _rolling(xs[:, None], hold_rows + 1, np.maximum)[:, 0] - \
            _rolling(xs[:, None], hold_rows + 1, np.minimum)[:, 0]
        good &= ptp[cand] > x_floor
    if not good.any():
        return -1
    dd = np.where(d > 0, d, 1.0)
    corr = cov / (dd[:, :, None] * dd[:, None, :])
    ev = np.linalg.eigvalsh(corr[good])
    ok = (ev[:, 0] > 0) & (ev[:, -1] <= cond_max * ev[:, 0])
    hit = np.flatnonzero(ok)
    if hit.size == 0:
        return -1
    return int(cand[np.flatnonzero(good)[hit[0]]])


# --------------------------------------------------------------------------
# engine
# --------------------------------------------------------------------------

class _Engine:
    """Segment-wise exact simulation of the online adaptive loop."""

    def __init__(self, sc: AdaptiveScenario, adaptive: bool, backend: str):
        self.sc = sc
        self.adaptive = adaptive and sc.redesign_environment
        self.backend = backend
        self.ts = ts = sc.sample_time_s
        self.n = n = sc.n_samples
        self.settings = sc.settings()
        self.xref = np.ascontiguousarray(sc.position_reference())
        self.fref_tau = np.ascontiguousarray(
            sc.reference.sample(np.arange(n) * ts))
        self.noise = None
        if sc.sensor.noise_std_m > 0:
            self.noise = (np.random.default_rng(sc.sensor.seed)
                          .standard_normal(n) * sc.sensor.noise_std_m)
        self.release = sorted({int(round(t / ts)) for t in sc.release_times_s
                               if 0 < int(round(t / ts)) < n})
        opt = sc.identification
        self.opt = opt
        self.m = sigma_half_width(opt.coulomb_velocity_window_s, ts)
        self.delay = self.m + 1
        self.guard = int(round(opt.transition_guard_s / ts))
        self.hold = max(1, int(round(opt.convergence_hold_s / ts)))
        self.kfn = sc.plant.thrust_coefficient_n_per_a
        self._bounds()
        # committed log
        self.k0 = 0
        st = self.settings
        x0 = sc.environment.position_m - st.initial_gap_m
        self.state = np.array([x0, 0.0, x0, 0.0, 0.0, 0.0,
                               1.0 if st.initial_gap_m == 0 else 0.0]
                              + [0.0] * simkernel.MAX_DELAY)
        self.ctrl = sc.initial_controller()
        self.plant_hat = (sc.initial_mass_kg, 0.0, 0.0,
                          sc.initial_disturbance_hat_n)
        self.logs = {nm: [] for nm in _RECORD}
        self.mode_log = []
        self.kc = 0 if self.state[6] else -1
        self.contacts = [0] if self.state[6] else []
        self.updates = []
        self.done = set()          # (kind, episode start) already updated
        self.ctrl_hist = [(0, self.ctrl)]
        self.plant_hist = [(0, self.plant_hat)]
        self.calls = 0
        self.used_backend = ""
        self.diverged = False
        self.div_msg = ""
        self.design = None
        self._fork_point = None
        self.trace_phases = {}
        #: first trial length [samples]; doubled while nothing happens
        self.lookahead0 = self.lookahead = max(
            1, int(round(_LOOKAHEAD_S / ts)))

    # -- helpers -------------------------------------------------------
    def _bounds(self):
        sc, opt = self.sc, self.opt
        m0 = sc.initial_mass_kg
        gv = sc.velocity_cutoff_rad_s
        fmax = (self.kfn * sc.current_limit_a
                if math.isfinite(sc.current_limit_a)
                else 100.0 * m0 * sc.g_rad_s)
        free = [opt.mass_bounds_kg or (0.1 * m0, 10.0 * m0),
                opt.viscous_bounds_n_s_per_m or (0.0, 10.0 * m0 * gv),
                opt.coulomb_bounds_n or (0.0, fmax),
                opt.disturbance_bounds_n or (-fmax, fmax)]
        dmax = opt.damping_bounds_n_s_per_m or (0.0, 10.0 * m0 * gv)
        kmax = opt.stiffness_bounds_n_per_m or (0.0, 100.0 * m0 * gv ** 2)
        off = fmax + max(abs(kmax[0]), abs(kmax[1])) * (
            abs(sc.environment.position_m) + 0.1)
        contact = [dmax, kmax, opt.offset_bounds_n or (-off, off)]
        self.free_lo, self.free_hi = np.array(free, float).T
        self.con_lo, self.con_hi = np.array(contact, float).T

    def _kernel(self, k0, k1, state, ctrl, record=_RECORD):
        sc = self.sc
        params = kernel_parameters(sc.plant, sc.environment, ctrl,
                                   self.settings, sc.reference.scale(),
                                   sc.sensor)
        nn = k1 - k0
        if state[6] != 0:
            off = k0 - self.kc
            ref = self.fref_tau[off:off + nn]
        else:
            ref = self.fref_tau[:nn]
        noise = None if self.noise is None else self.noise[k0:k1]
        run = simkernel.run_loop(params, state, nn, ref, noise, record,
                                 backend=self.backend,
                                 position_ref=self.xref[k0:k1])
        self.calls += 1
        self.used_backend = run.backend
        return run

    def _mode_of(self, run, state0):
        nn = run.n_done
        md = np.zeros(nn, dtype=np.int8)
        if state0[6] != 0:
            md[:] = 1
        elif run.k_contact >= 0:
            md[run.k_contact:] = 1
        return md

    def _log_with(self, trial, md):
        out = {}
        for nm in _RECORD:
            parts = self.logs[nm] + [trial.outputs[nm]]
            out[nm] = np.concatenate(parts) if len(parts) > 1 else parts[0]
        parts = self.mode_log + [md]
        mode = np.concatenate(parts) if len(parts) > 1 else parts[0]
        return out, mode

    def _plant_at(self, k):
        """Applied identified plant at sample ``k``."""
        cur = self.plant_hist[0][1]
        for s, p in self.plant_hist:
            if s <= k:
                cur = p
        return cur

    # -- identification over a log -----------------------------------
    def _measured_range(self, x, s):
        """Measured position ``y = Q(x + noise)`` of samples ``s..`` (as the kernel measures it)."""
        q = self.sc.sensor.encoder_resolution_m
        y = x if self.noise is None else x + self.noise[s:s + x.size]
        return np.floor(y / q + 0.5) * q if q > 0 else y.copy()

    def _phase(self, log, mode, md, s, e):
        """Regression over episode ``[s, e)`` of mode ``md`` (0: plant,
        eq. (42); 1: environment, eq. (45)), restarted at ``s``."""
        y = self._measured_range(log["x"][s:e], s)
        xenv = self.sc.environment.position_m
        flag = (y < xenv) if md == 0 else (y >= xenv)
        ok = _usable_rows(flag, self.m, self.guard)
        loc = np.flatnonzero(ok)
        if loc.size < 2:
            return None
        raw = channels(y, log["I"][s:e], self.ts, self.kfn, self.m,
                        self.opt.coulomb_smoothing_m_per_s)
        f = _filtered(raw, loc, self.opt, self.ts)
        if md == 0:
            rho = f[:, [1, 2, 3, 5]]
            yv = f[:, 0]
            est = _run_rls(rho, yv, self.opt, self.opt.forgetting_free,
                           self.free_lo, self.free_hi,
                           (self.sc.initial_mass_kg, 0.0, 0.0,
                            self.sc.initial_disturbance_hat_n), 3)
            return _Phase(loc + s, rho, yv, est, 3)
        pl = np.asarray(self._plant_at(s), float)
        yc = f[:, 0] - f[:, [1, 2, 3, 5]] @ pl
        rho = f[:, [2, 4, 5]]
        est = _run_rls(rho, yc, self.opt, self.opt.forgetting_contact,
                       self.con_lo, self.con_hi, (0.0, 0.0, 0.0), 2)
        return _Phase(loc + s, rho, yc, est, 2)

    @staticmethod
    def _episodes(mode):
        n = mode.size
        ch = np.flatnonzero(np.diff(mode.astype(np.int8))) + 1
        a = np.concatenate([[0], ch]).astype(int)
        b = np.concatenate([ch, [n]]).astype(int)
        return [(int(mode[s]), int(s), int(e)) for s, e in zip(a, b)]

    def _candidate(self, log, mode, k_end):
        """Earliest pending update in ``[k0, k_end)``: (sample, kind, row
        sample, estimates, episode start) or None."""
        sc = self.sc
        xq = sc.sensor.encoder_resolution_m
        x_floor = 10.0 * xq if xq > 0 else 1e-9
        best = None
        for md, s, e in self._episodes(mode):
            if best is not None and s >= best[0]:
                break
            kind = "plant" if md == 0 else "environment"
            if (kind, s) in self.done or e + self.delay <= self.k0:
                continue
            if kind == "plant" and not sc.identify_plant:
                continue
            if kind == "environment" and not self.adaptive:
                continue
            ph = self._phase(log, mode, md, s, e)
            if ph is None:
                continue
            if md == 0:
                kf = s + int(round(sc.min_identification_s / self.ts))
                j = _first_converged(ph, self.opt, self.hold, kf, self.k0,
                                     min(k_end, e + self.delay), self.delay,
                                     sc.excitation_condition_max, 0.0, None)
            else:
                kf = s + int(round(sc.no_update_window_s / self.ts))
                allowed = None
                if sc.contact_hold_s > 0:
                    c = (self._measured_range(log["x"], 0)
                         >= sc.environment.position_m)
                    w = int(round(sc.contact_hold_s / self.ts))
                    cs = np.concatenate([[0], np.cumsum(c)])
                    k = np.arange(c.size)
                    lo = np.maximum(k - w + 1, 0)
                    allowed = (cs[k + 1] - cs[lo]) == (k + 1 - lo)
                    allowed &= k >= w - 1
                j = _first_converged(ph, self.opt, self.hold, kf, self.k0,
                                     min(k_end, e + self.delay), self.delay,
                                     sc.excitation_condition_max, x_floor, 1,
                                     allowed)
            if j >= 0:
                k = int(ph.idx[j]) + self.delay
                if best is None or k < best[0]:
                    best = (k, kind, int(ph.idx[j]), ph.est[j].copy(), s)
        return best

    # -- applying updates ----------------------------------------------
    def _apply(self, cand):
        k, kind, krow, est, s = cand
        sc = self.sc
        self.done.add((kind, s))
        if kind == "plant":
            m, kv, kc, fd = (float(v) for v in est)
            self.plant_hat = (m, kv, kc, fd)
            self.plant_hist.append((k, self.plant_hat))
            c = self.ctrl
            self.ctrl = sc.controller(m, kv, kc, fd, g_rad_s=c.g_dob_rad_s,
                                      force_gain_per_kg=c.c_f_per_kg,
                                      d_env=c.d_env_n_s_per_m, k_env=c.k_env_n_per_m)
            ests = {"mass_kg": m, "viscous_friction_n_s_per_m": kv,
                    "coulomb_friction_n": kc, "disturbance_n": fd}
            note = (f"plant identified: M = {m:.4g} kg, k_vsc = {kv:.4g} "
                    f"N s/m, k_clmb = {kc:.4g} N, F_d = {fd:.4g} N")
            self._event("plant", k, krow, ests, None, note)
            return
        from rfob_cli.synthesis.rules import design, make_inputs  # lazy (start-up)

        dd, kk, off = (float(v) for v in est)
        ests = {"damping_n_s_per_m": dd, "stiffness_n_per_m": kk,
                "offset_n": off}
        mh = self.plant_hat[0]
        kw = {}
        if sc.design_env != "stiff":
            kw["d_env"] = dd
        if sc.design_env != "damping":
            kw["k_env"] = kk
        try:
            d = design(make_inputs(sc.design_env, mass=mh, thrust=self.kfn,
                                   gv=sc.velocity_cutoff_rad_s,
                                   alpha=sc.alpha, objective=sc.design_objective,
                                   min_damping=sc.design_min_damping, **kw))
        except ParameterError as exc:
            self._event("redesign-skipped", k, krow, ests, None,
                        f"no re-design: {exc}")
            return
        if not d.feasible:
            self._event("redesign-skipped", k, krow, ests, d,
                        f"no feasible design: {d.reason}")
            return
        p = self.plant_hat
        self.ctrl = sc.controller(p[0], p[1], p[2], p[3],
                                  g_rad_s=d.loop.alpha_g_rad_s / sc.alpha,
                                  force_gain_per_kg=d.loop.c_f_per_kg,
                                  d_env=d.loop.d_env_n_s_per_m,
                                  k_env=d.loop.k_env_n_per_m)
        self.design = d
        note = (f"re-design ({sc.design_env}): D = {dd:.4g} N s/m, K = "
                f"{kk:.4g} N/m -> alpha g = {d.loop.alpha_g_rad_s:.4g} rad/s, g = "
                f"{d.loop.alpha_g_rad_s / sc.alpha:.4g} rad/s, C_f = {d.loop.c_f_per_kg:.4g} 1/kg")
        self._event("environment", k, krow, ests, d, note)

    def _event(self, kind, k, krow, ests, d, note):
        ts = self.ts
        self.updates.append(UpdateEvent(
            kind=kind, sample=k, time_s=k * ts,
            row_time_s=math.nan if krow is None else krow * ts,
            estimates=ests, controller=self.ctrl, design=d, note=note))
        self.ctrl_hist.append((k, self.ctrl))

    def _commit(self, run, md, state):
        for nm in _RECORD:
            self.logs[nm].append(run.outputs[nm][:md.size])
        self.mode_log.append(md)
        k0 = self.k0
        if state[6] == 0 and run.k_contact >= 0 and run.k_contact < md.size:
            self.kc = k0 + run.k_contact
            self.contacts.append(self.kc)
        self.k0 = k0 + md.size

    # -- main loop -----------------------------------------------------
    def step(self, trial=None):
        """Advance to the next update, scheduled event or look-ahead end;
        returns False at the end.  ``trial``: a cached kernel run from the
        current state (its length fixes the chunk)."""
        if self.k0 >= self.n or self.diverged:
            return False
        nxt = [r for r in self.release if r > self.k0]
        k_event = nxt[0] if nxt else self.n
        s0 = self.state.copy()
        if trial is None:
            k_end = k_event
            if self._may_update():
                k_end = min(k_event, self.k0 + self.lookahead)
            trial = self._kernel(self.k0, k_end, s0, self.ctrl)
        else:
            k_end = self.k0 + trial.n_done
        md = self._mode_of(trial, s0)
        if trial.reason:
            self.diverged = True
            self.div_msg = (f"diverged at t = "
                            f"{(self.k0 + trial.n_done) * self.ts:.6g} s: "
                            f"{simkernel.REASONS[trial.reason]} reached "
                            f"{trial.bad_value:.3g}")
            k_end = self.k0 + trial.n_done
        log, mode = self._log_with(trial, md)
        cand = None if self.diverged else self._candidate(log, mode, k_end)
        if cand is not None:
            k = cand[0]
            nn = k - self.k0
            if cand[1] == "environment" and self._fork_point is None:
                self._fork_point = (self.k0, trial)
            if nn > 0:
                re = self._kernel(self.k0, k, s0, self.ctrl, record=())
                self.state = re.state
                self._commit(_Trunc(trial, nn), md[:nn], s0)
            self._apply(cand)
            self.lookahead = self.lookahead0
            return True
        self._commit(trial, md, s0)
        self.state = trial.state
        self.lookahead = min(2 * self.lookahead, self.n)
        if self.diverged:
            return False
        if self.k0 in self.release and self.state[6] != 0:
            self.state = self.state.copy()
            self.state[6] = 0.0
            self._event("release", self.k0, None, {}, None,
                        "commanded release to position control")
        return self.k0 < self.n

    def _may_update(self) -> bool:
        """Whether an update can happen before the next release: in force
        control only the current contact episode's re-design can (the
        kernel leaves force control only at a release)."""
        if self.state[6] == 0:
            return True
        return self.adaptive and ("environment", self.kc) not in self.done

    def run(self, progress=None):
        while self.step():
            if progress is not None:
                progress(self.k0, self.n)
        if progress is not None:
            progress(self.k0, self.n)

    # -- result ----------------------------------------------------------
    def result(self, wall, traces=False):
        sc = self.sc
        ts = self.ts
        log = {nm: (np.concatenate(v) if v else np.empty(0))
               for nm, v in self.logs.items()}
        mode = (np.concatenate(self.mode_log) if self.mode_log
                else np.empty(0, np.int8))
        n = mode.size
        def estimates():
            est = {nm: np.full(n, math.nan) for nm in ESTIMATE_NAMES}
            if n <= 2 * self.m + 2:
                return est
            cache = getattr(self, "_trace_cache", {})
            eps = self._episodes(mode)
            for md, s, e in eps:
                key = (md, s, e, self._plant_at(s))
                ph = cache.get(key)
                if ph is None or not (np.array_equal(ph[1], log["I"][s:e])
                                      and np.array_equal(ph[2],
                                                         log["x"][s:e])):
                    ph = (self._phase(log, mode, md, s, e),
                          log["I"][s:e], log["x"][s:e])
                self.trace_phases[key] = ph
                if ph[0] is not None:
                    names = ESTIMATE_NAMES[:4] if md == 0 else \
                        ESTIMATE_NAMES[4:]
                    self._trace(est, names, ph[0], n, s, e)
            # the plant estimate is held after its free episode
            for nm in ESTIMATE_NAMES[:4]:
                col = est[nm]
                ok = np.isfinite(col)
                if ok.any():
                    pos = np.where(ok, np.arange(n), -1)
                    np.maximum.accumulate(pos, out=pos)
                    fill = pos >= 0
                    col[fill] = col[pos[fill]]
            return est

        ag = np.empty(n)
        cf = np.empty(n)
        hist = self.ctrl_hist + [(n, None)]
        for (a, c), (b, _) in zip(hist[:-1], hist[1:]):
            a, b = min(a, n), min(b, n)
            ag[a:b] = true_alpha(c, sc.plant) * c.g_dob_rad_s
            cf[a:b] = c.c_f_per_kg
        eps = tuple(Episode("force" if md else "position", s, e, s * ts,
                            e * ts) for md, s, e in self._episodes(mode))
        res = AdaptiveResult(
            scenario=sc, adaptive=self.adaptive,
            time_s=np.arange(n) * ts, position_m=log["x"],
            position_ref_m=self.xref[:n], force_ref_n=log["F_ref"],
            force_load_n=log["F_load"], force_load_hat_n=log["F_load_hat"],
            current_a=log["I"], mode=mode, estimate_source=estimates,
            alpha_g_rad_s=ag, force_gain_per_kg=cf,
            updates=tuple(self.updates), episodes=eps,
            contact_samples=tuple(self.contacts),
            final_controller=self.ctrl, final_design=self.design,
            diverged=self.diverged, divergence_message=self.div_msg,
            delay_samples=self.delay, backend=self.used_backend,
            kernel_calls=self.calls, wall_time_s=wall)
        if traces:
            res.estimates  # noqa: B018 (computed and cached)
        return res

    def _trace(self, est, names, ph, n, a=0, b=None):
        """Held online estimate at each sample: row ``j`` counts from
        sample ``idx[j] + m`` (when its last measurement is in)."""
        b = n if b is None else b
        k = np.arange(a, b)
        pos = np.searchsorted(ph.idx + self.m, k, side="right") - 1
        ok = pos >= 0
        for i, nm in enumerate(names):
            col = est[nm]
            seg = np.full(b - a, math.nan)
            seg[ok] = ph.est[pos[ok], i]
            col[a:b] = seg


class _Trunc:
    """A kernel run cut to its first ``nn`` samples (outputs only)."""

    def __init__(self, run, nn):
        self.outputs = {k: v[:nn] for k, v in run.outputs.items()}
        self.k_contact = run.k_contact if run.k_contact < nn else -1
        self.n_done = nn


# --------------------------------------------------------------------------
# public entry points
# --------------------------------------------------------------------------

def run_adaptive(scenario: Optional[AdaptiveScenario] = None,
                 progress: Optional[Callable[[int, int], None]] = None, *,
                 backend: str = "auto", traces: bool = False
                 ) -> AdaptiveResult:
    """Simulate the adaptive scheme of Fig. 6 on ``scenario``.

    Parameters
    ----------
    scenario : AdaptiveScenario, optional
        Default :func:`scenario_horizontal`.
    progress : callable(done, total), optional
        Called with samples committed so far and the total.
    backend : {"auto", "c", "python"}
        Simulation kernel.
    traces : bool
        Compute the per-sample estimate traces now (one more
        identification pass over the whole log, ~0.1 s for 15 s; the
        control decisions do not need it).  Otherwise they are computed
        on the first access of :attr:`AdaptiveResult.estimates`.

    Returns
    -------
    AdaptiveResult

    Raises
    ------
    ParameterError
        A scenario value is out of range.

    Examples
    --------
    >>> from rfob_cli import run_adaptive, scenario_vertical
    >>> res = run_adaptive(scenario_vertical())
    >>> [u.kind for u in res.updates]
    ['release', 'plant']
    """
    return _run(scenario, True, progress, backend, traces)


def _checked(scenario, backend) -> AdaptiveScenario:
    # the scenario to run (default: horizontal), validated, and the backend
    sc = scenario_horizontal() if scenario is None else scenario
    _validate(sc)
    if backend not in ("auto", "c", "python"):
        raise ParameterError("backend", f"{backend!r} is invalid: allowed "
                             "'auto', 'c' or 'python'")
    return sc


def _run(scenario, adaptive, progress, backend, traces) -> AdaptiveResult:
    sc = _checked(scenario, backend)
    t0 = _time.perf_counter()
    eng = _Engine(sc, adaptive, backend)
    eng.run(progress)
    return eng.result(_time.perf_counter() - t0, traces)


def run_fixed(scenario: Optional[AdaptiveScenario] = None,
              progress: Optional[Callable[[int, int], None]] = None, *,
              backend: str = "auto", traces: bool = False) -> AdaptiveResult:
    """The same scenario without the Sec. IV re-design (Fig. 11(b)).

    The plant is still identified and applied (``alpha = beta``), the
    initial ``g`` and ``C_f`` are kept.  Same parameters as
    :func:`run_adaptive`.
    """
    return _run(scenario, False, progress, backend, traces)


def run_comparison(scenario: Optional[AdaptiveScenario] = None,
                   progress: Optional[Callable[[int, int], None]] = None, *,
                   backend: str = "auto", traces: bool = False,
                   **metric_options):
    """Adaptive and fixed runs of one scenario and their comparison.

    The two runs are identical up to the first re-design, so the fixed run
    continues from the adaptive engine's state there (its first kernel run
    is the adaptive engine's trial run, reused).  ``progress`` receives
    ``(done, total)`` over both runs (total = twice the samples).

    Returns
    -------
    (AdaptiveResult, AdaptiveResult, Comparison)
        Adaptive, fixed, :func:`compare` of the two.

    Examples
    --------
    >>> from rfob_cli import adapt, scenario_horizontal
    >>> adaptive, fixed, comparison = adapt(scenario_horizontal())
    >>> comparison.adaptive.settled, comparison.fixed.settled, len(adaptive.updates)
    (True, False, 2)
    """
    sc = _checked(scenario, backend)
    t0 = _time.perf_counter()
    n = sc.n_samples
    eng = _Engine(sc, True, backend)
    fixed_eng = None
    fork_trial = None
    while True:
        snapshot = _snapshot(eng) if fixed_eng is None else None
        more = eng.step()
        if fixed_eng is None and eng._fork_point is not None:
            # the step just applied the first re-design: branch the fixed
            # run from the state before it, reusing the trial kernel run
            fixed_eng = snapshot
            fixed_eng.adaptive = False
            fork_trial = eng._fork_point[1]
        if progress is not None:
            progress(eng.k0, 2 * n)
        if not more:
            break
    res_a = eng.result(_time.perf_counter() - t0, traces)
    t1 = _time.perf_counter()
    if fixed_eng is None:
        fixed_eng = _Engine(sc, False, backend)
        trial = None
    else:
        trial = fork_trial
    fixed_eng._trace_cache = eng.trace_phases
    while fixed_eng.step(trial):
        trial = None
        if progress is not None:
            progress(n + fixed_eng.k0, 2 * n)
    res_f = fixed_eng.result(_time.perf_counter() - t1, traces)
    if progress is not None:
        progress(2 * n, 2 * n)
    return res_a, res_f, compare(res_a, res_f, **metric_options)


def _snapshot(eng: _Engine) -> _Engine:
    """Shallow copy of the engine's mutable state (logs are lists of
    immutable arrays)."""
    c = object.__new__(_Engine)
    c.__dict__.update(eng.__dict__)
    c.logs = {k: list(v) for k, v in eng.logs.items()}
    c.mode_log = list(eng.mode_log)
    c.contacts = list(eng.contacts)
    c.updates = list(eng.updates)
    c.done = set(eng.done)
    c.ctrl_hist = list(eng.ctrl_hist)
    c.plant_hist = list(eng.plant_hist)
    c.state = eng.state.copy()
    c.trace_phases = {}
    return c


# --------------------------------------------------------------------------
# metrics
# --------------------------------------------------------------------------

@frozen
class ResponseMetrics:
    """Force response of one run from its last contact (true force).

    Attributes
    ----------
    contact_time_s : float
        Start of the evaluated force-control episode.
    overshoot_percent : float
        ``100 (max F - F_ref)/F_ref`` over the episode (includes the impact).
    peak_force_n : float
    oscillation_amplitude_n : float
        Peak-to-peak of ``F`` over the last ``late_window_s``.
    oscillation_decay_per_s : float
        Decay rate of the peak-to-peak envelope (windows of ``window_s``)
        from ``evaluate_from_s`` after contact to the end: ``-d ln(p2p)/dt``
        fitted by least squares (> 0: decaying; about 0: a sustained
        oscillation; nan when the envelope is below 1e-9 N throughout).
    envelope_ratio : float
        Late peak-to-peak over the first window's.
    settling_time_s : float
        From contact, 2 % band of ``F_ref``; nan if not settled.
    settled : bool
    steady_state_error_n : float
        ``F_ref - mean F`` over the late window.
    rms_error_late_n : float
        RMS of ``F - F_ref`` over the late window.
    """

    contact_time_s: float
    overshoot_percent: float
    peak_force_n: float
    oscillation_amplitude_n: float
    oscillation_decay_per_s: float
    envelope_ratio: float
    settling_time_s: float
    settled: bool
    steady_state_error_n: float
    rms_error_late_n: float

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@frozen
class Comparison:
    """Adaptive against fixed (Fig. 12 against Fig. 11(b)).

    Attributes
    ----------
    adaptive, fixed : ResponseMetrics
    oscillation_reduction : float
        ``1 - p2p_adaptive / p2p_fixed`` (late window).
    """

    adaptive: ResponseMetrics
    fixed: ResponseMetrics
    oscillation_reduction: float

    def as_dict(self) -> dict:
        return {"adaptive": self.adaptive.as_dict(),
                "fixed": self.fixed.as_dict(),
                "oscillation_reduction": self.oscillation_reduction}


def response_metrics(result: AdaptiveResult, *, late_window_s: float = 2.0,
                     window_s: float = 0.25, evaluate_from_s: float = 0.5,
                     settling_band: float = 0.02) -> ResponseMetrics:
    """Metrics of the last force-control episode of ``result``.

    ``evaluate_from_s`` (after contact) skips the impact for the envelope.

    Examples
    --------
    >>> from rfob_cli import response_metrics, run_adaptive, scenario_horizontal
    >>> m = response_metrics(run_adaptive(scenario_horizontal(design_objective='paper')))
    >>> m.settled, round(m.settling_time_s, 3)
    (True, 1.825)
    """
    from rfob_cli.numerics.stepinfo import step_info

    ts = result.scenario.sample_time_s
    nan = math.nan
    if not result.contact_samples:
        return ResponseMetrics(nan, nan, nan, nan, nan, nan, nan, False, nan,
                               nan)
    kc = result.contact_samples[-1]
    f = result.force_load_n[kc:]
    fr = result.scenario.reference.final_value()
    n = f.size
    t = np.arange(n) * ts
    late = f[max(0, n - int(round(late_window_s / ts))):]
    p2p = float(np.ptp(late)) if late.size else nan
    sse = float(fr - np.mean(late)) if late.size else nan
    rms = float(np.sqrt(np.mean((late - fr) ** 2))) if late.size else nan
    info = step_info(t, f, initial_value=0.0, final_value=fr, reference=fr,
                     settling_threshold=settling_band) if n > 2 else None
    w = max(2, int(round(window_s / ts)))
    a = int(round(evaluate_from_s / ts))
    env = []
    tm = []
    for s in range(a, n - w + 1, w):
        env.append(float(np.ptp(f[s:s + w])))
        tm.append((s + w / 2) * ts)
    env = np.asarray(env)
    decay = nan
    ratio = nan
    if env.size >= 2 and np.any(env > 1e-9):
        e = np.maximum(env, 1e-9)
        tt = np.asarray(tm)
        decay = float(-np.polyfit(tt, np.log(e), 1)[0])
        ratio = float(p2p / env[0]) if env[0] > 0 else nan
    over = nan if info is None else info.overshoot_percent
    return ResponseMetrics(
        contact_time_s=kc * ts, overshoot_percent=over,
        peak_force_n=float(np.max(f)) if n else nan,
        oscillation_amplitude_n=p2p, oscillation_decay_per_s=decay,
        envelope_ratio=ratio,
        settling_time_s=nan if info is None else info.settling_time_s,
        settled=bool(info is not None and info.settled),
        steady_state_error_n=sse, rms_error_late_n=rms)


def compare(adaptive: AdaptiveResult, fixed: AdaptiveResult,
            **metric_options) -> Comparison:
    """:func:`response_metrics` of both runs (same options)."""
    ma = response_metrics(adaptive, **metric_options)
    mf = response_metrics(fixed, **metric_options)
    red = (1.0 - ma.oscillation_amplitude_n / mf.oscillation_amplitude_n
           if mf.oscillation_amplitude_n > 0 else math.nan)
    return Comparison(ma, mf, red)


# --------------------------------------------------------------------------
# a custom path, and the friction limit cycle
# --------------------------------------------------------------------------

#: How far past the wall the approach ramp aims [m] (the horizontal scenario's 1 mm).
APPROACH_OVERTRAVEL_M = 1e-3


def approach_path(gap_m: float, start_s: float, speed_m_per_s: float) -> tuple[tuple, tuple]:
    """Waypoints of the horizontal scenario's path: hold ``gap_m`` away from
    the wall until ``start_s``, then approach at ``speed_m_per_s`` to
    :data:`APPROACH_OVERTRAVEL_M` past it (contact at ``start_s + gap_m/speed_m_per_s``).

    Parameters
    ----------
    gap_m : float
        Initial distance to the wall [m], in (0, 1].
    start_s : float
        Start of the approach [s], >= 0.
    speed_m_per_s : float
        Approach speed [m/s], in (0, 1].

    Returns
    -------
    waypoints_time_s, waypoints_position_m : tuple of float
        As :class:`AdaptiveScenario` takes them (positions relative to ``x_env``).

    Raises
    ------
    ParameterError
        A value out of its range (named ``gap_m``, ``start_s`` or ``speed_m_per_s``).

    Examples
    --------
    >>> from rfob_cli import approach_path
    >>> approach_path(0.015, 4.0, 0.01)  # the horizontal scenario's
    ((0.0, 4.0, 5.6), (-0.015, -0.015, 0.001))
    """
    gap = number("gap_m", gap_m, lo=0, lo_open=True, hi=1.0)
    start = number("start_s", start_s, lo=0)
    speed = number("speed_m_per_s", speed_m_per_s, lo=0, lo_open=True, hi=1.0)
    end = start + (gap + APPROACH_OVERTRAVEL_M) / speed
    return (0.0, start, round(end, 12)), (-gap, -gap, APPROACH_OVERTRAVEL_M)


@frozen
class FrictionLimitCycle:
    """A sustained force oscillation that Coulomb friction causes (not a design failure).

    Attributes
    ----------
    amplitude_p2p_n : float
        Peak-to-peak of the true force over the late window [N].
    frequency_hz : float
        Its dominant frequency [Hz].
    mean_error_n : float
        ``F_ref - mean F`` over the late window [N] (the oscillation is centred on the reference).
    band_n : float
        Half-width of the settling band (2 % of ``F_ref``) [N].
    coulomb_friction_n, coulomb_velocity_m_per_s : float
        The plant's ``k_clmb`` [N] and ``v_s`` [m/s] of eq. (41).
    settling_time_without_coulomb_s : float
        Settling time (2 %) of the same scenario with ``k_clmb = 0`` [s]: it settles.
    oscillation_without_coulomb_n : float
        Its late peak-to-peak [N].
    """

    amplitude_p2p_n: float
    frequency_hz: float
    mean_error_n: float
    band_n: float
    coulomb_friction_n: float
    coulomb_velocity_m_per_s: float
    settling_time_without_coulomb_s: float
    oscillation_without_coulomb_n: float

    def as_dict(self) -> dict:
        return dict(self.__dict__)

    def message(self) -> str:
        """One finding line."""
        return (f"the residual oscillation of {self.amplitude_p2p_n:.4g} N peak-to-peak "
                f"({self.frequency_hz:.3g} Hz, centred on F_ref within {abs(self.mean_error_n):.2g} N) "
                f"is a Coulomb-friction limit cycle (k_clmb = {self.coulomb_friction_n:g} N, "
                f"v_s = {self.coulomb_velocity_m_per_s:g} m/s), wider than the 2 % band "
                f"(+-{self.band_n:.3g} N): without Coulomb friction the same run settles in "
                f"{self.settling_time_without_coulomb_s:.3g} s (p-p {self.oscillation_without_coulomb_n:.2g} N), "
                "so it is the friction, not the design")


def friction_limit_cycle(result: AdaptiveResult, metrics: Optional[ResponseMetrics] = None, *,
                         progress: Optional[Callable[[int, int], None]] = None) -> Optional[FrictionLimitCycle]:
    """Whether a run that does not settle is held out of the band by Coulomb friction alone.

    The diagnosis is a counterfactual, not a threshold: when the run did not
    settle (2 %), did not diverge, its late mean force is inside the band
    (the oscillation is centred on the reference) and the plant has Coulomb
    friction, the same scenario is run again with ``k_clmb = 0``.  If that
    run settles, the sustained oscillation is a friction limit cycle (the
    steep ``tanh(v/v_s)`` of eq. (41) against the loop at the force
    set-point), and the function returns it; else None.

    Parameters
    ----------
    result : AdaptiveResult
        A run of :func:`run_adaptive` (or :func:`run_fixed`).
    metrics : ResponseMetrics, optional
        Its :func:`response_metrics` (computed if not given).
    progress : callable, optional
        ``progress(done, total)`` of the counterfactual run.

    Examples
    --------
    >>> from rfob_cli import friction_limit_cycle, run_adaptive, scenario_vertical
    >>> cycle = friction_limit_cycle(run_adaptive(scenario_vertical()))
    >>> round(cycle.amplitude_p2p_n, 3), round(cycle.frequency_hz, 1)
    (0.1, 20.5)
    """
    m = response_metrics(result) if metrics is None else metrics
    sc = result.scenario
    fr = sc.reference.final_value()
    band = 0.02 * abs(fr)
    if (m.settled or result.diverged or not result.contact_samples or sc.plant.coulomb_friction_n <= 0
            or not abs(m.steady_state_error_n) <= band):
        return None
    free = replace(sc, plant=replace(sc.plant, coulomb_friction_n=0.0))
    rerun = run_adaptive(free, progress=progress) if result.adaptive else run_fixed(free)
    m0 = response_metrics(rerun)
    if not m0.settled or rerun.diverged:
        return None
    ts = sc.sample_time_s
    f = result.force_load_n[result.contact_samples[-1]:]
    late = f[max(0, f.size - int(round(2.0 / ts))):]
    spectrum = np.abs(np.fft.rfft(late - late.mean()))
    freq = np.fft.rfftfreq(late.size, ts)
    peak = float(freq[1 + int(np.argmax(spectrum[1:]))]) if late.size > 2 else math.nan
    return FrictionLimitCycle(
        amplitude_p2p_n=m.oscillation_amplitude_n, frequency_hz=peak, mean_error_n=m.steady_state_error_n,
        band_n=band, coulomb_friction_n=sc.plant.coulomb_friction_n,
        coulomb_velocity_m_per_s=sc.plant.coulomb_smoothing_m_per_s,
        settling_time_without_coulomb_s=m0.settling_time_s, oscillation_without_coulomb_n=m0.oscillation_amplitude_n)
