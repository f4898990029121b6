"""rfob_cli.numerics.margins against python-control's ``stability_margins``.

python-control (test-only dependency) computes the margins from polynomial
roots, an independent method; the comparison is to rtol 1e-6.  Where its
default ('best') falls back to a spline-interpolated frequency response, or
its polynomial roots fail (high order, small Ts), the case names the method
that is accurate, and every case is also checked without python-control
(crossover conditions, the delay margin, the modulus minimum on a dense grid).
"""

import math
import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose

ct = pytest.importorskip("control")

from rfob_cli.numerics.margins import Margins, frequency_response, stability_margins  # noqa: E402

s = ct.tf("s")
RTOL = 1e-6  # vs python-control: its root-polishing and (discrete) optimizer tolerance
KEYS = ("gm", "pm", "sm", "wpc", "wgc", "wms")


def _third_order(k):
    return k / ((s + 1) * (s + 2) * (s + 5))


def _lightly(zeta, k):
    return k * 100 / (s**2 + 2 * zeta * 10 * s + 100) / (0.05 * s + 1) * 3 / (s + 1)


def _zdelay(sysd, d):
    return sysd * ct.tf([1], [1] + [0] * d, sysd.dt)  # z^-d: d delay states


def _integrator_lag():
    return 3 / (s * (0.2 * s + 1))


def _cond_stable():
    return 50 * (s + 1) ** 2 / (s**3 * (0.1 * s + 1) * (0.01 * s + 1))


def _three_crossovers():
    return 3 / (s + 1) * 100 / (s**2 + 0.4 * s + 100)


# (id, loop, python-control method that is accurate for it, or {key: method} with 'best' for the others)
CASES = [(f"k={k}/(s+1)(s+2)(s+5)", _third_order(k), "best") for k in (0.5, 2, 8, 30, 100)]
CASES += [
    ("lightly damped z=0.02", _lightly(0.02, 0.5), "best"),
    ("lightly damped z=0.3", _lightly(0.3, 1.0), "best"),
    ("double integrator with lead", 10 * (s + 1) / (s**2 * (0.05 * s + 1)), "best"),
    ("conditionally stable", _cond_stable(), "best"),
    ("conditionally stable 2", 2e3 * (s + 2) ** 2 * (s + 5) / (s**3 * (s + 50) ** 2), "best"),
    ("integrator with lag", _integrator_lag(), "best"),
    ("three gain crossovers", _three_crossovers(), "best"),
    ("non-minimum phase", 2 * (1 - 0.5 * s) / ((s + 1) * (0.2 * s + 1)), "best"),
    ("PI times plant", 4 * (s + 0.5) / s / ((s + 1) * (0.1 * s + 1)), "best"),
    ("lead-lag, type 1", 20 * (s + 1) / (s + 10) * (s + 0.1) / (s + 0.01) / (s * (s + 2)), "best"),
]
for ts in (0.01, 0.05):
    for name, loop in (("k=8/(s+1)(s+2)(s+5)", _third_order(8)), ("integrator with lag", _integrator_lag())):
        for d in (0, 1, 5):
            CASES.append((f"Ts={ts} {name} z^-{d}", _zdelay(ct.c2d(loop, ts), d), "best"))
    # at Ts = 0.01 'frd' is off by 2e-6 in gm and 'poly' fails in pm: take each where it is accurate
    CASES.append((f"Ts={ts} lightly damped z^-5", _zdelay(ct.c2d(2 * 100 / (s**2 + s + 100) * 3 / (s + 1), ts), 5),
                  {"gm": "poly", "wpc": "poly"} if ts == 0.01 else "best"))
CASES += [
    # Ts = 0.001: discretised as a state space (the realisation of the discrete
    # polynomials is ill-conditioned, ~1e-7 in L); python-control's 'poly' roots fail here
    ("Ts=0.001 conditionally stable", ct.c2d(ct.ss(_cond_stable()), 0.001), "best"),
    ("Ts=0.001 conditionally stable tustin", ct.c2d(ct.ss(_cond_stable()), 0.001, "tustin"), "best"),
    ("Ts=0.02 conditionally stable", ct.c2d(_cond_stable(), 0.02), "best"),
    ("Ts=0.02 conditionally stable tustin", ct.c2d(_cond_stable(), 0.02, "tustin"), "best"),
    ("Ts=0.02 three crossovers tustin", ct.c2d(_three_crossovers(), 0.02, "tustin"), "poly"),  # 'frd' off by 1e-2
]

# The modulus minimum lies at an end of the frequency axis (w = 0, w -> inf or
# Nyquist); python-control then reports an interior local minimum or inf.
END_CASES = [
    ("unstable open loop", 10 * (s + 2) / ((s - 1) * (s + 5)), "best", math.inf),
    ("biproper", 0.5 * (s + 10) / (s + 1), "best", math.inf),
    ("negative DC gain", -0.5 / ((s + 1) * (0.1 * s + 1)), "best", 0.0),
    ("resonance, closed loop unstable", _lightly(0.05, 2.0), "best", math.inf),
    ("gain 1e20, double integrator", 1e20 / s**2 * (s / 1e9 + 1), "best", math.inf),
    ("zero at the origin, gain 1e6", 1e6 * s / (s + 1), "best", 0.0),
    ("Ts=0.05 lightly damped", ct.c2d(2 * 100 / (s**2 + s + 100) * 3 / (s + 1), 0.05), "best", "nyquist"),
    ("Ts=0.02 three crossovers", ct.c2d(_three_crossovers(), 0.02), "poly", "nyquist"),
]


def _ss(sys):
    ss = ct.ss(sys)
    return ss.A, ss.B, ss.C, ss.D, (None if ct.isctime(sys) else sys.dt)


def _mine(sys):
    m = stability_margins(*_ss(sys))
    return m, dict(zip(KEYS, (m.gain_margin, m.phase_margin_deg, m.modulus_margin, m.phase_crossover_rad_s,
                              m.gain_crossover_rad_s, m.modulus_frequency_rad_s)))


def _reference(sys, method):
    if isinstance(method, dict):
        ref = _reference(sys, "best")
        return {k: (_reference(sys, method[k])[k] if k in method else v) for k, v in ref.items()}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the 'best' -> 'frd' fallback notice
        warnings.simplefilter("ignore", RuntimeWarning)  # its own evaluation on a pole at z = 1
        return dict(zip(KEYS, (float(v) for v in ct.stability_margins(sys, method=method))))


def _assert_same(mine, ref, key):
    a, b = mine[key], ref[key]
    if math.isnan(b) or math.isinf(b):
        assert a == b or (math.isnan(a) and math.isnan(b)), f"{key}: {a} vs python-control {b}"
    else:
        assert_allclose(a, b, rtol=RTOL, err_msg=key)


def _L(ss, w):
    # python-control's own evaluation of the state space ss (independent of
    # frequency_response; better conditioned than the polynomials at small Ts)
    x = 1j * np.asarray(w) if ct.isctime(ss) else np.exp(1j * np.asarray(w) * ss.dt)
    return np.atleast_1d(np.asarray(ss(x), dtype=complex))


@pytest.mark.parametrize("name,sys,method", CASES, ids=[c[0] for c in CASES])
def test_matches_python_control(name, sys, method):
    _, mine = _mine(sys)
    ref = _reference(sys, method)
    for key in KEYS:
        _assert_same(mine, ref, key)


def test_enough_varied_cases():
    assert len(CASES) + len(END_CASES) >= 20
    assert sum(ct.isdtime(c[1], strict=True) for c in CASES) >= 10


@pytest.mark.parametrize("name,sys,method,wms", END_CASES, ids=[c[0] for c in END_CASES])
def test_modulus_margin_at_an_end_of_the_axis(name, sys, method, wms):
    m, mine = _mine(sys)
    ref = _reference(sys, method)
    for key in ("gm", "pm", "wpc", "wgc"):
        _assert_same(mine, ref, key)
    ss = ct.ss(sys)
    w_end = math.pi / ss.dt if wms == "nyquist" else wms
    # the modal evaluation of L (relative error ~ cond(V) eps) may put the minimum an ulp inside the end
    assert m.modulus_frequency_rad_s == w_end or math.isclose(m.modulus_frequency_rad_s, w_end, rel_tol=1e-12)
    end = abs(1 + ss.D[0, 0]) if w_end == math.inf else abs(1 + _L(ss, [w_end])[0])
    assert_allclose(m.modulus_margin, end, rtol=1e-10)
    assert m.modulus_margin <= ref["sm"]


def _dense(sys):
    if ct.isctime(sys):
        return np.geomspace(1e-8, 1e12, 400_001)
    # below 1e-6 Nyquist, z - 1 ~ 1e-6 and the Ts = 0.001 realisation is noise
    return np.geomspace(1e-6 * math.pi / sys.dt, math.pi / sys.dt, 200_001)


@pytest.mark.parametrize("name,sys", [c[:2] for c in CASES + END_CASES], ids=[c[0] for c in CASES + END_CASES])
def test_crossovers_delay_margin_and_modulus_minimum(name, sys):
    from scipy.optimize import brentq

    m, _ = _mine(sys)
    ss = ct.ss(sys)
    if not math.isnan(m.phase_crossover_rad_s):  # a real crossing of the negative real axis
        L = _L(ss, [m.phase_crossover_rad_s])[0]
        assert abs(L.imag) <= 1e-9 * abs(L) and L.real < 0
        assert_allclose(m.gain_margin, 1 / abs(L), rtol=1e-10)
    # gain crossovers: bracketed on a dense grid (frequency_response, which is
    # checked against python-control below), refined on python-control's response
    w = _dense(sys)
    Lw = frequency_response(*_ss(sys)[:4], w, _ss(sys)[4])
    f = np.log(np.abs(Lw))
    idx = np.flatnonzero(np.sign(f[:-1]) != np.sign(f[1:]))
    wc = np.array([brentq(lambda x: np.log(abs(_L(ss, [x])[0])), w[i], w[i + 1], xtol=1e-300, rtol=1e-15)
                   for i in idx])
    if wc.size == 0:
        assert m.phase_margin_deg == math.inf and m.delay_margin_s == math.inf
        assert math.isnan(m.gain_crossover_rad_s)
    else:
        Lc = _L(ss, wc)
        tau = np.mod(np.pi + np.angle(Lc), 2 * np.pi) / wc
        k = np.argmin(tau)
        assert_allclose(m.delay_margin_s, tau[k], rtol=1e-9)
        # the delay margin as a pure delay puts 1 + L e^{-jw tau} through zero at w_c
        assert abs(1 + Lc[k] * np.exp(-1j * wc[k] * m.delay_margin_s)) < 1e-8
        assert np.all(tau >= m.delay_margin_s * (1 - 1e-12))
        assert m.gain_crossover_rad_s in wc or np.min(np.abs(wc / m.gain_crossover_rad_s - 1)) < 1e-12
    if ct.isdtime(sys, strict=True):
        assert_allclose(m.delay_margin_samples, m.delay_margin_s / sys.dt, rtol=1e-15)
    else:
        assert math.isnan(m.delay_margin_samples)
    # no point of the dense grid comes closer to -1 than the modulus margin
    assert np.min(np.abs(1 + Lw)) >= m.modulus_margin * (1 - 1e-12)


def test_published_discrete_example():
    # python-control docs: c2d(tf(2, [1, 3, 2, 0]), 0.05) (zoh)
    sysd = ct.c2d(ct.tf([2], [1, 3, 2, 0]), 0.05)
    ss = ct.ss(sysd)
    m = stability_margins(ss.A, ss.B, ss.C, ss.D, sample_time_s=sysd.dt)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        ref = ct.stability_margins(sysd, returnall=False)
    mine = (m.gain_margin, m.phase_margin_deg, m.modulus_margin, m.phase_crossover_rad_s,
            m.gain_crossover_rad_s, m.modulus_frequency_rad_s)
    assert_allclose(mine, np.asarray(ref, dtype=float), rtol=RTOL)
    # the published rounded values, to their printed precision
    assert_allclose(m.gain_margin, 2.79, atol=0.01)
    assert_allclose(m.phase_crossover_rad_s, 1.36, atol=0.01)
    assert_allclose(m.phase_margin_deg, 31.5, atol=0.1)
    assert_allclose(m.gain_crossover_rad_s, 0.749, atol=0.01)
    assert_allclose(m.gain_margin_db, 20 * math.log10(m.gain_margin), rtol=1e-15)
    assert m.sample_time_s == 0.05
    assert_allclose(m.delay_margin_samples, m.delay_margin_s / 0.05, rtol=1e-15)


def test_continuous_reference_loop():
    sys = ct.tf([2], [1, 3, 2, 0])
    _, mine = _mine(sys)
    ref = _reference(sys, "best")
    for key in KEYS:
        assert_allclose(mine[key], ref[key], rtol=RTOL, err_msg=key)
    assert_allclose(mine["gm"], 3.0, rtol=1e-12)  # L(j sqrt 2) = -1/3
    assert_allclose(mine["wpc"], math.sqrt(2), rtol=1e-12)


def test_small_loop_gain_has_no_gain_crossover():
    m, _ = _mine(_third_order(0.2))  # |L| <= 0.02 everywhere
    assert m.phase_margin_deg == math.inf and math.isnan(m.gain_crossover_rad_s)
    assert m.delay_margin_s == math.inf
    # phase crossover of 1/((s+1)(s+2)(s+5)): w^2 = 17, |den| = 8 * 17 - 10 = 126
    assert_allclose(m.phase_crossover_rad_s, math.sqrt(17), rtol=1e-12)
    assert_allclose(m.gain_margin, 126 / 0.2, rtol=1e-12)


def test_no_phase_crossover_has_infinite_gain_margin():
    m, _ = _mine(5 / (s + 1))
    assert m.gain_margin == math.inf and m.gain_margin_db == math.inf
    assert math.isnan(m.phase_crossover_rad_s)
    assert_allclose(m.gain_crossover_rad_s, math.sqrt(24), rtol=1e-12)
    assert_allclose(m.phase_margin_deg, 180 - math.degrees(math.atan(math.sqrt(24))), rtol=1e-12)


@pytest.mark.parametrize("ts", [None, 0.1])
def test_integrator(ts):
    loop = 2 / s if ts is None else ct.tf([2 * ts], [1, -1], ts)  # forward-Euler integrator
    m, mine = _mine(loop)
    ref = _reference(loop, "best")
    for key in ("gm", "pm", "wpc", "wgc") if ts is None else ("pm", "wgc"):  # python-control drops z = -1
        _assert_same(mine, ref, key)
    if ts is None:
        assert_allclose((m.gain_crossover_rad_s, m.phase_margin_deg), (2.0, 90.0), rtol=1e-12)
        assert_allclose(m.delay_margin_s, math.pi / 4, rtol=1e-12)
        assert (m.modulus_margin, m.modulus_frequency_rad_s) == (1.0, math.inf)
    else:
        # 0.2/(z - 1): the closed-loop pole 0.8 reaches -1 at 10 times the gain
        assert_allclose((m.gain_margin, m.phase_crossover_rad_s), (10.0, math.pi / ts), rtol=1e-12)


def test_phase_crossover_at_the_nyquist_frequency():
    # L = 0.5/(z - 0.5): real and negative at z = -1; the closed-loop pole
    # 0.5 - k reaches -1 at k = 1.5, three times the loop gain
    ts = 0.1
    m = stability_margins([[0.5]], [[1.0]], [[0.5]], [[0.0]], ts)
    assert_allclose((m.gain_margin, m.phase_crossover_rad_s), (3.0, math.pi / ts), rtol=1e-13)
    assert m.phase_margin_deg == math.inf  # |L| <= 1 everywhere, = 1 only at z = 1
    assert_allclose((m.modulus_margin, m.modulus_frequency_rad_s), (2 / 3, math.pi / ts), rtol=1e-13)


def test_frequency_response_matches_python_control():
    for sys in (_cond_stable(), ct.c2d(_three_crossovers(), 0.02), _zdelay(ct.c2d(_third_order(8), 0.01), 5)):
        A, B, C, D, ts = _ss(sys)
        w = np.geomspace(1e-3, 100, 257)
        assert_allclose(frequency_response(A, B, C, D, w, ts), _L(sys, w), rtol=1e-9)


def test_frequency_response_on_a_pole_is_inf_there_only():
    L = frequency_response([[0.0]], [[1.0]], [[1.0]], [[0.0]], [0.0, 2.0])
    assert np.isinf(L[0]) and L[1] == -0.5j


def test_as_dict_and_validation():
    m, _ = _mine(_third_order(8))
    d = m.as_dict()
    assert set(d) == set(Margins.__dataclass_fields__) and d["sample_time_s"] is None
    assert all(isinstance(v, float) for k, v in d.items() if k != "sample_time_s")
    with pytest.raises(ValueError, match="SISO"):
        stability_margins(np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2)))


def test_modal_evaluation_equals_the_solve_and_falls_back_for_repeated_poles():
    # the fast modal form of L is used when the eigenvectors are well conditioned; a Jordan block
    # (4/(s+1)^3 as a Jordan chain is defective) takes the n x n solve
    from rfob_cli.numerics.margins import _evaluator, _response, _siso

    rng = np.random.default_rng(1)
    A = np.diag([-1.0, -3.0, -10.0]) + 0.1 * rng.standard_normal((3, 3))
    A, B, C, D = _siso(A, [[1.0], [0.5], [0.2]], [[4.0, 1.0, -2.0]], [[0.1]])
    w = np.geomspace(1e-2, 1e3, 50)
    fast, dfast = _evaluator(A, B, C, D, None)(w, derivative=True)
    slow, dslow = _response(A, B, C, D, w, None, derivative=True)
    assert_allclose(fast, slow, rtol=1e-12)
    assert_allclose(dfast, dslow, rtol=1e-10)
    jordan = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -1.0]])
    ev = _evaluator(*_siso(jordan, [[0.0], [0.0], [1.0]], [[4.0, 0.0, 0.0]], [[0.0]]), None)
    assert ev.__name__ == "<lambda>"  # the solve path
    ref = ct.stability_margins(ct.tf([4.0], [1.0, 3.0, 3.0, 1.0]))
    m = stability_margins(jordan, [[0.0], [0.0], [1.0]], [[4.0, 0.0, 0.0]], [[0.0]])
    assert_allclose([m.gain_margin, m.phase_margin_deg], ref[:2], rtol=1e-6)


@pytest.mark.parametrize("name,sys", [c[:2] for c in CASES if ct.isctime(c[1])],
                         ids=[c[0] for c in CASES if ct.isctime(c[1])])
def test_lag_margin_and_both_gain_limits_equal_python_control_returnall(name, sys):
    # every crossover python-control finds: the lag margin is the smallest phase margin wrapped into
    # [0, 360); the gain limits are the nearest phase-crossover gains above and below 1
    m, _ = _mine(sys)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gms, pms, *_ = ct.stability_margins(sys, returnall=True)
    gms = [g for g in np.atleast_1d(gms) if np.isfinite(g) and g > 0]
    pms = [p for p in np.atleast_1d(pms) if np.isfinite(p)]
    lag = min((p % 360.0 for p in pms), default=math.inf)
    up = min((g for g in gms if g > 1), default=math.inf)
    down = max((g for g in gms if g < 1), default=0.0)
    assert_allclose([m.lag_margin_deg, m.gain_increase_margin, m.gain_decrease_margin], [lag, up, down],
                    rtol=1e-6, atol=1e-9)
    assert m.lag_margin_deg >= 0 and m.gain_decrease_margin <= 1 <= m.gain_increase_margin


@pytest.mark.parametrize("d, c", [(0.1 + 0.2, -0.3), (0.3, -(0.1 + 0.2))])
def test_a_dc_gain_at_the_rounding_level_is_no_phase_crossover(d, c):
    # L(s) = D + C/(s + 1) with L(0) = D + C = +-5.6e-17: a loop whose DC gain is zero but for
    # rounding.  The sign of that residue is noise, so neither sign may give a gain margin of 1e16
    # (found when the margins' evaluation points were batched: the noise changed sign)
    assert abs(d + c) < 1e-16 and d + c != 0.0
    m = stability_margins([[-1.0]], [[1.0]], [[c]], [[d]])
    assert m.gain_margin == math.inf and math.isnan(m.phase_crossover_rad_s)
    assert m.gain_increase_margin == math.inf


def test_refinement_converges_fast_and_each_root_is_independent_of_the_batch():
    from rfob_cli.numerics.margins import _refine

    calls = []

    def f(x):
        calls.append(x.size)
        return np.array([math.cos(v) for v in x]) - np.where(np.arange(x.size) % 2 == 0, 0.5, 0.25)

    a, b = np.array([0.9, 1.2, 0.5]), np.array([1.2, 1.5, 1.1])
    roots = _refine(f, a, b, f(a), f(b))
    calls.clear()
    roots = _refine(f, a, b, f(a), f(b))
    assert_allclose(roots, [math.acos(0.5), math.acos(0.25), math.acos(0.5)], rtol=1e-14)
    assert len(calls) <= 12  # bisection alone needs ~45 steps to 1e-14 from these brackets
    # brackets of a 1 % grid, as the margins' (regula falsi reaches such roots to rounding from one side
    # in ~7 steps; the bracket must then close too, not wait for the bisection schedule: found at 38)
    for g, root in ((lambda x: np.exp(x) - 2.0, math.log(2.0)), (lambda x: 1.0 / x - 0.8, 1.25),
                    (lambda x: np.log(x) - 0.3, math.exp(0.3)), (lambda x: np.tanh(40 * (x - 505.2)), 505.2)):
        calls.clear()
        lo, hi = np.array([root * 0.996]), np.array([root * 1.006])
        r = _refine(lambda x: (calls.append(x.size), g(x))[1], lo, hi, g(lo), g(hi))
        assert len(calls) <= 12, (root, len(calls))
        assert_allclose(r, [root], rtol=2e-14)
    # a root where f is not smooth (a step, a triple root): never more steps than bisection
    for g, root in ((lambda x: np.sign(x - 1.2345), 1.2345), (lambda x: (x - 1.1) ** 3, 1.1)):
        calls.clear()
        r = _refine(lambda x: (calls.append(x.size), g(x))[1], [1.0], [1.3], g(np.array([1.0])),
                    g(np.array([1.3])))
        assert len(calls) <= math.ceil(math.log2(0.3 / 1.3e-14)) + 1
        assert_allclose(r, [root], rtol=1e-13)
    alone = _refine(lambda x: np.cos(x) - 0.5, a[:1], b[:1], np.cos(a[:1]) - 0.5, np.cos(b[:1]) - 0.5)
    assert alone[0] == roots[0]


@pytest.mark.parametrize("ts", [None, 0.05])
def test_frequency_evaluator_equals_frequency_response(ts):
    # the public evaluator (the predicted bandwidths use it) against the n x n solve, continuous and
    # discrete, on a well-conditioned loop (modal form) and on a Jordan block (the solve itself)
    from rfob_cli.numerics.margins import frequency_evaluator

    w = np.geomspace(1e-2, 60.0, 80)
    for A, B, C, D in (([[0, 1, 0], [0, 0, 1], [-6, -11, -6]], [[0], [0], [1]], [[2, 1, 0]], [[0.5]]),
                       ([[-1, 1, 0], [0, -1, 1], [0, 0, -1]], [[0], [0], [1]], [[4, 0, 0]], [[0]])):
        if ts is not None:  # the discrete system of the same matrices, stable: spectral radius < 1
            A = 0.2 * np.asarray(A, float)
        ref = frequency_response(A, B, C, D, w, ts)
        assert_allclose(frequency_evaluator(A, B, C, D, ts)(w), ref, rtol=1e-11, atol=1e-14)
