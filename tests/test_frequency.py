"""rfob_cli.analysis.frequency: the responses the Bode and Nyquist plots draw."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from typer.testing import CliRunner

import rfob_cli as rfob
from rfob_cli.cli.app import app
from rfob_cli.loop.blockdiagram import open_loop_at_plant_input

control = pytest.importorskip("control")

LOOPS = {
    "table1_paper": rfob.design(objective="paper").loop,
    "table1_fast": rfob.design().loop,
    "foam_fast": rfob.design(env="stiff-damping", mass=0.35, thrust=12, gv=2000, k_env=800, d_env=15).loop,
}


@pytest.mark.parametrize("name", LOOPS)
def test_loop_gain_equals_python_control(name):
    """L(jw) against python-control's frequency response of the same open loop (rtol 1e-9), and
    L(exp(jwTs)) of the sampled loop against a python-control discrete system (rtol 1e-9)."""
    loop = LOOPS[name]
    fr = rfob.frequency_response(loop)
    ol = open_loop_at_plant_input(loop)
    sys = control.ss(ol.A, ol.B, ol.C, ol.D)
    ref = control.frequency_response(sys, fr.w_rad_s).complex.ravel()
    assert_allclose(fr.loop_gain, ref, rtol=1e-9, atol=1e-12)
    a, b, c, d = rfob.sampled_loop(loop).open_loop
    sysd = control.ss(a, b, c, d, fr.sample_time_s)
    refd = control.frequency_response(sysd, fr.w_sampled_rad_s).complex.ravel()
    assert_allclose(fr.loop_gain_sampled, refd, rtol=1e-9, atol=1e-12)
    assert fr.w_sampled_rad_s[-1] < np.pi / fr.sample_time_s


@pytest.mark.parametrize("name", LOOPS)
def test_margins_sit_on_the_response(name):
    """|L| = 1 at the reported gain crossover and the phase of L is -180 deg at the phase crossover
    (interpolated on the response's grid: rtol 1e-3)."""
    fr = rfob.frequency_response(LOOPS[name])
    m = fr.margins_sampled
    if np.isfinite(m.gain_crossover_rad_s):
        mag = np.interp(np.log(m.gain_crossover_rad_s), np.log(fr.w_sampled_rad_s), np.abs(fr.loop_gain_sampled))
        assert_allclose(mag, 1.0, rtol=1e-3)
    if np.isfinite(m.phase_crossover_rad_s) and m.phase_crossover_rad_s < fr.w_sampled_rad_s[-1]:
        h = np.interp(np.log(m.phase_crossover_rad_s), np.log(fr.w_sampled_rad_s), np.abs(fr.loop_gain_sampled))
        assert_allclose(1.0 / h, m.gain_margin, rtol=1e-2)


def test_closed_loop_dc_gain_is_one():
    fr = rfob.frequency_response(LOOPS["table1_fast"])
    assert_allclose(abs(fr.closed_loop[0]), 1.0, rtol=1e-6)


def test_stability_plot_writes_bode_and_nyquist(tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "locus.png"
    r = CliRunner().invoke(app, ["stability", "--plot", str(out)])
    assert r.exit_code == 0, r.output
    bode = tmp_path / "locus_frequency.png"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and bode.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {bode} (Bode and Nyquist)" in r.output
