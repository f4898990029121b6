"""Design by an objective (rfob_cli.synthesis.objective) against independent references.

Nothing here trusts the module's own evaluator.  The references are written
from the paper and the block equations of Fig. 4 in this file:

* the force the objective judges, ``F = (1 + s/g) F_hat`` with ``F_hat / F_ref``
  of eq. (28) (misprint 1 of docs NOTES fixed: numerator ``C_f M alpha g (D s +
  K)``) or eq. (12), their poles from the characteristic polynomial built from
  ``alpha g`` and ``C_f`` (companion-matrix eigenvalues); the factor ``(1 +
  s/g)`` is checked against a python-control interconnection of the blocks of
  Fig. 4 whose output is the force ``D x' + K x`` itself;
* the full loop of Fig. 4 *with* the velocity filter, as an ``A`` matrix
  written here from the block equations (checked against
  ``force_loop`` and python-control below);
* the 2 % settling time of the step response ``y = 1 + sum r_i exp(p_i t)``
  by a sampled scan (a rigorous lower bound: the last sample outside the band)
  and a fine scan plus bisection (checked against python-control);
* the admissible set from the paper's formulas, parametrised by
  ``(xi, w_n)``: ``p`` from (29) ((20) for D = 0), ``alpha g`` from (30)/(21),
  ``C_f`` from (31)/(22); admissible when ``p > 0``, ``0 < alpha g <= g_v/2``
  (5) and ``0 < xi <= 1``; damping: (14)-(16) with ``0.707 <= xi <= 1``.

The brute-force grid and the worst measured ratio are in
:func:`test_fast_design_against_brute_force`; run with ``-s`` to see the
summary line.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

import rfob_cli as rfob
from rfob_cli.errors import ParameterError
from rfob_cli.loop.blockdiagram import force_loop
from rfob_cli.synthesis import objective as ob

BAND = 0.02
FLOOR = ob.DEFAULT_MIN_DAMPING
XI_TOP = 1.0 - 1e-6
"""Largest xi of the brute-force grids: at xi = 1 the pair is a double pole
and the partial fractions of the reference are undefined; the settling time is
continuous there, so 1 - 1e-6 stands for 1 (the chosen designs are evaluated
at their own xi, a coinciding pair split by 1e-7 relative, far below the band)."""


# ======================================================================
# independent references


def _roots_monic(c):
    """Roots of monic polynomials (rows ``[1, c1, ..., cn]``): companion eigenvalues."""
    n = c.shape[1] - 1
    a = np.zeros((c.shape[0], n, n))
    a[:, 0, :] = -c[:, 1:]
    a[:, np.arange(1, n), np.arange(n - 1)] = 1.0
    return np.linalg.eigvals(a)


def model(m, d, k, ag, cf, alpha=1.0):
    """The force ``F_ref -> F = (1 + s/g) F_hat``, ``F_hat`` of eq. (28) (eq. (12) for k = 0), normalised by
    M: poles (N, n) and numerator coefficients, highest power first (N, 3)."""
    ag = np.atleast_1d(np.asarray(ag, float))
    cf = np.atleast_1d(np.asarray(cf, float))
    one = np.ones_like(ag)
    if k == 0.0:
        den = np.stack([one, ag + d / m, cf * ag * d], axis=1)
        num = np.stack([0.0 * one, cf * ag * d], axis=1)
    else:
        den = np.stack([one, ag + d / m, k / m + cf * ag * d, cf * ag * k], axis=1)
        num = np.stack([cf * ag * d, cf * ag * k], axis=1)
    w = alpha / ag  # 1/g
    num = np.stack([w * num[:, 0], num[:, 0] + w * num[:, 1], num[:, 1]], axis=1)  # times (1 + w s)
    poles = _roots_monic(den)
    # a coinciding pair (xi = 1 exactly): split by 1e-7 relative so that the partial fractions exist
    for i in range(poles.shape[1]):
        for j in range(i):
            close = np.abs(poles[:, i] - poles[:, j]) < 1e-7 * np.abs(poles[:, i])
            poles[close, i] *= 1.0 + 1e-7
    return poles, num


def eq28_tf(m, d, k, ag, cf):
    """Eq. (28) (eq. (12) for k = 0), ``F_ref -> F_hat``, in python-control."""
    if k == 0.0:
        return control.tf([cf * ag * d], [1.0, ag + d / m, cf * ag * d])
    return control.tf([cf * ag * d, cf * ag * k], [1.0, ag + d / m, k / m + cf * ag * d, cf * ag * k])


def model_tf(m, d, k, ag, cf, alpha=1.0):
    """The force of :func:`model` in python-control."""
    return control.tf([alpha / ag, 1.0], [1.0]) * eq28_tf(m, d, k, ag, cf)


def _residues(poles, num):
    r = np.empty_like(poles)
    for i in range(poles.shape[1]):
        pi = poles[:, i]
        den = pi.copy()
        for j in range(poles.shape[1]):
            if j != i:
                den = den * (pi - poles[:, j])
        r[:, i] = (num[:, 0] * pi**2 + num[:, 1] * pi + num[:, 2]) / den
    return r


def _err(r, poles, t):
    """|y(t) - 1| at times t of shape (N, M)."""
    return np.abs(np.einsum("in,inm->im", r, np.exp(poles[:, :, None] * t[:, None, :])).real)


def _err_uniform(r, poles, dt, n):
    """|y - 1| at 0, dt, ..., (n - 1) dt (powers of exp(p dt))."""
    z = np.repeat(np.exp(poles * dt[:, None])[:, :, None], n, axis=2)
    z[:, :, 0] = 1.0
    return np.abs(np.einsum("in,inm->im", r, np.cumprod(z, axis=2)).real)


def _t_envelope(r, poles):
    """Time after which sum |r_i| exp(Re p_i t) <= band: |y - 1| cannot leave the band after it."""
    mag, sig = np.abs(r), poles.real
    hi = np.log(np.maximum(mag.sum(1), BAND) / BAND) / np.min(-sig, axis=1)
    lo = np.zeros_like(hi)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        above = (mag * np.exp(sig * mid[:, None])).sum(1) > BAND
        lo, hi = np.where(above, mid, lo), np.where(above, hi, mid)
    return hi


def settling_lower_bound(poles, num, n_coarse=150, chunk=256):
    """Last sample outside the band on a grid of spacing <= t_env/n_coarse and <= 1/12 of the
    fastest period: a rigorous lower bound of the 2 % settling time.  Also returns what
    :func:`settling_refine` needs."""
    n_d = poles.shape[0]
    r = _residues(poles, num)
    tu = _t_envelope(r, poles)
    w = np.abs(poles.imag).max(1)
    dt = np.minimum(tu / n_coarse, np.where(w > 0, 2 * np.pi / (12 * np.maximum(w, 1e-300)), np.inf))
    lb = np.zeros(n_d)
    for s in range(0, n_d, chunk):
        sl = slice(s, s + chunk)
        n = int(min(np.ceil(np.max(tu[sl] / dt[sl])), 3000)) + 1
        dt[sl] = np.maximum(dt[sl], tu[sl] / (n - 1))  # any grid gives a lower bound; refine restores the rest
        t = dt[sl, None] * np.arange(n)[None, :]
        outside = (_err_uniform(r[sl], poles[sl], dt[sl], n) > BAND) & (t <= tu[sl, None])
        last = n - 1 - np.argmax(outside[:, ::-1], axis=1)
        lb[sl] = np.where(outside.any(1), t[np.arange(t.shape[0]), last], 0.0)
    return lb, (dt, tu, r)


def settling_refine(poles, lb, aux, n_fine=3000):
    """The settling time: a fine scan of [lb - dt, t_env] (<= 1/400 period), then bisection."""
    dt, tu, r = aux
    a = np.maximum(lb - dt, 0.0)
    w = np.abs(poles.imag).max(1)
    h = np.minimum((tu - a) / n_fine, np.where(w > 0, 2 * np.pi / (400 * np.maximum(w, 1e-300)), np.inf))
    n = int(min(np.ceil(np.max((tu - a) / h)), 50 * n_fine)) + 1
    t = a[:, None] + h[:, None] * np.arange(n)[None, :]
    outside = (_err(r, poles, t) > BAND) & (t <= tu[:, None])
    last = n - 1 - np.argmax(outside[:, ::-1], axis=1)
    lo = t[np.arange(t.shape[0]), last]
    hi = lo + h
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        o = _err(r, poles, mid[:, None])[:, 0] > BAND
        lo, hi = np.where(o, mid, lo), np.where(o, hi, mid)
    return np.where(outside.any(1), 0.5 * (lo + hi), lb)


def settling(poles, num):
    lb, aux = settling_lower_bound(poles, num)
    return settling_refine(poles, lb, aux)


def vf_poles(m, d, k, gv, ag, cf, alpha=1.0):
    """Eigenvalues of Fig. 4 with the velocity filter g_v s/(s + g_v), written here from the blocks.

    States ``x, v, v_m, q_dob, q_rfob``; ``M_mn = alpha M``, ``K_Fn = K_F`` (K_F cancels: only
    ``K_F I`` enters), perfect identification (``M_hat = M``), ``g_DOB = g_RFOB = alpha g / alpha``.
    ``K_F I = M_mn C_f (F_ref - q_r + g M v_m) + q_d - g M_mn v_m``.
    """
    ag = np.atleast_1d(np.asarray(ag, float))
    cf = np.atleast_1d(np.asarray(cf, float))
    g, mn = ag / alpha, alpha * m
    kfi = np.zeros((ag.size, 5))
    kfi[:, 2] = mn * cf * g * m - g * mn
    kfi[:, 3] = 1.0
    kfi[:, 4] = -mn * cf
    a = np.zeros((ag.size, 5, 5))
    a[:, 0, 1] = 1.0
    a[:, 1, :] = kfi / m
    a[:, 1, 0] -= k / m
    a[:, 1, 1] -= d / m
    a[:, 2, 1], a[:, 2, 2] = gv, -gv
    a[:, 3, :] = g[:, None] * kfi
    a[:, 3, 2] += g * g * mn
    a[:, 3, 3] -= g
    a[:, 4, :] = g[:, None] * kfi
    a[:, 4, 2] += g * g * m
    a[:, 4, 4] -= g
    if k == 0.0:
        a = a[:, 1:, 1:]  # damping: nothing depends on x (its mode at 0 is not regulated)
    return np.linalg.eigvals(a)


def least_damping(poles):
    """Least damping ratio of the complex pairs (1 when all real; negative if unstable)."""
    z = -poles.real / np.abs(poles)
    cplx = np.abs(poles.imag) > 1e-7 * np.abs(poles)
    return np.where(cplx, z, 1.0).min(1)


# ---------------------------------------------------------------- the admissible set


def stiff_designs(m, d, k, gv, xi, wn):
    """Sec. IV-B/C at (xi, w_n): match eq. (28) to (s + p)(s^2 + 2 xi w_n s + w_n^2)."""
    with np.errstate(all="ignore"):
        p = (k / m - wn**2) / (2 * xi * wn - wn**2 * d / k)  # (29); (20) for D = 0
        ag = 2 * xi * wn + p - d / m  # (30); (21)
        cf = wn**2 * p / (ag * k)  # (31); (22)
        ok = (p > 0) & (ag > 0) & (ag <= gv / 2 * (1 + 1e-9)) & (xi > 0) & (xi <= 1) & np.isfinite(cf) & (cf > 0)
    return ag, cf, ok


def damping_designs(m, d, gv, xi, wn):
    """Sec. IV-A at (xi, w_n): (14), (15), admissible by (16) and 0.707 <= xi <= 1."""
    with np.errstate(all="ignore"):
        ag = 2 * xi * wn - d / m  # (14)
        cf = wn**2 / (ag * d)  # (15)
        band = gv / 2 + d / m
        ok = (xi >= 0.707) & (xi <= 1) & (2 * xi * wn > d / m) & (2 * xi * wn <= band * (1 + 1e-9)) & (ag > 0)
    return ag, cf, ok


def designs(case, xi, wn):
    m, d, k, gv = case
    return damping_designs(m, d, gv, xi, wn) if k == 0.0 else stiff_designs(m, d, k, gv, xi, wn)


def _wn_box(case, xi):
    """Bounds of w_n of the admissible set at each xi (from 2 xi w_n + p <= g_v/2 + D/M with p > 0)."""
    m, d, k, gv = case
    b = gv / 2 + d / m
    if k == 0.0:
        return d / m / (2 * xi), b / (2 * xi)
    w0 = math.sqrt(k / m)
    return w0**2 / (np.sqrt(xi**2 * b**2 + w0**2) + xi * b), b / (2 * xi)


def coarse_grid(case, nx, nw, xi_range):
    """nx xi values; for each, nw log-spaced w_n over the hull of its admissible w_n (found by
    a 2000-point scan of the box of :func:`_wn_box`), so that a thin set still gets nw points."""
    x = np.linspace(*xi_range, nx)
    lo, hi = _wn_box(case, x)
    t = np.linspace(0.0, 1.0, 2000)
    lw = np.log(lo)[:, None] + t[None, :] * np.log(hi / lo)[:, None]
    _, _, ok = designs(case, np.repeat(x[:, None], t.size, 1), np.exp(lw))
    xs, ws = [], []
    for i in range(nx):
        j = np.flatnonzero(ok[i])
        if j.size == 0:
            continue
        a, b = lw[i, max(j[0] - 1, 0)], lw[i, min(j[-1] + 1, t.size - 1)]
        xs.append(np.full(nw, x[i]))
        ws.append(np.exp(np.linspace(a, b, nw)))
    if not xs:
        return np.zeros(0), np.zeros(0)
    return np.concatenate(xs), np.concatenate(ws)


class Best:
    """Running best of a brute force: settling time and the design, and the best damping."""

    def __init__(self):
        self.ts, self.design, self.zeta_max, self.n_admissible, self.n_floor = np.inf, None, -np.inf, 0, 0

    def offer(self, case, xi, wn, floor, n_precise=40):
        """Evaluate a batch of (xi, w_n); return the lower bounds (inf where not admissible / below floor)."""
        m, d, k, gv = case
        ag, cf, ok = designs(case, xi, wn)
        out = np.full(xi.size, np.inf)
        idx = np.flatnonzero(ok)
        self.n_admissible += idx.size
        if idx.size == 0:
            return out
        z = least_damping(vf_poles(m, d, k, gv, ag[idx], cf[idx]))
        self.zeta_max = max(self.zeta_max, float(z.max()))
        sel = idx[z >= floor]
        self.n_floor += sel.size
        if sel.size == 0:
            return out
        poles, num = model(m, d, k, ag[sel], cf[sel])
        lb, aux = settling_lower_bound(poles, num)
        out[sel] = lb
        # exact settling for every design whose lower bound could beat the best (the lowest first)
        order = np.argsort(lb)[:n_precise]
        order = order[lb[order] < self.ts]
        if order.size:
            ts = settling_refine(poles[order], lb[order], tuple(a[order] for a in aux))
            j = int(np.argmin(ts))
            if ts[j] < self.ts:
                i = sel[order[j]]
                self.ts, self.design = float(ts[j]), (float(xi[i]), float(wn[i]), float(ag[i]), float(cf[i]))
        return out


def brute_force(case, floor=FLOOR, nx=40, nw=60, xi_range=None):
    """Dense grid over the admissible set, then two zoom levels (+-1.5 cells, then +-0.15 cells,
    21 x 21 each) around the three best grid points of distinct xi."""
    m, d, k, gv = case
    if xi_range is None:
        xi_range = (0.707, XI_TOP) if k == 0.0 else (0.01, XI_TOP)
    best = Best()
    xi, wn = coarse_grid(case, nx, nw, xi_range)
    if xi.size == 0:
        return best
    lb = best.offer(case, xi, wn, floor)
    if not np.isfinite(lb).any():
        return best
    dx = (xi_range[1] - xi_range[0]) / (nx - 1)
    starts, seen = [], set()
    for i in np.argsort(lb):
        if not np.isfinite(lb[i]) or len(starts) == 3:
            break
        if xi[i] not in seen:
            seen.add(xi[i])
            starts.append(i)
    for i in starts:
        row = wn[xi == xi[i]]
        dlw = math.log(row[1] / row[0])
        x0, lw0 = xi[i], math.log(wn[i])
        for span in (1.5, 0.15):
            xs = np.clip(x0 + span * dx * np.linspace(-1, 1, 21), 1e-4, xi_range[1])
            lws = lw0 + span * dlw * np.linspace(-1, 1, 21)
            X, W = np.meshgrid(xs, np.exp(lws), indexing="ij")
            lb2 = best.offer(case, X.ravel(), W.ravel(), floor)
            if np.isfinite(lb2).any():
                j = int(np.argmin(lb2))
                x0, lw0 = X.ravel()[j], math.log(W.ravel()[j])
    return best


def chosen(case, dsg):
    """The design's settling time and least damping by the references here."""
    m, d, k, gv = case
    ag, cf = dsg.loop.alpha_g_rad_s, dsg.loop.c_f_per_kg
    poles, num = model(m, d, k, ag, cf)
    return float(settling(poles, num)[0]), float(least_damping(vf_poles(m, d, k, gv, ag, cf))[0])


def env_kwargs(case):
    m, d, k, gv = case
    if k == 0.0:
        return dict(env="damping", mass=m, thrust=1.0, gv=gv, d_env=d)
    if d == 0.0:
        return dict(env="stiff", mass=m, thrust=1.0, gv=gv, k_env=k)
    return dict(env="stiff-damping", mass=m, thrust=1.0, gv=gv, k_env=k, d_env=d)


def step_settling_control(sys, t_end, n=8_001, bands=(BAND,)):
    """2 % settling time of python-control's step response on a fine grid: the last
    sample outside the band, the crossing interpolated linearly (one value per band)."""
    t = np.linspace(0.0, t_end, n)
    y = np.asarray(control.step_response(sys, T=t).outputs).ravel()
    out = []
    for band in bands:
        e = np.abs(y - 1.0) - band
        o = np.flatnonzero(e > 0)
        if o.size == 0:
            out.append(0.0)
            continue
        j = o[-1]
        assert j < n - 1, "the response has not settled by t_end"
        out.append(float(t[j] + (t[j + 1] - t[j]) * e[j] / (e[j] - e[j + 1])))
    return out if len(bands) > 1 else out[0]


# ======================================================================
# the references themselves


def test_reference_block_diagram_matches_force_loop_and_python_control():
    """The A matrix written here, force_loop and a python-control interconnection of the
    blocks of Fig. 4 give the same poles (with g_v), for stiff-damping and damping."""
    for kw in (dict(env="stiff-damping", mass=0.35, thrust=12, gv=2000, k_env=800, d_env=15),
               dict(env="damping", mass=0.025, thrust=0.5, gv=1000, d_env=2, objective="paper")):
        dsg = rfob.design(**kw)
        lp = dsg.loop
        m, d, k, gv = lp.mass_kg, lp.d_env_n_s_per_m, lp.k_env_n_per_m, lp.g_v_rad_s
        mine = vf_poles(m, d, k, gv, lp.alpha_g_rad_s, lp.c_f_per_kg)[0]
        theirs = force_loop(lp).poles()
        assert_allclose(np.sort_complex(mine), np.sort_complex(theirs), rtol=1e-9, atol=1e-9)
        # python-control: the blocks of Fig. 4 as transfer functions, connected by signal name
        g, mn, cf = lp.g_dob_rad_s, lp.nominal_mass_kg, lp.c_f_per_kg
        plant = control.tf([1.0] if k == 0 else [1.0, 0.0], [m, d] if k == 0 else [m, d, k],
                           inputs="kfi", outputs="v")  # K_F I -> velocity
        filt = control.tf([gv], [1.0, gv], inputs="v", outputs="vm")
        # both observers: F_hat = g/(s+g) (K_F I + g M v_m) - g M v_m (DOB with M_mn, RFOB with M_hat = M)
        a1 = control.tf([g], [1.0, g], inputs="kfi", outputs="a1")
        a2 = control.tf([-g * mn, 0.0], [1.0, g], inputs="vm", outputs="a2")
        b2 = control.tf([-g * m, 0.0], [1.0, g], inputs="vm", outputs="b2")
        # K_F I = M_mn C_f (F_ref - F_load_hat) + F_dis_hat, F_dis_hat = a1 + a2, F_load_hat = a1 + b2
        ctrl = control.ss(np.zeros((0, 0)), np.zeros((0, 4)), np.zeros((1, 0)),
                          [[mn * cf, 1.0 - mn * cf, 1.0, -mn * cf]],
                          inputs=["Fref", "a1", "a2", "b2"], outputs="kfi")
        closed = control.interconnect([plant, filt, a1, a2, b2, ctrl], inplist="Fref", outlist="v")
        p_ctrl = np.sort_complex(control.poles(closed))
        # the same poles, and one more at -g (the observers share a1 here: a spare mode)
        assert p_ctrl.size == mine.size + 1
        assert np.min(np.abs(p_ctrl + g)) <= 1e-6 * g
        spare = int(np.argmin(np.abs(p_ctrl + g)))
        assert_allclose(np.sort_complex(np.delete(p_ctrl, spare)), np.sort_complex(mine), rtol=1e-6)


@pytest.mark.parametrize("kw", [dict(env="stiff-damping", d_env=61.1), dict(env="stiff-damping", alpha=2.0),
                                dict(env="stiff", alpha=0.5, k_env=3e4), dict(env="damping", mass=0.35, gv=2000),
                                dict(env="stiff-damping", mass=0.35, thrust=12, gv=2000, k_env=800, d_env=15)],
                         ids=["D61", "alpha2", "stiff-alpha05", "damping", "foam"])
def test_the_force_is_1_plus_s_over_g_times_eq28(kw):
    """F_ref -> F, the force D x' + K x itself, from a python-control interconnection of the blocks of
    Fig. 4 with ideal velocity and perfect identification (M_hat = M, K_F_hat = K_F, beta = alpha;
    M_mn = alpha M, K_Fn = K_F): equal to (1 + s/g) times eq. (28), g = alpha g / alpha, at 9
    frequencies to 1e-8, and its DC gain 1.  This is the model the objective judges."""
    dsg = rfob.design(**kw)
    lp = dsg.loop
    m, d, k = lp.mass_kg, lp.d_env_n_s_per_m, lp.k_env_n_per_m
    g, mn, cf, alpha = lp.g_dob_rad_s, lp.nominal_mass_kg, lp.c_f_per_kg, lp.alpha
    assert_allclose(mn, alpha * m, rtol=1e-12)
    den = [m, d, k] if k else [m, d]
    plant_v = control.tf([1.0, 0.0] if k else [1.0], den, inputs="kfi", outputs="v")   # K_F I -> x'
    plant_f = control.tf([d, k] if k else [d], den, inputs="kfi", outputs="F")          # K_F I -> F
    a1 = control.tf([g], [1.0, g], inputs="kfi", outputs="a1")
    a2 = control.tf([-g * mn, 0.0], [1.0, g], inputs="v", outputs="a2")   # the DOB's velocity part
    b2 = control.tf([-g * m, 0.0], [1.0, g], inputs="v", outputs="b2")    # the RFOB's (M_hat = M)
    ctrl = control.ss(np.zeros((0, 0)), np.zeros((0, 4)), np.zeros((1, 0)), [[mn * cf, 1.0 - mn * cf, 1.0, -mn * cf]],
                      inputs=["Fref", "a1", "a2", "b2"], outputs="kfi")
    closed = control.interconnect([plant_v, plant_f, a1, a2, b2, ctrl], inplist="Fref", outlist="F")
    ref = model_tf(m, d, k, lp.alpha_g_rad_s, cf, alpha=alpha)
    w = np.geomspace(1e-2, 1e2, 9) * g
    assert_allclose(closed(1j * w), ref(1j * w), rtol=1e-8)
    assert_allclose(control.dcgain(closed), 1.0, rtol=1e-9)
    # the module's model of the same design: its zero at -g, and its settling time python-control's
    c = ob.candidates(dsg.inputs, [dsg.xi], [dsg.gamma if k == 0 else dsg.k])
    assert c.ok[0]
    poles, z, wz = ob.force_model(dsg.inputs, c)
    assert_allclose(wz[0], 1.0 / g, rtol=1e-9)
    ts = ob.settling_times(poles, z, w=wz)[0]
    assert_allclose(ts, step_settling_control(closed, 3 * ts + 0.01, n=40_001), rtol=1e-3)


def test_reference_settling_against_python_control():
    """The reference settling time here against python-control's step response (fine grid)."""
    cases = [(0.35, 15.0, 800.0, 258.84, 13.991), (0.025, 2.0, 6500.0, 342.896, 2.29006),
             (0.025, 2.0, 0.0, 500.0, 168.2508)]
    for m, d, k, ag, cf in cases:
        poles, num = model(m, d, k, ag, cf)
        ts = settling(poles, num)[0]
        ref = step_settling_control(model_tf(m, d, k, ag, cf), 3 * ts + 0.05)
        assert_allclose(ts, ref, rtol=1e-4)
        lb, _ = settling_lower_bound(poles, num)
        assert lb[0] <= ts


# ======================================================================
# 1. the module's evaluator against python-control


def _random_pole_sets(rng, n):
    """Pairs (w_n, xi) incl. xi -> 1, with a real pole (often near the pair) and a zero."""
    out = []
    for i in range(n):
        wn = 10 ** rng.uniform(0, 3)
        kind = i % 4
        xi = [rng.uniform(0.05, 0.95), 1 - 10 ** rng.uniform(-6, -2), rng.uniform(0.3, 0.9),
              rng.uniform(0.4, 1 - 1e-3)][kind]
        pair = [complex(-xi * wn, wn * math.sqrt(1 - xi**2)), complex(-xi * wn, -wn * math.sqrt(1 - xi**2))]
        if kind == 0:
            out.append((np.array(pair), 0.0))  # pair only (eq. (12))
            continue
        # a real pole: near the pair's real part / its magnitude, or anywhere
        p = [xi * wn * rng.uniform(0.9, 1.1), wn * rng.uniform(0.8, 1.2), 10 ** rng.uniform(-1, 1) * wn,
             xi * wn * (1 + 1e-3 * rng.uniform(-1, 1))][kind]
        z = 0.0 if rng.uniform() < 0.3 else 10 ** rng.uniform(-1.5, 0.5) / p  # numerator 1 + z s
        out.append((np.array([-p + 0j, *pair]), z))
    return out


def test_settling_times_against_python_control():
    """rtol 1e-3 (the band crossing of the scan is interpolated; python-control's response is
    exact at its samples, the crossing here is interpolated at 1e-5 of the horizon).  The 2 %
    settling time jumps where a local extremum of y - 1 touches the band: a sample whose
    reference changes by more than 0.2 % when the band moves by +-0.05 % sits on such a jump
    and is skipped (counted; fewer than 1 in 5)."""
    rng = np.random.default_rng(20140101)
    sets = _random_pole_sets(rng, 16)
    skipped = checked_info = 0
    worst = 0.0
    for poles, z in sets:
        ts = ob.settling_times(poles[None, :], np.array([z]))[0]
        gain = float(np.prod(-poles).real)
        den = np.real(np.poly(poles))
        sys = control.tf([gain * z, gain] if z else [gain], den)
        slow = float(np.min(-poles.real))
        t_end = max(3.0 * ts, 12.0 / slow)
        ref, lo, hi = step_settling_control(sys, t_end, bands=(BAND, BAND * (1 - 5e-4), BAND * (1 + 5e-4)))
        if abs(lo - hi) > 2e-3 * ref:
            skipped += 1
            continue
        worst = max(worst, abs(ts / ref - 1))
        assert_allclose(ts, ref, rtol=1e-3, err_msg=f"poles {poles}, z {z}")
        if len(sets) - checked_info <= 2:  # python-control's own step_info, to its sample spacing
            info = control.step_info(sys, T=np.linspace(0, t_end, 8_001), SettlingTimeThreshold=BAND)
            assert_allclose(info["SettlingTime"], ref, atol=2 * t_end / 8_000)
        checked_info += 1
    assert skipped < len(sets) / 5
    print(f"\nsettling_times vs python-control: worst relative error {worst:.2e}, {skipped} skipped")


def test_bandwidths_against_python_control():
    """Against the first crossing of |H(jw)| = 10^(-3/20) (-3 dB, python-control's ``bandwidth``
    definition, ``dbdrop=-3``), |H| by python-control's frequency response, bracketed on a fine grid
    and solved by brentq: rtol 1e-8; against ``control.bandwidth`` itself at rtol 1e-6; and the
    closed form of the second-order samples at rtol 1e-9.  (An earlier draft of this test used
    1/sqrt(2), -3.0103 dB, which differs from python-control's -3 dB by ~0.2 % in frequency.)"""
    from scipy.optimize import brentq

    level = 10.0 ** (-3.0 / 20.0)
    rng = np.random.default_rng(7)
    for poles, z in _random_pole_sets(rng, 32):
        bw = ob.bandwidths(poles[None, :], np.array([z]))[0]
        gain = float(np.prod(-poles).real)
        sys = control.tf([gain * z, gain] if z else [gain], np.real(np.poly(poles)))
        a = np.abs(poles)
        w = np.geomspace(a.min() * 1e-3, a.max() * 1e3, 20001)
        mag = np.abs(sys(1j * w))
        j = int(np.argmax(mag < level))
        assert j > 0
        exact = brentq(lambda x: abs(sys(1j * x)) - level, w[j - 1], w[j], xtol=1e-14, rtol=1e-13)
        assert_allclose(bw, exact, rtol=1e-8, err_msg=f"poles {poles}, z {z}")
        assert_allclose(bw, control.bandwidth(sys), rtol=1e-6, err_msg=f"poles {poles}, z {z}")
        if poles.size == 2:
            wn, xi = a[0], -poles[0].real / a[0]
            q = 1 - 2 * xi**2  # |H|^2 = 10^(-0.3): u^2 = q + sqrt(q^2 + 10^0.3 - 1), u = w/w_n
            assert_allclose(bw, wn * math.sqrt(q + math.sqrt(q * q + 10**0.3 - 1)), rtol=1e-9)


# ======================================================================
# 2. brute force (the acceptance test of the issue)

MASSES = (0.025, 0.35, 3.0)
GVS = (1000.0, 2000.0)
ENVS = ([(0.0, k) for k in (100.0, 1500.0, 3e4)]  # stiff
        + [(d, k) for k in (100.0, 1500.0, 3e4) for d in (2.0, 20.0)]  # stiff-damping
        + [(d, 0.0) for d in (0.5, 5.0, 20.0)])  # damping
CASES = [(m, d, k, gv) for m in MASSES for gv in GVS for d, k in ENVS]

# The 11 cases of the first run (chosen/best 1.13 .. 1.78, a peak touching the band by 6e-8 .. 2e-6) pass since
# the search uses a band 0.5 % narrower and scans 48 samples a period (objective.evaluate).
KNOWN_MISSES: set = set()
# Table I's plant (M 0.025 kg, g_v 1000 rad/s) where the optimum lies on the bound (35), alpha g = g_v/2,
# in a dip of the settling time 2 % wide in xi, narrower than the first grid's spacing (found by a
# 1e6-point sweep that beat design() there, then 400 random K against this brute force): 1.975 x and
# 1.974 x before the search was seeded on the bound.
BOUND_CASES = [(0.025, 2.0, 5288.57, 1000.0), (0.025, 2.0, 5238.28, 1000.0)]
# and inside the set, K 6500 N/m: D = 13.089 and 17.7365 N s/m, valleys of the settling time about a cell
# of the first grid wide (1.166 x and 1.278 x, and 1.10-1.97 x in 18 of 120 random D in [1e-3, 100] N s/m,
# before the search also started from a finer grid over the designs meeting the floor); D = 16.4404,
# 14.2925 and 72.1547 N s/m, valleys narrower still (16.44: 0.005 wide in log k), 1.171 x, 1.149 x and
# 1.105 x with that grid as fine as the first and one start from it (8 of 304 random D below 100 N s/m
# above 1.10 x, three draws; none with the grid twice as fine and its three best separated points)
VALLEY_CASES = [(0.025, 13.089, 6500.0, 1000.0), (0.025, 17.7365, 6500.0, 1000.0),
                (0.025, 16.4404, 6500.0, 1000.0), (0.025, 14.2925, 6500.0, 1000.0), (0.025, 72.1547, 6500.0, 1000.0)]
# where the force's late hump (the near-cancelled pair at xi = 1) passed between the scan's samples
# and the search chose a design whose true peak is 2.0005 %: 2.41 x the brute force before optimise
# verified its result (test_a_late_hump_between_the_scans_samples_is_verified)
HUMP_CASES = [(0.025, 78.546, 6500.0, 1000.0)]
# D/M >> g_v, where the branch psi k > 1 of (36) is a sliver in k narrower than the first grid's spacing
# (w_n about D/(2M)): 6046 x and 11815 x the brute force (14.0 s and 15.3 s against 2.3 ms and 1.3 ms)
# while the seeds on the bound (35) of that branch were kept to w_n <= g_v/2 (objective._bound_seeds);
# found by a random brute force of 1000 draws (M 0.01-10 kg, g_v 300-1e4 rad/s, K 10-1e6 N/m, D
# 0.01-1e3 N s/m, log-uniform, a third each stiff, stiff-damping, damping): 5 draws at 6046-141234 x
# with the old seeds; now 2 at 1.26-1.27 x (a valley narrower than the grids at 0.0634 kg, D 39.6
# N s/m, K 20537 N/m, g_v 491 rad/s, the same before; 0.0142 kg, D 397 N s/m, K 17.6 N/m, g_v 3893
# rad/s on that sliver, 1.4e5 x before), every other within 1.07 x
SLIVER_BRANCH_CASES = [(0.07808326057045215, 226.99026533698353, 23.716780355274363, 1166.3268750260424),
                       (0.08369229763690501, 627.7049047321776, 89.61724921530359, 1014.3686836639498)]
BRUTE_CASES = list(CASES) + BOUND_CASES + VALLEY_CASES + HUMP_CASES + SLIVER_BRANCH_CASES


@pytest.fixture(scope="module")
def ratio_log():
    log = {}
    yield log
    ok = {c: v for c, v in log.items() if c not in KNOWN_MISSES}
    bad = {c: v for c, v in log.items() if c in KNOWN_MISSES}
    if ok:
        worst = max(ok, key=ok.get)
        print(f"\nbrute force: {len(log)} cases with the floor met; worst ratio chosen/best outside "
              f"KNOWN_MISSES = {ok[worst]:.4f} at (M, D, K, g_v) = {worst}")
    if bad:
        print("KNOWN_MISSES ratios: " + ", ".join(f"{c}: {v:.3f}" for c, v in sorted(bad.items())))


@pytest.mark.parametrize("case", BRUTE_CASES, ids=lambda c: "M{}-D{}-K{}-gv{}".format(*c))
def test_fast_design_against_brute_force(case, ratio_log):
    """The default design (objective fast) against a dense brute force over the admissible set
    (40 xi x 60 w_n over each xi's admissible w_n, then 2 zooms of 21 x 21 around the best 3):
    settling time <= 1.10 x the brute-force best, floor met whenever the brute force met it;
    where nothing on the grid meets it, the design is flagged and at least as damped as the
    grid's best damped design.

    Measured (79 cases: M 0.025/0.35/3 kg, g_v 1000/2000 rad/s; stiff K 100/1500/3e4; stiff-damping
    K 100/1500/3e4 x D 2/20; damping D 0.5/5/20; and the 2 BOUND_CASES and 5 VALLEY_CASES): in the 75 cases where the
    brute force meets the floor the ratio is <= 1.0802 (Table I, D 14.2925; the worst is printed by the
    -s summary line; 1.0518 among the 72 before the last three VALLEY_CASES, now 1.0331); the
    BOUND_CASES and VALLEY_CASES 0.99-1.08.  11 cases of the first run were
    1.13 .. 1.78 (a peak touching the band; fixed, see test_reported_settling_time_is_true).
    """
    m, d, k, gv = case
    dsg = rfob.design(**env_kwargs(case))
    best = brute_force(case)
    assert best.n_admissible > 0, "the brute force found no admissible design"
    assert dsg.loop is not None
    ts, zeta = chosen(case, dsg)
    # the chosen design is in the set the brute force searched
    xi, wn = dsg.xi, dsg.wn
    ag, cf, ok = designs(case, np.array([xi]), np.array([wn]))
    assert ok[0], f"chosen design (xi {xi}, w_n {wn}) is not admissible"
    assert_allclose([dsg.loop.alpha_g_rad_s, dsg.loop.c_f_per_kg], [ag[0], cf[0]], rtol=1e-9)
    floor_warning = any("damping floor" in w for w in dsg.warnings)
    if best.n_floor:
        assert zeta >= FLOOR - 1e-6, f"floor not met: {zeta} (brute force met it at {best.design})"
        assert not floor_warning
        ratio = ts / best.ts
        ratio_log[case] = ratio
        assert ratio <= 1.10, f"settling {ts} vs brute-force best {best.ts} at (xi, w_n, ag, cf) = {best.design}"
    elif zeta < FLOOR - 1e-6:
        assert floor_warning
        assert zeta >= best.zeta_max - 1e-3, f"best damped: {zeta} < brute force {best.zeta_max}"


def test_fast_design_in_the_sliver_against_the_brute_force():
    """Where D/M >> g_v (Table I, D = 766 N s/m) the admissible set is a sliver in k.  Judged on eq.
    (28)'s F_hat the search stayed on the branch of alpha g = g_v/2 (0.35 s, 1952 x the brute force of
    F_hat, whose optimum overshot by thousands of percent sampled); judged on the force it is within
    10 % of the brute force of the force."""
    case = (0.025, 766.34, 6500.0, 1000.0)
    ts, _ = chosen(case, rfob.design(**env_kwargs(case)))
    assert ts <= 1.10 * brute_force(case).ts


def test_in_the_sliver_eq28_misjudges_the_force_and_the_force_is_what_the_drive_gets():
    """Where D/M >> g_v eq. (28)'s F_hat is not the force (the README's numbers): the design judged
    on the force (xi = 1, alpha g about 8.5 rad/s) settles in 0.2 ms in the sampled loop (Ts = 1e-4 s)
    with under 0.1 % overshoot, for K and D each 0.8-1.25 x, where eq. (28) calls it slower than 0.4 s: in F =
    (1 + s/g) F_hat the zero at -g cancels eq. (28)'s slow pole near -K/D.  The paper's design there (on
    the bound alpha g = g_v/2, where the search judging F_hat stayed) settles in about 0.35 s in every
    model."""
    from dataclasses import replace

    case = (0.025, 766.34, 6500.0, 1000.0)
    dsg = rfob.design(**env_kwargs(case))
    assert dsg.loop.alpha_g_rad_s < 20.0
    for fk, fd in itertools.product((0.8, 1.0, 1.25), repeat=2):
        perf = rfob.predict_performance(replace(dsg.loop, k_env_n_per_m=fk * case[2], d_env_n_s_per_m=fd * case[1]))
        assert perf.ideal.settling_time_s > 0.4, (fk, fd)
        assert perf.sampled.settling_time_s <= 3e-4 and perf.sampled.overshoot_percent < 0.1, (fk, fd)
    paper = rfob.predict_performance(rfob.design(**env_kwargs(case), objective="paper").loop)
    assert paper.ideal.settling_time_s > 0.3 and paper.sampled.settling_time_s > 0.3


def test_a_late_hump_between_the_scans_samples_is_verified():
    """The search's scan (steps of t_up/256) can step over a late excursion narrower than a step; at
    the design it chose on Table I with D = 78.546 N s/m (xi = 1, k = 0.168385) the force's hump
    peaks at 2.0005 % about 2.4 ms after the step: the scan reports 1.036 ms, python-control 2.50 ms,
    the scan 16 times finer 2.50 ms.  optimise checks its result that way and widens its margin:
    its design settles as it says (python-control, rtol 1e-3)."""
    case = (0.025, 78.546, 6500.0, 1000.0)
    dsg = rfob.design(**env_kwargs(case))
    inp = dsg.inputs
    c = ob.candidates(inp, [1.0], [0.1683854124486655])
    poles, z, w = ob.force_model(inp, c)
    band = ob.SETTLING_BAND * (1.0 - ob._BAND_MARGIN)  # the search's band
    sys_f = model_tf(*case[:3], float(c.alpha_g[0]), float(c.c_f[0]))
    truth = step_settling_control(sys_f, 0.01, n=200_001, bands=(band, ob.SETTLING_BAND))
    assert truth[1] > 2e-3                                                   # 2.50 ms at 2 %
    assert ob.settling_times(poles, z, band, w)[0] < 0.5 * truth[0]         # stepped over
    assert_allclose(ob.settling_times(poles, z, band, w, resolution=16)[0], truth[0], rtol=1e-3)
    opt = ob.optimise(inp, inp.objective)
    c = ob.candidates(inp, [opt.xi], [opt.second])
    got = step_settling_control(model_tf(*case[:3], float(c.alpha_g[0]), float(c.c_f[0])), 0.01, n=200_001)
    assert_allclose(opt.metric, got, rtol=1e-3)
    assert_allclose(chosen(case, dsg)[0], got, rtol=1e-3)


def test_a_result_its_fine_check_never_passes_is_returned_with_its_true_figure(monkeypatch):
    """optimise's check of its result, its loop: a fine scan that always finds the force later (a
    stand-in) makes it search 4 times (margins 1e-3, 4e-3, 1.6e-2, 6.4e-2) and return the design whose
    fine figure is best, with that figure; a margin of the sweep's size (>= 1e-2) is not checked."""
    inp = rfob.design().inputs
    calls = []
    real_search, real_settling = ob._search_steps, ob.settling_times

    def search(*a):
        calls.append(a[-1])
        return real_search(*a)

    def settling(poles, z, band=ob.SETTLING_BAND, w=None, resolution=1):
        out = real_settling(poles, z, band, w, resolution)
        return 2.0 * out if resolution > 1 else out

    monkeypatch.setattr(ob, "_search_steps", search)
    monkeypatch.setattr(ob, "settling_times", settling)
    got = ob.optimise(inp, inp.objective)
    assert_allclose(calls, [1e-3, 4e-3, 1.6e-2, 6.4e-2])
    c = ob.candidates(inp, [got.xi], [got.second])
    poles, z, w = ob.force_model(inp, c)
    assert_allclose(got.metric, settling(poles, z, ob.SETTLING_BAND, w, resolution=16)[0], rtol=1e-12)
    assert got.cost == got.metric and got.floor_met
    calls.clear()
    ob.optimise(inp, inp.objective, band_margin=0.02)
    assert calls == [0.02]


# (env, swept variable, fixed inputs, the band margin); the starts are the designs at neighbours
LOCAL_CASES = [
    ("stiff-damping", "k_env", {}, 0.02),
    ("stiff-damping", "d_env", {}, 0.02),
    ("stiff", "k_env", {}, 0.02),
    ("damping", "d_env", {}, 0.02),
    ("stiff-damping", "k_env", dict(mass=0.35, thrust=12.0, gv=2000.0, d_env=15.0), 0.02),
    ("stiff-damping", "k_env", dict(xi=0.8), 0.02),
    ("damping", "d_env", dict(gamma=0.6), 0.02),
    ("stiff-damping", "k_env", dict(eta=1.0), 0.02),  # eta given: the search over the roots of (A3)
    ("stiff-damping", "d_env", {}, ob._BAND_MARGIN),  # design()'s margin: each result checked
    ("stiff-damping", "k_env", dict(objective="settling-time", settling_time=0.01), ob._BAND_MARGIN),
]


@pytest.mark.parametrize("case", LOCAL_CASES, ids=lambda c: f"{c[0]}-{c[1]}-{c[2]}-{c[3]}")
def test_optimise_batch_is_optimise_one_by_one_to_the_bit(case):
    """optimise_batch (the sweep's anchors and refinement) returns exactly what optimise returns for
    each search at its own environment: the global search (the paper's design a seed) at 12
    environments over 4 decades; and local searches there, each started from the design of a
    neighbour (1.5x and 1/1.5x away), from one far off (the other end of the range) and from one
    outside the set (k = 1e6, gamma at its lower limit: nothing admissible seen, None); where the
    floor is out of reach, the damping climbed from the best damped the zoom saw."""
    from dataclasses import replace

    from rfob_cli.synthesis import rules as dsg
    from rfob_cli.synthesis.rules import make_inputs

    env, variable, fixed, margin = case
    values = np.geomspace(20.0, 2e5, 12) if variable == "k_env" else np.geomspace(0.05, 500.0, 12)
    base = make_inputs(env, **fixed)
    obj = base.objective
    at = [replace(base, **{variable: float(x)}) for x in values]
    seeds = [dsg.paper_seed(inp) for inp in at]
    own = ob.optimise_batch(base, obj, [None] * values.size, **{variable: values}, seeds=seeds, band_margin=margin)
    assert_same_optima(own, [ob.optimise(inp, obj, seeds=sd, band_margin=margin) for inp, sd in zip(at, seeds)])
    starts, xs = [], []
    for i in range(values.size):
        for j in (i - 1, i + 1, values.size - 1 - i):
            if 0 <= j < values.size and own[j] is not None:
                starts.append((own[j].xi, own[j].second))
                xs.append(float(values[i]))
        starts.append((0.5, 1e-9) if env == "damping" else (0.5, 1e6))
        xs.append(float(values[i]))
    got = ob.optimise_batch(base, obj, starts, **{variable: xs}, start_step=0.02, tol=1e-4, band_margin=margin)
    assert_same_optima(got, [ob.optimise(replace(base, **{variable: x}), obj, start, 0.02, 1e-4, (), margin)
                             for x, start in zip(xs, starts)])
    assert sum(r is not None and r.floor_met for r in got) >= 5  # not an empty case
    if variable == "d_env" and env == "stiff-damping":  # the damping climbed where the floor is out of reach
        assert any(r is not None and not r.floor_met for r in got)


def test_optimise_batch_retries_its_checks_as_optimise(monkeypatch):
    """optimise's check of its result in a batch: with a stand-in fine scan that always finds the force
    later (as test_a_result_its_fine_check_never_passes_is_returned_with_its_true_figure), every
    search is run again with wider margins, global and local searches mixed in one batch, each
    result the same to the bit as optimise one by one; and a stiff base given a damping per search
    (a field its shared evaluation must carry too) as one by one."""
    from dataclasses import replace

    from rfob_cli.synthesis import rules as dsg
    from rfob_cli.synthesis.rules import make_inputs

    real_settling = ob.settling_times

    def settling(poles, z, band=ob.SETTLING_BAND, w=None, resolution=1):
        out = real_settling(poles, z, band, w, resolution)
        return 2.0 * out if resolution > 1 else out

    monkeypatch.setattr(ob, "settling_times", settling)
    base = make_inputs("stiff-damping")
    ks = [300.0, 1000.0, 3000.0, 6500.0]
    at = [replace(base, k_env=k) for k in ks]
    seeds = [dsg.paper_seed(inp) for inp in at]
    own = [ob.optimise(inp, base.objective, seeds=sd) for inp, sd in zip(at, seeds)]
    starts = [None, (own[0].xi, own[0].second), None, (own[2].xi, own[2].second)]
    got = ob.optimise_batch(base, base.objective, starts, k_env=ks, seeds=seeds)
    assert_same_optima(got, [ob.optimise(inp, base.objective, st, seeds=sd) for inp, st, sd in zip(at, starts, seeds)])
    assert all(g is not None and g.floor_met for g in got)
    monkeypatch.setattr(ob, "settling_times", real_settling)
    stiff = make_inputs("stiff")
    got = ob.optimise_batch(stiff, stiff.objective, [None, None], d_env=[5.0, 50.0])
    assert_same_optima(got, [ob.optimise(replace(stiff, d_env=d), stiff.objective) for d in (5.0, 50.0)])


def assert_same_optima(got, want):
    """Every field of every Optimum to the bit (NaN equal to NaN), None where None."""
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert (g is None) == (w is None), (g, w)
        if g is not None:
            assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(dataclasses.astuple(g),
                                                                             dataclasses.astuple(w))), (g, w)


def test_optimise_batch_below_the_box_and_max_damping_as_optimise():
    """Two corners of optimise_batch's equality with optimise: a given xi below the search box (1e-3;
    the input allows 1e-6), where the final design is not one the zoom saw (it must not feed the
    best-damped record before the climb is decided: it returned a climbed design where optimise
    returns None); and the max-damping objective (optimise's own path)."""
    from dataclasses import replace

    from rfob_cli.synthesis.rules import make_inputs

    base = make_inputs("stiff-damping", xi=3e-4)
    starts, ds = [(1e-3, 1194.94), (1e-3, 50.0)], [16.1877, 16.1877]
    want = [ob.optimise(replace(base, d_env=d), base.objective, st, 0.02, 1e-4, (), 0.02) for d, st in zip(ds, starts)]
    assert ob.optimise_batch(base, base.objective, starts, d_env=ds, start_step=0.02, tol=1e-4,
                             band_margin=0.02) == want
    damp = ob.Objective("max-damping", ob.DEFAULT_MIN_DAMPING)
    base = make_inputs("stiff-damping")
    want = [ob.optimise(replace(base, d_env=d), damp, (0.5, 0.9), 0.02, 1e-4) for d in (2.0, 20.0)]
    assert ob.optimise_batch(base, damp, [(0.5, 0.9)] * 2, d_env=[2.0, 20.0], start_step=0.02, tol=1e-4) == want


def test_a_given_gamma_outside_the_set_is_no_design_not_an_inadmissible_optimum():
    """Regression: with gamma given below its bound 2D/(M g_v + 2D) (16), the local search clipped it
    into its box, zoomed there, and returned the design at the given gamma anyway: an Optimum with
    cost inf, no figure and floor_met True (the sweep then called 5,162 of 20,000 points of a D sweep
    with gamma = 0.6 'unresolved' where none is admissible).  Now None, as the global search gives."""
    from rfob_cli.synthesis.rules import make_inputs

    inp = make_inputs("damping", d_env=500.0, gamma=0.6)  # the bound: 0.976
    assert ob.optimise(inp, inp.objective) is None
    assert ob.optimise(inp, inp.objective, start=(0.8, 0.6), start_step=0.02, tol=1e-4) is None
    assert ob.optimise_batch(make_inputs("damping", gamma=0.6), inp.objective, [(0.8, 0.6)], d_env=[500.0],
                             start_step=0.02, tol=1e-4) == [None]
    ok = ob.optimise(make_inputs("damping", d_env=5.0, gamma=0.6), inp.objective, start=(0.8, 0.6))
    assert ok is not None and ok.second == 0.6 and math.isfinite(ok.cost) and ok.floor_met


@pytest.mark.parametrize("case", [(0.025, 5.0, 0.0, 2000.0), (0.025, 0.0, 1500.0, 1000.0),
                                  (0.025, 20.0, 1500.0, 2000.0), (3.0, 2.0, 100.0, 2000.0)],
                         ids=lambda c: "M{}-D{}-K{}-gv{}".format(*c))
def test_reported_settling_time_is_true(case):
    """The optimiser's figure (Optimum.metric) at its design against python-control (rtol 1e-3).

    Reproducer, damping M = 0.025, D = 5, g_v = 2000: the design has xi = 0.77970, gamma = 1;
    module 0.004681 s, python-control 0.006530 s: the overshoot peak at t = 6.52 ms is
    |y - 1| = 0.02000062 (outside the band by 6e-7).  Stiff M = 0.025, K = 1500, g_v = 1000:
    0.023285 s against 0.028580 s (peak 0.0200016).  Stiff-damping M = 0.025, K = 1500, D = 20,
    g_v = 2000: 0.003632 s against 0.006464 s (peak 0.020000056).  M = 3, K = 100, D = 2,
    g_v = 2000: 0.9594 s against 1.1849 s.
    """
    m, d, k, gv = case
    dsg = rfob.design(**env_kwargs(case))
    opt = ob.optimise(dsg.inputs, dsg.inputs.objective)
    # optimise's own design (design() also starts from the paper's design and can end elsewhere)
    c = ob.candidates(dsg.inputs, [opt.xi], [opt.second])
    sys = model_tf(m, d, k, float(c.alpha_g[0]), float(c.c_f[0]))
    ref = step_settling_control(sys, 4 * opt.metric + 1e-3)
    assert_allclose(opt.metric, ref, rtol=1e-3)  # optimise's figure is its check's, at the 2 % band


# ======================================================================
# 3. invariants of the chosen design

INVARIANT_CASES = [(0.35, 15.0, 800.0, 2000.0), (0.025, 2.0, 6500.0, 1000.0), (0.025, 0.0, 3e4, 1000.0),
                   (3.0, 0.0, 100.0, 2000.0), (0.025, 2.0, 0.0, 1000.0), (3.0, 20.0, 0.0, 2000.0)]


@pytest.mark.parametrize("case", INVARIANT_CASES, ids=lambda c: "M{}-D{}-K{}-gv{}".format(*c))
def test_invariants_of_the_chosen_design(case):
    """Full block diagram (ideal velocity) contains the reported eq. (28) poles (rtol 1e-6); the
    extra modes are the cancelled ones at -g; (5) and (16)/(23)/(35) from their definitions; the
    least damping with g_v is reported right and meets the floor, or the fallback is flagged."""
    m, d, k, gv = case
    dsg = rfob.design(**env_kwargs(case))
    lp = dsg.loop
    assert dsg.feasible and lp is not None
    full = force_loop(lp, ideal_velocity=True).poles()
    rest = list(full)
    for z in dsg.poles:
        j = int(np.argmin(np.abs(np.array(rest) - z)))
        assert abs(rest[j] - z) <= 1e-6 * abs(z), (z, full)
        rest.pop(j)
    assert_allclose(np.array(rest).real, -lp.g_dob_rad_s, rtol=1e-6)  # the hidden modes of NOTES
    assert_allclose(np.array(rest).imag, 0.0, atol=1e-6 * lp.g_dob_rad_s)
    # the reported poles are eq. (28)'s, by the polynomial here
    mine, _ = model(m, d, k, lp.alpha_g_rad_s, lp.c_f_per_kg)
    assert_allclose(np.sort_complex(mine[0]), np.sort_complex(np.array(dsg.poles)), rtol=1e-6)
    ag, xi, wn = lp.alpha_g_rad_s, dsg.xi, dsg.wn
    slack = 1 + 1e-9
    assert 0 < lp.alpha * lp.g_dob_rad_s <= gv / 2 * slack  # (5)
    assert 0 < xi <= 1
    if k == 0.0:
        assert 0.707 <= xi and d / m < 2 * xi * wn <= (gv / 2 + d / m) * slack  # (16), Sec. IV-A
        assert_allclose(ag, 2 * xi * wn - d / m, rtol=1e-9)  # (14)
    elif d == 0.0:
        assert dsg.p > 0 and 0 < 2 * xi * wn + dsg.p <= gv / 2 * slack  # (23)
    else:
        w0 = math.sqrt(k / m)
        assert dsg.eta > 0
        assert d / m < (2 + dsg.eta) * xi * dsg.k * w0 <= (gv / 2 + d / m) * slack  # (35)
        psi = d / math.sqrt(k * m) / (2 * xi)
        assert_allclose(dsg.eta, (1 - dsg.k**2) / (2 * xi**2 * (1 - psi * dsg.k) * dsg.k**2), rtol=1e-9)  # (36)
        k_ = dsg.k
        assert (k_ < 1 and k_ < 1 / psi) or (k_ > 1 and k_ > 1 / psi)  # (34)
    zeta = least_damping(vf_poles(m, d, k, gv, ag, lp.c_f_per_kg))[0]
    assert_allclose(dsg.least_damping_with_velocity_filter, zeta, rtol=1e-9)
    if zeta < FLOOR - 1e-6:
        assert any("damping floor" in w for w in dsg.warnings)
        assert all("best-damped" in c.rule for c in dsg.choices if c.parameter in ("xi", "k", "gamma"))
    else:
        assert not any("damping floor" in w for w in dsg.warnings)


# ======================================================================
# 4. reference cases


def test_foam_case():
    """The issue's foam case: eq. (28) settles within 10 % of the brute-force best and in at most
    0.045 s (python-control); the simulated sampled loop (g_v, Ts = 0.1 ms) settles close to it
    (see below)."""
    case = (0.35, 15.0, 800.0, 2000.0)
    dsg = rfob.design(env="stiff-damping", mass=0.35, thrust=12, gv=2000, k_env=800, d_env=15)
    ts = step_settling_control(model_tf(0.35, 15.0, 800.0, dsg.loop.alpha_g_rad_s, dsg.loop.c_f_per_kg), 0.2)
    best = brute_force(case)
    assert ts <= 1.10 * best.ts
    assert ts <= 0.045
    assert dsg.least_damping_with_velocity_filter >= FLOOR - 1e-6
    sim = rfob.simulate(dsg.loop, settings=rfob.SimulationSettings(duration_s=0.3))
    assert not sim.diverged
    f, t = np.asarray(sim.force_load_n), np.asarray(sim.time_s)
    assert_allclose(f[-1], 1.0, atol=1e-3)
    outside = np.flatnonzero(np.abs(f - 1.0) > BAND)
    ts_sim = t[outside[-1] + 1] - sim.contact_time_s
    # the continuous loop with g_v (force_loop, output F_load = D v + K x) settles as the simulation
    ss = force_loop(dsg.loop)
    c = np.zeros((1, ss.A.shape[0]))
    c[0, ss.states.index("x")], c[0, ss.states.index("v")] = 800.0, 15.0
    ts_gv = step_settling_control(control.ss(ss.A, ss.B, c, 0.0), 0.3)
    print(f"\nfoam: eq. (28) {ts:.4f} s, brute force {best.ts:.4f} s, loop with g_v {ts_gv:.4f} s, "
          f"simulation {ts_sim:.4f} s")
    assert_allclose(ts_sim, ts_gv, rtol=0.05)


def test_foam_simulation_follows_the_loop_with_gv_not_eq28():
    """A finding, kept as a fact: the objective minimises eq. (28)'s settling time (as issue 9 asks);
    the drive runs the loop with g_v, which on the foam case settles in about 0.063 s (simulation and
    the continuous loop with g_v agree; overshoot about 50 %), 76 % later than eq. (28)'s 0.0359 s.
    ``rfob design`` prints all three predictions side by side (analysis.performance)."""
    dsg = rfob.design(env="stiff-damping", mass=0.35, thrust=12, gv=2000, k_env=800, d_env=15)
    pred = rfob.predict_performance(dsg.loop)
    sim = rfob.simulate(dsg.loop, settings=rfob.SimulationSettings(duration_s=0.3))
    f, t = np.asarray(sim.force_load_n), np.asarray(sim.time_s)
    ts_sim = t[np.flatnonzero(np.abs(f - 1.0) > BAND)[-1] + 1] - sim.contact_time_s
    assert_allclose(ts_sim, pred.sampled.settling_time_s, rtol=0.05)
    assert ts_sim > 1.5 * pred.ideal.settling_time_s


def _printed(value, text):
    """value equals the printed number to its last digit (half a unit, plus rounding slack)."""
    unit = 10.0 ** -(len(text.split(".")[1]) if "." in text else 0)
    assert abs(value - float(text)) <= 0.5 * unit * (1 + 1e-9), (value, text)


def test_paper_objective_reproduces_notes():
    """objective='paper' gives the NOTES numbers to their printed digits.  NOTES prints k = 0.98733
    for the stiff-and-damping case; the root of (A3) nearest 1 is 0.9873426 (checked here with
    numpy), i.e. 0.98734: NOTES's last digit is off by one, k is checked against the root."""
    d = rfob.design(xi=0.4, eta=0.1, objective="paper")
    _printed(d.loop.alpha_g_rad_s, "342.90")
    _printed(d.loop.c_f_per_kg, "2.2901")
    _printed(d.wn, "503.45")
    _printed(d.p, "20.138")
    psi = 2 / math.sqrt(6500 * 0.025) / (2 * 0.4)
    roots = np.roots([2 * 0.1 * 0.4**2 * psi, -(1 + 2 * 0.1 * 0.4**2), 0, 1])
    k_root = roots.real[np.argmin(np.abs(roots - 1))]
    assert_allclose(d.k, k_root, rtol=1e-12)
    assert abs(d.k - 0.98733) <= 1.5e-5  # NOTES, one unit in its last digit
    poles = sorted(d.poles, key=lambda z: z.imag)
    _printed(poles[1].real, "-20.14")
    _printed(poles[2].real, "-201.38")
    _printed(poles[2].imag, "461.42")
    s = rfob.design(env="stiff", k_env=6500, eta=0.1, objective="paper")
    assert s.xi == 0.477  # largest admissible 0.4775, rounded down to 3 significant figures
    for value, text in ((s.k, "0.9780"), (s.wn, "498.68"), (s.p, "23.787"), (s.loop.alpha_g_rad_s, "499.53"),
                        (s.loop.c_f_per_kg, "1.8219")):
        _printed(value, text)
    dm = rfob.design(env="damping", d_env=2, objective="paper")
    assert dm.xi == 0.707 and dm.gamma == 1.0
    _printed(dm.loop.alpha_g_rad_s, "500")
    _printed(dm.wn, "410.18")
    _printed(dm.loop.c_f_per_kg, "168.25")
    pr = sorted(dm.poles, key=lambda z: z.imag)[1]
    _printed(pr.real, "-290.0")
    _printed(pr.imag, "290.09")


# ======================================================================
# 5. fixed parameters


def _best_of(case, ag, cf, floor=FLOOR):
    m, d, k, gv = case
    z = least_damping(vf_poles(m, d, k, gv, ag, cf))
    sel = np.flatnonzero(z >= floor)
    assert sel.size
    poles, num = model(m, d, k, ag[sel], cf[sel])
    return float(settling(poles, num).min())


def test_fixed_xi():
    """xi held exactly; the k chosen is within 10 % of a 1-D brute force over w_n (600 points)."""
    case = (0.35, 15.0, 800.0, 2000.0)
    dsg = rfob.design(env="stiff-damping", mass=0.35, thrust=12, gv=2000, k_env=800, d_env=15, xi=0.5)
    assert dsg.xi == 0.5
    lo, hi = _wn_box(case, 0.5)
    wn = np.geomspace(lo, hi, 600)
    ag, cf, ok = stiff_designs(0.35, 15.0, 800.0, 2000.0, np.full(wn.size, 0.5), wn)
    best = _best_of(case, ag[ok], cf[ok])
    ts, _ = chosen(case, dsg)
    assert ts <= 1.10 * best, (ts, best)


def test_fixed_eta():
    """eta held; xi free: within 10 % of a 1-D brute force over xi, each xi with every root k of (A3)."""
    m, d, k, gv = case = (0.35, 15.0, 800.0, 2000.0)
    dsg = rfob.design(env="stiff-damping", mass=m, thrust=12, gv=gv, k_env=k, d_env=d, eta=0.3)
    assert_allclose(dsg.eta, 0.3, rtol=1e-12)
    w0, delta = math.sqrt(k / m), d / math.sqrt(k * m)
    xs, ks = [], []
    for xi in np.linspace(0.01, 1.0, 600):
        r = np.roots([2 * 0.3 * xi**2 * delta / (2 * xi), -(1 + 2 * 0.3 * xi**2), 0, 1])  # (A3)
        r = r.real[(np.abs(r.imag) < 1e-12) & (r.real > 0)]
        xs += [xi] * r.size
        ks += list(r)
    xs, ks = np.array(xs), np.array(ks)
    ag, cf, ok = stiff_designs(m, d, k, gv, xs, ks * w0)
    best = _best_of(case, ag[ok], cf[ok])
    ts, _ = chosen(case, dsg)
    assert ts <= 1.10 * best, (ts, best)


def test_fixed_gamma():
    """Damping, gamma held exactly; xi within 10 % of a 1-D brute force."""
    m, d, k, gv = case = (0.025, 2.0, 0.0, 1000.0)
    dsg = rfob.design(env="damping", mass=m, thrust=0.5, gv=gv, d_env=d, gamma=0.8)
    assert dsg.gamma == 0.8
    xi = np.linspace(0.707, XI_TOP, 600)
    ag, cf, ok = damping_designs(m, d, gv, xi, 0.8 / (2 * xi) * (gv / 2 + d / m))
    best = _best_of(case, ag[ok], cf[ok])
    ts, _ = chosen(case, dsg)
    assert ts <= 1.10 * best, (ts, best)


# ======================================================================
# 6. targets




def test_settling_time_target():
    """A target settling time taken from an admissible, floor-meeting design (so it is
    achievable): the chosen design settles within 1 % of it (python-control), floor met."""
    case = (0.35, 15.0, 800.0, 2000.0)
    fast = rfob.design(env="stiff-damping", mass=0.35, thrust=12, gv=2000, k_env=800, d_env=15)
    for factor in (1.5, 3.0):
        target = factor * chosen(case, fast)[0]
        dsg = rfob.design(env="stiff-damping", mass=0.35, thrust=12, gv=2000, k_env=800, d_env=15,
                          settling_time=target)
        ts = step_settling_control(model_tf(0.35, 15.0, 800.0, dsg.loop.alpha_g_rad_s, dsg.loop.c_f_per_kg),
                                   4 * target)
        assert_allclose(ts, target, rtol=0.01)
        assert dsg.least_damping_with_velocity_filter >= FLOOR - 1e-6


def test_bandwidth_target():
    """A target bandwidth from floor-meeting grid designs (achievable): within 1 % (python-control's
    frequency response, exact crossing)."""
    from scipy.optimize import brentq

    m, d, k, gv = case = (0.35, 15.0, 800.0, 2000.0)
    xi, wn = coarse_grid(case, 12, 12, (0.3, XI_TOP))
    ag, cf, ok = stiff_designs(m, d, k, gv, xi, wn)
    z = least_damping(vf_poles(m, d, k, gv, ag[ok], cf[ok]))
    i = np.flatnonzero(ok)[z >= FLOOR + 0.05]
    for j in i[[0, len(i) // 2]]:
        sys = model_tf(m, d, k, ag[j], cf[j])

        def bw(s):
            w = np.geomspace(1e-2, 1e5, 20001)
            n = int(np.argmax(np.abs(s(1j * w)) < 2**-0.5))
            return brentq(lambda x: abs(s(1j * x)) - 2**-0.5, w[n - 1], w[n])

        target = bw(sys)
        dsg = rfob.design(env="stiff-damping", mass=m, thrust=12, gv=gv, k_env=k, d_env=d, bandwidth=target)
        got = bw(model_tf(m, d, k, dsg.loop.alpha_g_rad_s, dsg.loop.c_f_per_kg))
        assert_allclose(got, target, rtol=0.01)
        assert dsg.least_damping_with_velocity_filter >= FLOOR - 1e-6


# ======================================================================
# 7. validation


@pytest.mark.parametrize("kwargs, match", [
    (dict(objective="fastest"), "objective: must be one of"),
    (dict(min_damping=0.0), "min_damping: must be in \\(0, 1\\)"),
    (dict(min_damping=1.0), "min_damping: must be in \\(0, 1\\)"),
    (dict(min_damping=float("nan")), "min_damping: must be in \\(0, 1\\)"),
    (dict(min_damping=-1.0), "min_damping: must be in \\(0, 1\\)"),
    (dict(settling_time=0.1, bandwidth=100.0), "not both"),
    (dict(settling_time=0.0), "settling_time"),
    (dict(settling_time=-1.0), "settling_time"),
    (dict(settling_time=float("inf")), "settling_time"),
    (dict(bandwidth=0.0), "bandwidth"),
    (dict(bandwidth=float("inf")), "bandwidth"),
    (dict(objective="paper", min_damping=0.5), "min_damping: applies to"),
    (dict(objective="paper", settling_time=0.1), "settling_time: is a target"),
    (dict(objective="settling-time"), "needs its target"),
    (dict(objective="bandwidth", settling_time=0.1), "settling_time: is a target"),
])
def test_validation_errors(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        rfob.design(**kwargs)


# ======================================================================
# 8. sweep continuity


def test_sweep_continuity():
    """sweep('stiff-damping', env_range(10, 1e6, MAX_ANCHORS)) with objective fast (Table I plant, D = 2).

    What holds today: every point is an anchor and feasible; every design is admissible by the
    paper's formulas here; the reported least damping is the reference's; the settling time it
    reports is never below the global design's at that K by more than the evaluator's error
    (continuation is no worse than design()).  The jumps of the design parameters between
    neighbouring anchors (|log ratio| > 0.25; a 1.45x step in K) and of the settling time are
    printed (-s): the sweep does not report them yet.
    """
    from rfob_cli.synthesis.sweep import MAX_ANCHORS

    n = MAX_ANCHORS  # every point an anchor
    r = rfob.sweep("stiff-damping", rfob.env_range(10, 1e6, n))
    m, d, gv = 0.025, 2.0, 1000.0
    assert r.anchor.all() and r.feasible.all()
    jumps = []
    for i, k in enumerate(r.k_env):
        ag_i, cf_i, ok_i = stiff_designs(m, d, float(k), gv, np.array([r.xi[i]]), np.array([r.wn[i]]))
        assert ok_i[0], f"sweep design at K = {k:g} not admissible"
        assert_allclose([r.alpha_g[i], r.c_f[i]], [ag_i[0], cf_i[0]], rtol=1e-9)
        z = least_damping(vf_poles(m, d, float(k), gv, ag_i, cf_i))[0]
        assert_allclose(r.least_damping_with_velocity_filter[i], z, rtol=1e-6, atol=1e-9)
    lg = np.log(np.stack([r.xi, r.k, r.alpha_g, r.c_f], axis=1))
    step = np.abs(np.diff(lg, axis=0))
    ts = r.settling_time_s
    for i in np.flatnonzero((step > 0.25).any(axis=1) | (np.abs(np.diff(np.log(ts))) > 0.25)):
        names = [n for n, s in zip(("xi", "k", "alpha_g", "c_f"), step[i]) if s > 0.25]
        jumps.append(f"K {r.k_env[i]:.4g} -> {r.k_env[i + 1]:.4g}: settling {ts[i]:.4g} -> {ts[i + 1]:.4g} s, "
                     f"damping {r.least_damping_with_velocity_filter[i]:.3f} -> "
                     f"{r.least_damping_with_velocity_filter[i + 1]:.3f}, "
                     f"jumped: {', '.join(names) or 'no design parameter'}")
    print("\nsweep jumps:\n  " + "\n  ".join(jumps))
    # continuation against the global search, at a few K (independent settling times)
    for i in np.unique(np.round(np.linspace(0, n - 1, 5)).astype(int)).tolist():
        dsg = rfob.design(env="stiff-damping", k_env=float(r.k_env[i]))
        case = (m, d, float(r.k_env[i]), gv)
        mine = settling(*model(m, d, case[2], r.alpha_g[i], r.c_f[i]))[0]
        glob = chosen(case, dsg)[0]
        z_sweep, z_glob = r.least_damping_with_velocity_filter[i], dsg.least_damping_with_velocity_filter
        if z_glob >= FLOOR - 1e-6:
            assert z_sweep >= FLOOR - 1e-6
            assert mine <= 1.10 * glob, (r.k_env[i], mine, glob)
        else:
            assert z_sweep >= z_glob - 1e-3


def test_design_finds_the_end_of_a_fast_branch():
    # 0.35 kg, D = 15 N s/m, g_v = 2000 rad/s: design() settles in 6.2 ms at K = 94.5 N/m; at 94.9071 N/m
    # the brute force finds 10.63 ms, and so did design() before its seeds on the bound (35) took the
    # branch psi k > 1 (objective._bound_seeds); continued from K = 94.5 N/m (a local search, first step
    # 0.002, as the sweep's strips), an admissible design settles in 6.31 ms there at a least damping of
    # 0.466 (both by this file's references), and design() now settles within 2 % of it
    near = rfob.design(**env_kwargs((0.35, 15.0, 94.5, 2000.0)))
    case = (0.35, 15.0, 94.9071, 2000.0)
    dsg = rfob.design(**env_kwargs(case))
    inp = dsg.inputs
    found = ob.optimise(inp, inp.objective, start=(near.xi, near.k), start_step=0.002, tol=1e-4)
    c = ob.candidates(inp, [found.xi], [found.second])
    assert c.ok[0] and found.floor_met
    m, d, k, gv = case
    poles, num = model(m, d, k, float(c.alpha_g[0]), float(c.c_f[0]))
    ts_cont = float(settling(poles, num)[0])
    z_cont = float(least_damping(vf_poles(m, d, k, gv, float(c.alpha_g[0]), float(c.c_f[0])))[0])
    assert z_cont >= FLOOR and ts_cont < 0.0065, (ts_cont, z_cont)  # the continued design: admissible, fast
    ts, _ = chosen(case, dsg)
    assert ts <= 1.02 * ts_cont, (ts, ts_cont)
