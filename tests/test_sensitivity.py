import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from numpy.testing import assert_allclose

from rfob_cli.analysis.sensitivity import dob_sensitivity, sensitivity_family
from rfob_cli.loop.validation import ParameterError

log_u = lambda lo, hi: st.floats(lo, hi).map(lambda e: 10.0 ** e)  # noqa: E731


def _fine(r, n=200_001):
    """Recompute |T_Sen|, |T_CoSen| from eq. (3) on a fine grid (independent of the module)."""
    w = np.geomspace(1e-3, 1e3, n) * r.wn
    s = 1j * w
    den = s * s + r.gv * s + r.alpha * r.gv * r.g_dob
    return w, np.abs(s * (s + r.gv) / den), np.abs(r.alpha * r.gv * r.g_dob / den)


def test_eq4_xi_and_wn():
    r = dob_sensitivity(alpha=2.0, g_dob=100.0, gv=1000.0)
    kappa = 10.0
    assert_allclose(r.kappa, kappa, rtol=1e-15)
    assert_allclose(r.wn, math.sqrt(2.0 * kappa) * 100.0, rtol=1e-15)
    assert_allclose(r.xi, 0.5 * math.sqrt(kappa / 2.0), rtol=1e-15)


@settings(max_examples=40, deadline=None)
@given(alpha=log_u(-1, 1), g_dob=log_u(0.5, 3.5), gv=log_u(1.5, 4))
def test_peaks_and_bandwidth_against_a_fine_grid(alpha, g_dob, gv):
    r = dob_sensitivity(alpha, g_dob, gv)
    w, sen, co = _fine(r)
    i = int(np.argmax(sen))
    assert_allclose(20 * np.log10(sen[i]), r.sensitivity_peak_db, rtol=1e-6, atol=1e-9)
    assert_allclose(w[i], r.sensitivity_peak_frequency, rtol=1e-3)
    assert_allclose(20 * np.log10(max(co.max(), 1.0)), r.cosensitivity_peak_db, rtol=1e-6, atol=1e-9)
    # bandwidth: |T_CoSen(j w_bw)| = 1/sqrt(2)
    s = 1j * r.cosensitivity_bandwidth
    t = abs(r.alpha * r.gv * r.g_dob / (s * s + r.gv * s + r.alpha * r.gv * r.g_dob))
    assert_allclose(t, 1 / math.sqrt(2), rtol=1e-12)
    # the module's own grid agrees with the closed forms (never above them)
    assert r.sensitivity_db.max() <= r.sensitivity_peak_db + 1e-9
    assert r.cosensitivity_db.max() <= r.cosensitivity_peak_db + 1e-9


def test_bound_5_is_xi_at_least_0707_and_no_cosensitivity_peak():
    # (5) alpha g_DOB <= g_v/2 <=> xi >= 1/sqrt(2) <=> no co-sensitivity peak above 0 dB
    for ag in (100.0, 400.0, 500.0):
        r = dob_sensitivity(1.0, ag, 1000.0)
        assert r.bound_5_holds and r.xi >= 1 / math.sqrt(2) - 1e-15
        assert r.cosensitivity_peak_db == 0.0 and r.cosensitivity_peak_frequency == 0.0
        _, _, co = _fine(r)
        assert 20 * np.log10(co.max()) <= 1e-12
    r = dob_sensitivity(1.0, 600.0, 1000.0)
    assert not r.bound_5_holds and r.xi < 1 / math.sqrt(2)
    assert r.cosensitivity_peak_db > 0.0
    assert_allclose(10 ** (r.cosensitivity_peak_db / 20), 1 / (2 * r.xi * math.sqrt(1 - r.xi**2)), rtol=1e-14)


def test_xi_0707_gives_no_cosensitivity_peak_to_the_papers_precision():
    # xi = 0.707 (the paper's rounding of 1/sqrt(2)): g_v/(alpha g) = 4 xi^2
    xi = 0.707
    r = dob_sensitivity(1.0, 1000.0 / (4 * xi * xi), 1000.0)
    assert_allclose(r.xi, xi, rtol=1e-14)
    assert 0.0 < r.cosensitivity_peak_db < 1e-6  # strictly, 0.707 < 1/sqrt(2): 4e-7 dB
    _, _, co = _fine(r)
    assert 20 * np.log10(co.max()) < 1e-6


def test_sensitivity_always_peaks_and_grows_with_alpha_g():
    # Bode's integral with relative degree 2 (Fig. 2): a peak above 0 dB for any
    # finite g_v, growing as alpha g_DOB grows.
    peaks = [dob_sensitivity(1.0, ag, 1000.0).sensitivity_peak_db for ag in (10, 100, 250, 500, 1000, 5000)]
    assert all(p > 0.0 for p in peaks)
    assert np.all(np.diff(peaks) > 0.0)
    # closed form: |S|^2 = y (y + 4 xi^2) / ((1 - y)^2 + 4 xi^2 y) at y* = (1 + sqrt(1 + 8 xi^2))/2
    r = dob_sensitivity(1.0, 500.0, 1000.0)
    y = (1 + math.sqrt(1 + 8 * r.xi**2)) / 2
    assert_allclose(r.sensitivity_peak_frequency, r.wn * math.sqrt(y), rtol=1e-14)


def test_ideal_velocity_has_no_peaks():
    r = dob_sensitivity(2.0, 250.0, None)
    assert r.xi is None and r.kappa is None and r.bound_5_holds
    assert r.sensitivity_peak_db == 0.0 and r.sensitivity_peak_frequency == math.inf
    assert r.cosensitivity_peak_db == 0.0 and r.cosensitivity_bandwidth == 500.0
    assert r.sensitivity_db.max() < 0.0 and r.cosensitivity_db.max() < 0.0


def test_family_shares_one_grid():
    fam = sensitivity_family([100.0, 500.0, 1000.0], alpha=2.0, gv=1000.0)
    assert [r.alpha_g for r in fam] == [100.0, 500.0, 1000.0]
    assert all(r.g_dob == r.alpha_g / 2.0 for r in fam)
    assert all(np.array_equal(r.frequencies, fam[0].frequencies) for r in fam)


@pytest.mark.parametrize(
    "args,kw,match",
    [
        ((0.0, 100.0), {}, r"alpha: must be a finite number > 0"),
        ((1.0, float("nan")), {}, r"g_dob: must be a finite number"),
        ((1.0, 100.0, -5.0), {}, r"gv: must be a finite number > 0"),
        ((1.0, 100.0), {"frequencies": [1.0, -2.0]}, r"frequencies: must be finite numbers > 0"),
        ((1.0, 100.0), {"n_points": 1}, r"n_points: must be an integer"),
    ],
)
def test_bad_inputs(args, kw, match):
    with pytest.raises(ParameterError, match=match):
        dob_sensitivity(*args, **kw)


def test_bad_family():
    with pytest.raises(ParameterError, match=r"alpha_g: must be a non-empty list"):
        sensitivity_family([])
    with pytest.raises(ParameterError, match=r"alpha_g: must be a finite number > 0"):
        sensitivity_family([100.0, 0.0])
