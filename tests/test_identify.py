"""rfob_cli/identification/identify.py: the C recursion (``rfob_rls_strided`` of the
simulation kernel) against the numpy evaluation it replaces.

The C path repeats the numpy block evaluation operation for operation (the
block sums of ``recursive_filter`` with the same weights, ``_spd_inverse``,
the products summed in the same order, the Python-float projection), so the
two give the same numbers; the tests ask for ``rtol = 1e-12`` (rounding of
a few operations) and see 0.  The projection-active "dense-events" logs
(no friction: k_vsc and k_clmb sit on their lower bound 0, thousands of
sequential steps) and several forgetting factors are the hard cases: there a
single rounding difference flips a projection decision.
"""

import numpy as np
import pytest
from helpers import X_ENV, multisine, synthetic_log
from numpy.testing import assert_allclose, assert_array_equal

from rfob_cli.errors import UndeterminedError
from rfob_cli.identification import identify as ident
from rfob_cli.identification.identify import (
    PROJECTIONS,
    IdentificationOptions,
    identify,
    recursive_least_squares,
)
from rfob_cli.identification.logs import log_from_arrays
from rfob_cli.simulation import kernel

RTOL = 1e-12

pytestmark = pytest.mark.skipif(not kernel.kernel_available(), reason="C kernel not compiled")


@pytest.fixture
def no_kernel(monkeypatch):
    """Run the pure-Python (numpy) path: the kernel hidden as when it is not compiled."""
    def hide():
        monkeypatch.setattr(kernel, "_load", lambda: None)
    return hide


def _log(kind, rows=30000, seed=0):
    """The benchmark's two logs, shorter: closed-form multisine free motion
    then contact, Ts = 0.1 ms, 0.1 um noise and quantisation; "typical"
    with friction, "dense-events" without (projection active throughout)."""
    ts = 1e-4
    n1 = (2 * rows) // 3
    t = np.arange(rows) * ts
    x1, v1, a1 = multisine(t, [(5e-3, 1.0, 0.3), (1e-3, 3.7, 1.1), (3e-4, 7.3, 2.0)])
    x2, v2, a2 = multisine(t, [(1e-4, 11.0, 0.1), (5e-5, 37.0, 0.7), (2e-5, 83.0, 1.3)])
    contact = np.arange(rows) >= n1
    x = np.where(contact, X_ENV + 3e-4 + x2, x1)
    v = np.where(contact, v2, v1)
    a = np.where(contact, a2, a1)
    kv, kc = (0.5, 0.05) if kind == "typical" else (0.0, 0.0)
    f_load = np.where(contact, 2.0 * v + 6500.0 * (x - X_ENV), 0.0)
    force = 0.025 * a + kv * v + kc * np.tanh(v / 1e-3) + 0.1 + f_load
    rng = np.random.default_rng(seed)
    xm = 1e-7 * np.round((x + 1e-7 * rng.standard_normal(rows)) / 1e-7)
    return log_from_arrays(t, xm, force / 0.5, contact=contact, force_n=f_load)


def _numbers(res):
    """Every identified number of a result, and its words."""
    params = [p for ph in (res.free, res.contact) if ph is not None for p in ph.parameters]
    return {
        "value": np.array([p.value for p in params]),
        "std_error": np.array([p.std_error for p in params]),
        "convergence_time_s": np.array([p.convergence_time_s for p in params]),
        "tolerance": np.array([p.tolerance for p in params]),
        "projection_events": [p.projection_events for p in params],
        "converged": [p.converged for p in params],
        "phase": [(ph.residual_rms_n, ph.condition_number) for ph in (res.free, res.contact)],
        "warnings": res.warnings,
        "rfob": (res.rfob_error_rms_n, res.rfob_error_max_n),
    }


def _assert_same(a, b):
    for key in ("value", "std_error", "convergence_time_s", "tolerance"):
        assert_allclose(a[key], b[key], rtol=RTOL, atol=0, equal_nan=True, err_msg=key)
    for key in ("projection_events", "converged", "warnings"):
        assert a[key] == b[key], key
    assert_allclose(np.array(a["phase"]), np.array(b["phase"]), rtol=RTOL)
    if a["rfob"][0] is None:  # no force column
        assert b["rfob"] == a["rfob"]
    else:
        assert_allclose(np.array(a["rfob"]), np.array(b["rfob"]), rtol=RTOL)


@pytest.mark.parametrize("kind", ["typical", "dense-events"])
@pytest.mark.parametrize("projection", PROJECTIONS)
@pytest.mark.parametrize("forgetting", [0.9999, 0.999])
def test_c_path_equals_numpy_path(kind, projection, forgetting, no_kernel):
    """identify() with the C kernel (CSV reader aside: the log is built from
    arrays) against the numpy fallback: estimates, standard errors,
    convergence times, events, warnings, the traces, to rtol 1e-12."""
    log = _log(kind)
    opt = IdentificationOptions(current_hold="sampled", projection=projection,
                                forgetting_free=forgetting, forgetting_contact=forgetting)
    with_c = identify(log, opt)
    no_kernel()
    python = identify(log, opt)
    _assert_same(_numbers(with_c), _numbers(python))
    assert list(with_c.traces) == list(python.traces)
    for key in python.traces:
        assert_allclose(with_c.traces[key], python.traces[key], rtol=RTOL, atol=0, equal_nan=True,
                        err_msg=key)


def test_c_path_equals_numpy_path_on_the_suite_log_with_detection(no_kernel):
    """The suite's closed-form log, phases detected from the RFOB estimate
    (two passes), default options."""
    t, x, cur, _, _ = synthetic_log()
    log = log_from_arrays(t, x, cur)
    opt = IdentificationOptions(current_hold="sampled")
    with_c = identify(log, opt)
    no_kernel()
    _assert_same(_numbers(with_c), _numbers(identify(log, opt)))


@pytest.mark.parametrize("kind", ["typical", "dense-events"])
def test_shortest_forgetting_memory_same_outcome(kind, no_kernel):
    """mu = 0.98 (FORGETTING_MIN): the same numbers, or the same
    UndeterminedError (a singular forgetting window) from both paths."""
    log = _log(kind)
    opt = IdentificationOptions(current_hold="sampled", forgetting_free=0.98, forgetting_contact=0.98)

    def outcome():
        try:
            return _numbers(identify(log, opt))
        except UndeterminedError as exc:
            return str(exc)

    with_c = outcome()
    no_kernel()
    python = outcome()
    if isinstance(python, str):
        assert with_c == python
    else:
        _assert_same(with_c, python)


@pytest.mark.parametrize("projection", PROJECTIONS)
@pytest.mark.parametrize("forgetting", [1.0, 0.9995, 0.99])
def test_rls_backends_equal(projection, forgetting):
    """recursive_least_squares(backend="c") against backend="python" on
    noisy random regressors whose box makes the projection act often: the
    whole RlsRun."""
    rng = np.random.default_rng(3)
    n = 6000
    rho = np.column_stack([rng.standard_normal(n).cumsum() / 30, rng.standard_normal(n),
                           np.tanh(rng.standard_normal(n)), np.ones(n)])
    theta = np.array([0.025, 0.0, 0.0, 0.1])
    y = rho @ theta + 0.05 * rng.standard_normal(n)
    kw = dict(forgetting=forgetting, lower=[0.0025, 0.0, 0.0, -1.0], upper=[0.25, 2.0, 1.0, 1.0],
              initial=[0.025, 0.0, 0.0, 0.0], projection=projection, constant_column=3)
    c = recursive_least_squares(rho, y, backend="c", **kw)
    py = recursive_least_squares(rho, y, backend="python", **kw)
    if projection != "none":
        assert py.events.any()
    assert_allclose(c.estimates, py.estimates, rtol=RTOL, atol=0)
    assert_array_equal(c.events, py.events)
    assert c.sequential_steps == py.sequential_steps
    for name in ("covariance", "information", "information_squared", "relative_pivot"):
        assert_allclose(getattr(c, name), getattr(py, name), rtol=RTOL, atol=0, err_msg=name)


def test_rls_backend_c_needs_the_kernel(no_kernel):
    no_kernel()
    rho = np.ones((10, 1))
    with pytest.raises(RuntimeError, match="rfob_rls_strided"):
        recursive_least_squares(rho, np.ones(10), forgetting=1.0, lower=[-1], upper=[2], initial=[0],
                                backend="c")
    with pytest.raises(ValueError, match="backend"):
        recursive_least_squares(rho, np.ones(10), forgetting=1.0, lower=[-1], upper=[2], initial=[0],
                                backend="fortran")


@pytest.mark.parametrize("hold, window", [("zoh", 2e-3), ("sampled", None), ("zoh", 5e-4)])
def test_channels_of_a_segment_equal_those_of_the_whole_log(hold, window):
    """_raw_channels over a padded slice gives, bit for bit, the rows of the
    whole log's channels (so no (n, 6) array of the whole log is held), and
    with sigma_only their sigma column (the window check computes only it)."""
    log = _log("typical", rows=3000)
    opt = IdentificationOptions(current_hold=hold, coulomb_velocity_window_s=window)
    m, _, ratio, _ = ident._sigma_half_width(log, opt)
    ratio = max(ratio, 0.1)  # the noise-corrected sigma as well
    full = ident._raw_channels(log, opt, m, noise_ratio=ratio)
    n = full.shape[0]
    for a, b in [(0, 5), (1, 2), (1, 100), (50, 60), (n - 30, n), (n - 1, n), (1500, 1501), (0, n),
                 (3, n - 3)]:
        assert_array_equal(ident._raw_channels(log, opt, m, a, b, ratio), full[a:b])
        assert_array_equal(ident._raw_channels(log, opt, m, a, b, ratio, sigma_only=True), full[a:b, 3])


def test_identify_peak_memory_per_row():
    """Issue 11, "Speed": identify() holds few arrays of the log's length at a time --
    its tracemalloc peak beyond the log itself, 71 bytes a row on this log (forgetting
    0.999: the window is a small part of each phase, as on a long log), was 119 before
    the memory work; the bound is generous (numpy's temporaries differ between versions)."""
    import tracemalloc

    log = _log("typical", rows=300000)
    opt = IdentificationOptions(current_hold="sampled", forgetting_free=0.999, forgetting_contact=0.999)
    tracing = tracemalloc.is_tracing()  # e.g. PYTHONTRACEMALLOC=1: its peak would include the log
    if not tracing:
        tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        tracemalloc.reset_peak()
        identify(log, opt)
        peak = tracemalloc.get_traced_memory()[1] - before
    finally:
        if not tracing:
            tracemalloc.stop()
    assert peak < 95 * log.n_samples, f"{peak / log.n_samples:.0f} bytes a row"


def test_traces_are_formed_on_demand_and_equal_the_running_estimates():
    log = _log("typical", rows=6000)
    res = identify(log, IdentificationOptions(current_hold="sampled"))
    tr = res.traces
    assert list(tr) == ["t_s", "contact", "mass_kg", "viscous_friction_n_s_per_m", "coulomb_friction_n",
                        "disturbance_n", "damping_n_s_per_m", "stiffness_n_per_m", "offset_n", "used",
                        "force_load_hat_n", "force_n"]
    assert len(tr) == 12 and "force_n" in tr and "nope" not in tr
    assert tr["mass_kg"] is tr["mass_kg"]  # formed once
    used = tr["used"] > 0
    assert np.isnan(tr["damping_n_s_per_m"][: np.argmax(log.contact)]).all()
    assert tr["mass_kg"][-1] == res.free["M_m"].value
    assert tr["stiffness_n_per_m"][-1] == res.contact["K_env"].value
    assert used.sum() == res.free.n_samples + res.contact.n_samples
    assert np.isfinite(tr["force_load_hat_n"]).all()
    assert set(dict(tr)) == set(tr)


def test_forgetting_one_means_no_forgetting(tmp_path):
    """mu = 1, the top of the documented range [0.98, 1], was a ZeroDivisionError
    traceback (the message for a too small mu divided by 1 - mu)."""
    from helpers import cli

    log = _log("typical", rows=6000)
    res = identify(log, IdentificationOptions(current_hold="sampled", forgetting_free=1.0,
                                              forgetting_contact=1.0))
    assert res.free.forgetting_factor == 1.0
    assert np.isfinite([p.value for p in res.free.parameters + res.contact.parameters]).all()
    path = tmp_path / "log.csv"
    lines = ["t,x,current,phase"] + [f"{t!r},{x!r},{c!r},{'contact' if k else 'free'}" for t, x, c, k in
                                     zip(log.time_s.tolist(), log.position_m.tolist(), log.current_a.tolist(),
                                         log.contact.tolist())]
    path.write_text("\n".join(lines) + "\n")
    out = cli("identify", str(path), "--thrust", "0.5", "--nominal-mass", "0.025", "--current-hold",
              "sampled", "--forgetting", "1")
    assert out.exit_code in (0, 1), out.output
    assert "Traceback" not in out.output and "M_m" in out.output


def test_contact_trace_is_a_copy_of_the_logs_column():
    log = _log("typical", rows=3000)
    r = identify(log, IdentificationOptions(current_hold="sampled"))
    before = r.traces["contact"].copy()
    log.contact[:] = ~log.contact
    assert_array_equal(r.traces["contact"], before)


@pytest.mark.parametrize("bad", [0, -1, 1 << 32, (32 << 20) + 1, 2.5, True])
def test_unmap_threshold_outside_its_range_is_refused(bad):
    from rfob_cli import unmap_large_blocks_when_freed

    with pytest.raises(ValueError, match=r"threshold_bytes must be an integer in \[1, 33554432\]"):
        unmap_large_blocks_when_freed(bad)
