"""The sampled loop as the drive runs it: a linear discrete-time model and its verdict.

The model is exactly the controller of :mod:`rfob_cli.loop.discretization`
(the coefficients the simulation kernel and ``rfob export`` use) closed
around the plant of eq. (40) on the environment of eq. (6):

* plant ``M x'' = K_F I - D x' - K x`` (bilateral contact, no friction),
  discretised exactly for the current held over a sample (ZOH), or, with
  ``substeps=N``, by the kernel's ``N`` semi-implicit Euler sub-steps;
* the measured position ``y[k] = x[k]``; the velocity filter, DOB and RFOB
  as discretised; the force controller ``a_des = C_f (F_ref - F_load_hat)``
  in force mode, linearised at rest (no saturation; the RFOB's Coulomb model
  ``k_clmb tanh(v/v_s)`` enters with its slope at ``v = 0``, ``k_clmb/v_s``:
  a large slope can destabilise the small-signal loop, and the simulation
  then shows the limit cycle);
* a delay line of ``delay_samples`` currents between controller and plant.

The controller's matrices are obtained by evaluating its (linear) update law
on unit vectors, so the model cannot drift from the law the kernel runs.

Margins are those of the loop broken at the plant input (the applied
current): ``L(z) = -I_applied(z)/I_in(z)`` with ``F_ref = 0``, the
observers' own use of the commanded current staying closed, as in the
firmware.
"""

from __future__ import annotations

import cmath
import math


import numpy as np

from rfob_cli.loop.discretization import ControllerCoefficients, controller_coefficients
from rfob_cli.loop.model import Loop
from rfob_cli.loop.validation import SAMPLE_TIME_RANGE_S, number
from rfob_cli.numerics.linalg import discrete_response, zoh
from rfob_cli.numerics.margins import Margins, stability_margins
from rfob_cli.records import frozen

__all__ = ["SampledLoop", "sampled_loop", "controller_matrices", "continuous_margins", "MIN_SAMPLE_TIME_S",
           "MAX_SAMPLE_TIME_S"]

MIN_SAMPLE_TIME_S = SAMPLE_TIME_RANGE_S[0]
"""Shortest sample time analysed or exported [s] (10 MHz; below, the poles crowd at z = 1)."""
MAX_SAMPLE_TIME_S = SAMPLE_TIME_RANGE_S[1]
"""Longest sample time analysed or exported [s]."""

_CONTROLLER_STATES = ("y_prev", "v_hat", "q_dob", "q_rfob")


def _law(co: ControllerCoefficients, c: np.ndarray, y: np.ndarray, v: np.ndarray, fr: np.ndarray):
    # the linear part of one force-mode sample of discretization.UPDATE_LAW, column-wise
    yp, vh, qd, qr = c
    vel = co.velocity
    if vel.ideal:
        vh = v
    else:
        vh = vel.pole * vh + vel.gain * ((y - yp) / co.sample_time_s)
    ud0 = co.dob_velocity_gain_kg_per_s * vh
    ur0 = co.rfob_velocity_gain_kg_per_s * vh
    fdis0 = (qd + co.dob.b0 * ud0) - ud0
    # the friction model's slope at v = 0 (tanh'(0) = 1): the kernel's Jacobian at rest
    slope = co.viscous_friction_hat_n_s_per_m + co.coulomb_friction_hat_n / co.coulomb_smoothing_hat_m_per_s
    fhat0 = (qr + co.rfob.b0 * ur0) - ur0 - slope * vh
    i = (co.nominal_mass_kg * (co.c_f_per_kg * (fr - fhat0)) + fdis0) / co.force_denominator_n_per_a
    ud = co.nominal_thrust_n_per_a * i + ud0
    ur = co.identified_thrust_n_per_a * i + ur0
    qd = co.dob.pole * (qd + co.dob.b0 * ud) + co.dob.b1 * ud
    qr = co.rfob.pole * (qr + co.rfob.b0 * ur) + co.rfob.b1 * ur
    # the estimate the kernel records at this sample (its O_FHAT output)
    fhat = fhat0 + co.rfob.b0 * co.identified_thrust_n_per_a * i
    return np.array([y, vh, qd, qr]), i, fhat


def controller_matrices(co: ControllerCoefficients, *, estimate: bool = False):
    """``(Ac, Bc, Cc, Dc)`` of the controller in force mode: state ``(y_prev, v_hat, q_D, q_R)``,
    input ``(y, v, F_ref)`` (``v``: the true velocity, used only with ideal velocity), output ``I``.

    With ``estimate=True`` also ``(Ce, De)``: the output ``F_load_hat`` that the kernel records at the
    sample (after the current's feedthrough into the RFOB)."""
    n, m = 4, 3
    basis = np.eye(n + m)
    nxt, i, fhat = _law(co, basis[:n], basis[n], basis[n + 1], basis[n + 2])
    mats = (nxt[:, :n], nxt[:, n:], i[:n].reshape(1, n), i[n:].reshape(1, m))
    return (*mats, fhat[:n].reshape(1, n), fhat[n:].reshape(1, m)) if estimate else mats


@frozen
class SampledLoop:
    """Verdict on the sampled closed loop ``F_ref -> F_load``.

    Attributes
    ----------
    loop : Loop
        The loop analysed (its sample time, discretisations and delay).
    ideal_velocity : bool
    substeps : int or None
        Plant discretisation: None exact ZOH, else the kernel's sub-steps.
    states : tuple of str
    a, b, c, d : ndarray
        Closed loop ``z[k+1] = A z[k] + B F_ref[k]``, ``F_load[k] = C z[k] + D F_ref[k]``.
    poles_z : tuple of complex
        Eigenvalues of ``A``, largest modulus first.
    margins : Margins or None
        Of the loop broken at the plant input (module docstring); None when not asked for.
    open_loop : tuple of ndarray
        ``(A, B, C, D)`` of that loop gain ``L`` (input: the applied current
        injected at the plant; output: minus the applied current the loop
        returns).
    """

    loop: Loop
    ideal_velocity: bool
    substeps: int | None
    states: tuple
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    poles_z: tuple
    margins: Margins
    open_loop: tuple = ()
    c_estimate: np.ndarray | None = None
    d_estimate: np.ndarray | None = None

    @property
    def sample_time_s(self) -> float:
        return self.loop.sample_time_s

    @property
    def spectral_radius(self) -> float:
        """Largest pole modulus (< 1: stable)."""
        return max(abs(p) for p in self.poles_z)

    @property
    def stable(self) -> bool:
        """All poles strictly inside the unit circle."""
        return self.spectral_radius < 1.0

    @property
    def poles_s(self) -> tuple:
        """s-plane equivalents ``ln(z)/Ts`` [rad/s] (a pole at z = 0 maps to -inf)."""
        ts = self.sample_time_s
        return tuple(complex(-math.inf, 0.0) if p == 0 else cmath.log(p) / ts for p in self.poles_z)

    @property
    def least_damping(self) -> float:
        """Smallest damping ratio ``-Re s/|s|`` over the poles with ``z != 0`` (1 for real poles)."""
        zetas = [(-s.real / abs(s)) if abs(s) > 0 else 1.0 for s in self.poles_s if math.isfinite(s.real)]
        return min(zetas) if zetas else 1.0

    @property
    def dc_gain(self) -> float:
        """``F_load / F_ref`` in steady state (1 when the loop tracks; nan if unstable)."""
        if not self.stable:
            return math.nan
        n = self.a.shape[0]
        if self.loop.k_env_n_per_m == 0.0:
            # the position's mode at z = 1 makes I - A singular, but the force does not see it (a
            # removable singularity of H(z)): the mean of H(1 +- eps) is H(1) to O(eps^2)
            eps = 1e-6
            h = [(self.c @ np.linalg.solve(z * np.eye(n) - self.a, self.b) + self.d)[0, 0] for z in (1 + eps, 1 - eps)]
            return float(0.5 * (h[0] + h[1]))
        return float((self.c @ np.linalg.solve(np.eye(n) - self.a, self.b) + self.d)[0, 0])

    def step(self, n: int) -> np.ndarray:
        """``F_load`` over ``n`` samples for a unit ``F_ref`` step from rest."""
        return self.response(np.ones(n))

    def response(self, f_ref, *, estimate: bool = False) -> np.ndarray:
        """``F_load`` (or, with ``estimate``, ``F_load_hat``) at the samples for the reference
        ``f_ref[k]`` (one value a sample), from rest."""
        u = np.asarray(f_ref, dtype=np.float64).reshape(-1)
        c, d = (self.c_estimate, self.d_estimate) if estimate else (self.c, self.d)
        return discrete_response(self.a, self.b[:, 0], c[0], u) + float(d[0, 0]) * u

    def as_dict(self) -> dict:
        """The ``sampled_loop`` block of a JSON document."""
        return {
            "sample_time_s": self.sample_time_s,
            "delay_samples": self.loop.delay_samples,
            "discretization": {"velocity": self.loop.velocity_discretization,
                               "dob": self.loop.dob_discretization,
                               "rfob": self.loop.rfob_discretization},
            "ideal_velocity": self.ideal_velocity,
            "plant_discretization": "zoh" if self.substeps is None else f"{self.substeps} semi-implicit Euler sub-steps",
            "stable": self.stable,
            "spectral_radius": self.spectral_radius,
            "least_damping": self.least_damping,
            "dc_gain": self.dc_gain,
            "poles_z": [{"re": p.real, "im": p.imag} for p in self.poles_z],
            "poles_s_rad_s": [{"re": p.real, "im": p.imag} for p in self.poles_s],
            "margins": self.margins.as_dict(),
        }


def _plant(loop: Loop, ts: float, substeps: int | None):
    m, kf = loop.mass_kg, loop.thrust_n_per_a
    k, d = loop.k_env_n_per_m, loop.d_env_n_s_per_m
    a = np.array([[0.0, 1.0], [-k / m, -d / m]])
    b = np.array([[0.0], [kf / m]])
    if substeps is None:
        return zoh(a, b, ts)
    # the kernel's sub-step: v += h (K_F u - K x - D v)/M; x += h v
    h = ts / substeps
    step = np.array([[1.0 - h * h * k / m, h * (1.0 - h * d / m)], [-h * k / m, 1.0 - h * d / m]])
    gstep = np.array([[h * h * kf / m], [h * kf / m]])
    phi, gam = np.eye(2), np.zeros((2, 1))
    for _ in range(substeps):
        phi, gam = step @ phi, step @ gam + gstep
    return phi, gam


def sampled_loop(loop: Loop, *, ideal_velocity: bool = False, substeps: int | None = None,
                 coefficients: ControllerCoefficients | None = None, margins: bool = True) -> SampledLoop:
    """The linear model of the sampled loop that the kernel (and the exported controller) runs.

    Parameters
    ----------
    loop : Loop
        Plant, environment, gains, ``sample_time_s``, the three
        discretisations and ``delay_samples``.
    ideal_velocity : bool
        True velocity instead of the pseudo-derivative.
    substeps : int, optional
        Discretise the plant as the simulation kernel integrates it
        (``substeps`` semi-implicit Euler steps per sample) instead of exactly.
    coefficients : ControllerCoefficients, optional
        The controller's numbers (default: ``controller_coefficients(loop)``;
        e.g. rounded to float32 by the exporter).
    margins : bool
        Compute the margins (default); False leaves ``margins`` None (a model only simulated, as
        :class:`rfob_cli.simulation.run.SampledLoopModel`).

    Raises
    ------
    rfob_cli.errors.ParameterError
        ``sample_time_s`` outside [:data:`MIN_SAMPLE_TIME_S`, :data:`MAX_SAMPLE_TIME_S`].

    Examples
    --------
    >>> from rfob_cli import design
    >>> s = sampled_loop(design().loop)
    >>> s.stable, round(s.dc_gain, 9), len(s.poles_z)
    (True, 1.0, 6)
    """
    # one range for every command that judges the sampled loop (stability, check-bounds, export): at
    # Ts = 1e-300 every pole rounds to z = 1 and the verdict would be noise
    ts = number("sample_time_s", loop.sample_time_s, lo=MIN_SAMPLE_TIME_S, hi=MAX_SAMPLE_TIME_S)
    co = controller_coefficients(loop, ideal_velocity=ideal_velocity) if coefficients is None else coefficients
    ap, bp = _plant(loop, ts, substeps)
    ac, bc, cc, dc, ce, de = controller_matrices(co, estimate=True)
    nd = co.delay_samples
    cy = np.array([[1.0, 0.0]])             # y = x
    cv = np.array([[0.0, 1.0]])             # true velocity
    cf = np.array([[loop.k_env_n_per_m, loop.d_env_n_s_per_m]])  # F_load = K x + D v
    # the controller's input (y, v, F_ref) from the plant state and F_ref
    dy = bc[:, :1] @ cy + bc[:, 1:2] @ cv   # effect of the plant state on the controller state
    iy = dc[:, :1] @ cy + dc[:, 1:2] @ cv   # ... on the current
    n = 2 + 4 + nd
    a = np.zeros((n, n))
    b = np.zeros((n, 1))
    # current command I = iy p + cc c + dc_r F_ref
    i_row = np.zeros((1, n))
    i_row[:, :2], i_row[:, 2:6] = iy, cc
    i_ref = dc[0, 2]
    # the applied current: I itself (no delay) or the last delay-line entry
    u_row = i_row.copy() if nd == 0 else np.eye(n)[[5 + nd]]
    u_ref = i_ref if nd == 0 else 0.0
    a[:2] = ap @ np.hstack([np.eye(2), np.zeros((2, n - 2))]) + bp @ u_row
    b[:2, 0] = bp[:, 0] * u_ref
    a[2:6, :2], a[2:6, 2:6] = dy, ac
    b[2:6, 0] = bc[:, 2]
    if nd:
        a[6] = i_row[0]
        b[6, 0] = i_ref
        for j in range(1, nd):
            a[6 + j, 5 + j] = 1.0
    c = np.hstack([cf, np.zeros((1, n - 2))])
    d = np.zeros((1, 1))
    c_est = np.zeros((1, n))
    c_est[:, :2] = de[:, :1] @ cy + de[:, 1:2] @ cv
    c_est[:, 2:6] = ce
    d_est = de[:, 2:3].copy()
    poles = np.linalg.eigvals(a)
    if loop.k_env_n_per_m == 0.0:
        # no stiffness: nothing depends on the position itself (the velocity filter differences it), whose
        # mode sits at z = 1, neither regulated nor seen by the force (as blockdiagram drops it at s = 0)
        i = int(np.argmin(np.abs(poles - 1.0)))
        if abs(poles[i] - 1.0) <= 1e-9:
            poles = np.delete(poles, i)
    # the measurement and delay states give exact poles at z = 0; their rounding noise (~1e-16)
    # is set to 0 so that the s-equivalents (-inf) do not depend on the platform's LAPACK
    top = float(np.max(np.abs(poles))) if poles.size else 0.0
    poles = np.where(np.abs(poles) <= 1e-12 * max(top, 1.0), 0.0, poles)
    poles = tuple(complex(p) for p in sorted(poles, key=lambda p: (-abs(p), -p.imag)))
    # open loop at the plant input: the plant driven by I_in, the loop's applied current out
    ao = a.copy()
    ao[:2] = ap @ np.hstack([np.eye(2), np.zeros((2, n - 2))])
    bo = np.zeros((n, 1))
    bo[:2] = bp
    co_row = u_row
    # L = -G (negative-feedback convention); with no delay the output I has no feedthrough from I_in
    open_loop = (ao, bo, -co_row, np.zeros((1, 1)))
    margins = stability_margins(*open_loop, sample_time_s=ts) if margins else None
    states = ("x", "v", *_CONTROLLER_STATES, *(f"i_cmd_{j}" for j in range(1, nd + 1)))
    return SampledLoop(loop=loop, ideal_velocity=ideal_velocity, substeps=substeps, states=states,
                       a=a, b=b, c=c, d=d, poles_z=poles, margins=margins, open_loop=open_loop,
                       c_estimate=c_est, d_estimate=d_est)



def continuous_margins(loop: Loop, *, ideal_velocity: bool = False) -> Margins:
    """Margins of the continuous loop (with the velocity filter ``g_v`` unless ``ideal_velocity``), broken at
    the plant input as for the sampled loop (:func:`rfob_cli.loop.blockdiagram.open_loop_at_plant_input`).

    Examples
    --------
    >>> from rfob_cli import design
    >>> m = continuous_margins(design(objective="paper").loop)
    >>> round(m.lag_margin_deg, 1), round(m.delay_margin_s * 1e3, 3)  # deg, ms
    (68.0, 1.627)
    """
    from rfob_cli.loop.blockdiagram import open_loop_at_plant_input

    ss = open_loop_at_plant_input(loop, ideal_velocity=ideal_velocity)
    return stability_margins(ss.A, ss.B, ss.C, ss.D)
