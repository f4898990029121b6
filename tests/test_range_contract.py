"""One range contract (issue 12, item 2): every design ``rfob design`` outputs is accepted by every
command that reads a design, over the whole documented input range.

Property: for a feasible ``rfob design --json`` (plant, environment and objective drawn over the
ranges the options accept), ``simulate --design``, ``export --design``, and ``check-bounds`` and
``stability`` given the design's loop as options, each end in a verdict (exit 0 or 1), or in exit 2
only for a *setting* the user chooses (the sample time or sub-steps a fast design needs), never for
a value of the design; no traceback, one line on stderr.
"""

import json
import math

from hypothesis import HealthCheck, event, example, given, settings, strategies as st
from typer.testing import CliRunner

from rfob_cli.cli.app import app
from rfob_cli.loop.validation import LIMITS


def _log_uniform(name, lo=None, hi=None):
    a, b, _ = LIMITS[name]
    a, b = max(a, lo) if lo else a, min(b, hi) if hi else b
    return st.floats(math.log10(a), math.log10(b)).map(lambda e: float(f"{10 ** e:.6g}"))


def _run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def _verdict(r, what):
    event(f"{what}: exit {r.exit_code}")
    assert r.exception is None or isinstance(r.exception, SystemExit), (what, r.exception)
    assert "Traceback" not in r.output, (what, r.output)
    if r.exit_code == 2:
        lines = [line for line in r.stderr.splitlines() if line.strip()]
        assert len(lines) == 1, (what, r.stderr)
        # the only admissible refusal of a design: a setting that the design's speed needs changed
        assert any(s in lines[0] for s in ("--ts", "--substeps")), (what, lines[0])
    else:
        assert r.exit_code in (0, 1), (what, r.exit_code, r.output)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(env=st.sampled_from(["damping", "stiff", "stiff-damping"]), mass=_log_uniform("mass"),
       thrust=_log_uniform("thrust"), gv=_log_uniform("gv"), k_env=_log_uniform("k_env"),
       d_env=_log_uniform("d_env"), objective=st.sampled_from(["fast", "paper"]))
# found by this test: the loop with g_v's poles span -1e-9 .. -4e5 rad/s and its predicted step crashed design
# (LinAlgError, a traceback); now its metrics are undetermined (null) rather than a crash
@example(env="damping", mass=1.0, thrust=1.0, gv=392419.0, k_env=1.0, d_env=0.0001, objective="paper")
def test_every_design_is_accepted_by_every_command_that_reads_it(tmp_path_factory, env, mass, thrust, gv,
                                                                  k_env, d_env, objective):
    args = ["--env", env, "--mass", mass, "--thrust", thrust, "--gv", gv, "--objective", objective]
    if env != "damping":
        args += ["--k-env", k_env]
    if env != "stiff":
        args += ["--d-env", d_env]
    r = _run("design", *args, "--json")
    assert r.exit_code in (0, 1), r.output
    doc = json.loads(r.stdout)
    event("feasible" if doc["ok"] else "no design")
    if not doc["ok"]:
        return  # no design: nothing for the others to read
    path = tmp_path_factory.mktemp("contract") / "d.json"
    path.write_text(r.stdout)
    _verdict(_run("simulate", "--design", path, "--duration", "0.02"), "simulate")
    _verdict(_run("export", "--design", path), "export")
    loop = doc["loop"]
    given = ["--env", loop["env"], "--mass", loop["mass_kg"], "--thrust", loop["thrust_n_per_a"],
             "--gv", loop["g_v_rad_s"], "--g-dob", loop["g_dob_rad_s"], "--c-f", loop["c_f_per_kg"]]
    if loop["env"] != "damping":
        given += ["--k-env", loop["k_env_n_per_m"]]
    if loop["env"] != "stiff":
        given += ["--d-env", loop["d_env_n_s_per_m"]]
    _verdict(_run("check-bounds", *given), "check-bounds")
    _verdict(_run("stability", *given), "stability")


def test_a_design_outside_the_gains_every_command_accepts_is_not_feasible():
    """The paper's rules at an end of the range (M = 1 kg, g_v = 1e6 rad/s, K = 1 N/m, D = 1 N s/m) give
    C_f = 1e-12 less a rounding: not a design (exit 1, the value and the range named); the fast objective
    keeps to the range and gives one every command accepts."""
    base = ["--env", "stiff-damping", "--mass", "1", "--thrust", "1", "--gv", "1e6", "--k-env", "1", "--d-env", "1"]
    r = _run("design", *base, "--objective", "paper", "--json")
    assert r.exit_code == 1
    doc = json.loads(r.stdout)
    assert doc["ok"] is False
    assert doc["reasons"][0].startswith("c_f = 9.99999e-13 1/kg is outside [1e-12, 1e+12]")
    r = _run("design", *base, "--json")
    doc = json.loads(r.stdout)
    low, high, _ = LIMITS["c_f"]
    assert low <= doc["loop"]["c_f_per_kg"] <= high
