import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rfob_cli.cli.app import app

runner = CliRunner()



_LOOP_V1 = {"alpha_g_rad_s": "alpha_g", "g_dob_rad_s": "g_dob", "g_rfob_rad_s": "g_rfob",
            "c_f_per_kg": "c_f", "nominal_mass_kg": "nominal_mass", "identified_mass_kg": "identified_mass",
            "alpha": "alpha", "beta": "beta", "env": "env"}
_VERDICT = {"design": "feasible", "check-bounds": "feasible", "simulate": "validated",
            "simulate-batch": "validated", "identify": "converged", "adapt": "settled"}


def _flat_v1(text):
    """A schema-2 document seen through the names these tests were written with
    (result fields at the top, the loop's numbers under their short names, the
    verdict under its command's word); the envelope itself is tested in
    test_golden.py and test_schemas.py."""
    doc = json.loads(text)
    if not isinstance(doc, dict) or doc.get("schema_version") != 2:
        return doc
    flat = dict(doc["result"] or {})
    flat.update({k: doc[k] for k in ("kind", "schema_version", "rfob_version", "reasons")})
    for k, short in _LOOP_V1.items():
        flat.setdefault(short, None if doc["loop"] is None else doc["loop"][k])
    if doc["kind"] in _VERDICT:
        flat[_VERDICT[doc["kind"]]] = doc["ok"]
    flat["ok"], flat["loop"] = doc["ok"], doc["loop"]
    return flat

def run(*args):
    return runner.invoke(app, list(args))


def run_main(*args):
    """Through the console-script entry point (one-line usage errors)."""
    return subprocess.run([sys.executable, "-m", "rfob_cli", *args], capture_output=True, text=True)


def test_design_defaults_table():
    r = run("design", "--objective", "paper")
    assert r.exit_code == 0, r.output
    for text in ("alpha*g", "499.11", "C_f", "2.0986", "(35)", "pass", "feasible"):
        assert text in r.output


def test_design_warns_where_the_sampled_loop_does_not_follow_the_designed_force():
    # Table I's damping environment: the designed force settles in 7.7 ms, the sampled loop's in 22.9 ms
    # (the velocity filter's pair at the floor); still a design (exit 0).  Table I at D = 61.1 N s/m,
    # where the design judging eq. (28)'s F_hat overshot 170 % sampled, is not warned now (2 %)
    r = run("design", "--env", "damping")
    assert r.exit_code == 0, r.output
    flat = " ".join(r.output.split())
    assert ("the sampled loop does not follow the designed force (F, ideal velocity): its force overshoots "
            "13.4 % (2 % predicted) and settles (2 %) in 0.0229 s (0.00773 s predicted)") in flat
    for quiet in ([], ["--d-env", "61.1"]):
        assert "the sampled loop does not follow" not in " ".join(run("design", *quiet).output.split())


def test_design_default_objective_prints_prediction_margins_and_control_law():
    r = run("design")
    assert r.exit_code == 0, r.output
    flat = " ".join(r.output.split())  # headers wrap in a table of four models at 80 columns
    for text in ("objective fast, least damping with g_v >= 0.4", "Predicted F_ref -> F step", "eq. (28)",
                 "F, ideal", "with g_v =", "settling time 2",
                 "Margins at the plant input: sampled loop", "modulus margin", "control law: a_des = C_f",
                 "objective fast: smallest 2 % settling time"):
        assert text in flat, text


@pytest.mark.parametrize("args, message", [
    (["--objective", "quick"], "--objective: must be one of fast, paper, settling-time, bandwidth, got 'quick'"),
    (["--min-damping", "1"], "--min-damping: must be in (0, 1), got 1.0"),
    (["--min-damping", "nan"], "--min-damping: must be in (0, 1), got nan"),
    (["--settling-time", "-1"], "--settling-time: must be a finite number > 0 s, got -1"),
    (["--bandwidth", "inf"], "--bandwidth: "),
    (["--settling-time", "0.1", "--bandwidth", "100"], "--settling-time: give --settling-time or --bandwidth, not both"),
    (["--objective", "paper", "--min-damping", "0.5"], "--min-damping: applies to the fast, settling-time"),
    (["--objective", "paper", "--settling-time", "0.1"], "--settling-time: is a target of the settling-time objective"),
    (["--objective", "settling-time"], "--objective: settling-time needs its target"),
    (["--ts", "0"], "--ts: "),
    (["--delay", "9"], "--delay: 9 is invalid: allowed an integer from 0 to 8 samples"),
])
def test_design_objective_options_bad_values_one_line_exit_2(args, message):
    r = run_main("design", *args)
    assert r.returncode == 2, r.stderr
    assert r.stdout == "" and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert message in r.stderr, r.stderr


def test_design_json_schema():
    r = run("design", "--json")
    assert r.exit_code == 0
    doc = _flat_v1(r.stdout)  # one JSON object, nothing else
    for key in ("env", "inputs", "alpha_g", "g_dob", "g_rfob", "nominal_mass", "c_f", "xi", "wn",
                "k", "p", "eta", "poles", "stable", "feasible", "choices", "constraints"):
        assert key in doc, key
    assert doc["env"] == "stiff-damping" and doc["feasible"] and doc["stable"]
    assert all(len(p) == 2 for p in doc["poles"])
    assert {c["id"] for c in doc["constraints"]} == {"5", "35", "alpha<=beta", "stability"}
    for c in doc["constraints"]:
        assert {"ok", "value", "lower", "upper"} <= set(c)


def test_damping_json_has_null_k_p():
    doc = _flat_v1(run("design", "--env", "damping", "--json").stdout)
    assert doc["k"] is None and doc["p"] is None and doc["eta"] is None
    assert doc["alpha_g"] == pytest.approx(500.0, rel=1e-12)


@pytest.mark.parametrize("args, pattern", [
    (["design", "--mass", "-1"], "--mass: must be a finite number > 0 kg, got -1"),
    (["design", "--mass", "0"], "--mass: must be a finite number > 0 kg"),
    (["design", "--gv", "nan"], "--gv: must be a finite number, got nan"),
    (["design", "--k-env", "inf"], "--k-env: must be a finite number, got inf"),
    (["design", "--env", "spring"], "--env: must be one of damping, stiff, stiff-damping"),
    (["design", "--xi", "1.5"], r"--xi: must be in (0, 1]"),
    (["design", "--xi", "0.9"], "admissible xi at these inputs: (0, 0.568737]"),
    (["design", "--env", "stiff", "--gamma", "0.5"], "--gamma: applies to the damping environment only"),
    (["check-bounds", "--alpha-g", "400"], "--c-f: is required"),
    (["check-bounds", "--c-f", "1"], "--alpha-g: is required"),
])
def test_bad_input_one_line_exit_2(args, pattern):
    r = run(*args)
    assert r.exit_code == 2
    assert pattern in r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert r.stdout == ""


def test_usage_errors_via_entry_point_are_one_line():
    for args in (["design", "--mass", "abc"], ["design", "--bogus"]):
        r = run_main(*args)
        assert r.returncode == 2
        assert r.stderr.startswith("rfob: error:") and r.stderr.count("\n") == 1, r.stderr
        assert "Traceback" not in r.stderr


def test_config_file_and_flag_override(tmp_path):
    cfg = tmp_path / "axis.toml"
    cfg.write_text('env = "stiff"\nmass = 0.05\nk-env = 1e4\n')
    doc = _flat_v1(run("design", "--config", str(cfg), "--json").stdout)
    assert doc["env"] == "stiff" and doc["inputs"]["mass"] == 0.05 and doc["inputs"]["k_env"] == 1e4
    doc = _flat_v1(run("design", "--config", str(cfg), "--mass", "0.1", "--json").stdout)
    assert doc["inputs"]["mass"] == 0.1


def test_config_unknown_key(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("colour = 1\n")
    r = run("design", "--config", str(cfg))
    assert r.exit_code == 2 and "unknown key 'colour'" in r.stderr


def test_check_bounds_exit_codes():
    ok = run("check-bounds", "--alpha-g", "342.9", "--c-f", "2.2901")
    assert ok.exit_code == 0, ok.output
    fail = run("check-bounds", "--mass", "3.02", "--alpha", "2", "--g-dob", "500", "--c-f", "1.25")
    assert fail.exit_code == 1 and "FAIL" in fail.output
    doc = _flat_v1(run("check-bounds", "--mass", "3.02", "--alpha", "4", "--beta", "2", "--g-dob",
                         "500", "--c-f", "0.625", "--json").stdout)
    ids = {c["id"]: c["ok"] for c in doc["constraints"]}
    assert ids["alpha<=beta"] is False and ids["5"] is False
    assert doc["k"] is None and "choices" not in doc  # a check chooses nothing


def test_check_bounds_passes_on_design_json_output():
    d = _flat_v1(run("design", "--json").stdout)
    r = run("check-bounds", "--alpha", str(d["alpha"]), "--g-dob", repr(d["g_dob"]), "--c-f", repr(d["c_f"]))
    assert r.exit_code == 0, r.output


def test_help_lists_units_and_defaults():
    r = run("design", "--help")
    assert r.exit_code == 0
    for text in ("--mass", "[kg]", "--gv", "[rad/s]", "--d-env", "--k-env", "--xi", "--eta", "--gamma",
                 "--config", "--json", "[default: 0.025]"):
        assert text in r.output, text
    assert run("check-bounds", "--help").exit_code == 0


def test_python_m_and_installed_script():
    script = shutil.which("rfob")
    assert script, "the rfob console script is not installed: run `pip install .` first"
    r = subprocess.run([script, "design", "--json"], capture_output=True, text=True)
    assert r.returncode == 0 and _flat_v1(r.stdout)["feasible"]
    r2 = run_main("design", "--json")
    assert r2.returncode == 0 and _flat_v1(r2.stdout) == _flat_v1(r.stdout)


# A finished command's process (rfob_cli.cli.app.run): its exit handlers and its output.
_EXIT_PROBE = """
import atexit, os, sys
atexit.register(lambda: os.write(2, b"exit handler\\n"))
atexit.register(lambda: sys.stdout.write("written at exit\\n"))  # buffered: only a flush prints it
sys.argv = ["rfob", *{args}]
from rfob_cli.cli import run
run()
"""


@pytest.mark.parametrize("args, code", [(["design", "--json"], 0), (["design", "--k-env", "-1"], 2),
                                        (["check-bounds", "--alpha-g", "900", "--c-f", "0.8", "--beta", "0.9",
                                          "--env", "stiff", "--k-env", "3e4"], 1)])
def test_the_console_script_keeps_exit_code_exit_handlers_and_output(args, code):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # stdout block-buffered, as a pipe is
    r = subprocess.run([sys.executable, "-c", _EXIT_PROBE.format(args=args)], capture_output=True, text=True,
                       env=env)
    assert r.returncode == code, r.stderr
    assert r.stderr.endswith("exit handler\n")
    assert r.stdout.endswith("written at exit\n")  # the exit handlers, then the flush
    if code == 0:
        assert json.loads(r.stdout.removesuffix("written at exit\n"))["ok"] is True
    elif code == 1:
        assert "FAIL" in r.stdout
    else:
        assert r.stderr.startswith("rfob: error: --k-env:")


def test_a_profiler_or_a_caller_gets_control_back(tmp_path):
    # the quick exit is the console script's alone: under cProfile the profile is written, and a
    # caller that runs the module (runpy, IPython's %run) continues after it
    out = tmp_path / "profile.out"
    r = subprocess.run([sys.executable, "-m", "cProfile", "-o", str(out), "-m", "rfob_cli", "design", "--json"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and out.stat().st_size > 0
    code = ("import runpy, sys\nsys.argv = ['rfob', 'design', '--json']\n"
            "try: runpy.run_module('rfob_cli', run_name='__main__')\n"
            "except SystemExit as e: print('caller continues', e.code, file=sys.stderr)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and r.stderr == "caller continues 0\n"


class _Exited(Exception):
    pass


@pytest.mark.parametrize("thread", [False, True], ids=["quick-exit", "thread-running"])
def test_the_console_script_skips_the_teardown_unless_a_thread_runs(thread, monkeypatch, capsys):
    """After the command: exit handlers, flush, then os._exit (the interpreter's teardown is about 55 M
    instructions, 7 % of `rfob design`); with a thread still running, the normal exit that joins it."""
    import atexit
    import importlib
    import threading
    from unittest import mock

    cli = importlib.import_module("rfob_cli.cli.app")  # the module (rfob_cli.cli.app is also the Typer app)

    calls = []
    monkeypatch.setattr(atexit, "_run_exitfuncs", lambda: calls.append("exit handlers"))

    def fake_exit(code):
        calls.append(("os._exit", code))
        raise _Exited

    monkeypatch.setattr(os, "_exit", fake_exit)
    monkeypatch.setattr(cli, "_install_signal_handlers", lambda: None)
    # this process as the console script's: its __main__ runs run(), no other test's pool is loaded,
    # and no thread but the one this test starts
    monkeypatch.setattr(sys.modules["__main__"], "run", cli.run, raising=False)
    for name in ("concurrent.futures.thread", "multiprocessing", "pdb"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    if not thread:
        monkeypatch.setattr(threading, "active_count", lambda: 1)
    release = threading.Event()
    worker = threading.Thread(target=release.wait) if thread else None
    if worker:
        worker.start()
    try:
        with mock.patch.object(sys, "argv", ["rfob", "design", "--json"]):
            with pytest.raises(SystemExit if thread else _Exited) as exc:
                cli.run()
    finally:
        release.set()
    out = capsys.readouterr().out
    assert json.loads(out)["ok"] is True
    if thread:
        assert exc.value.code == 0 and calls == []
    else:
        assert calls == ["exit handlers", ("os._exit", 0)]


def test_version_and_shell_completion():
    import rfob_cli

    script = shutil.which("rfob")
    r = subprocess.run([script, "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout == f"rfob {rfob_cli.__version__}\n"
    # what bash asks when the user presses TAB after "rfob design --ma"
    env = dict(os.environ, _RFOB_COMPLETE="complete_bash", COMP_WORDS="rfob design --ma", COMP_CWORD="2")
    r = subprocess.run([script], capture_output=True, text=True, env=env)
    assert r.returncode == 0 and r.stdout.split() == ["--mass"]


def test_infeasible_design_exit_1_with_reason():
    args = ["design", "--k-env", "1e10", "--mass", "1e-4", "--gv", "1", "--d-env", "1e-6"]
    r = run(*args)
    assert r.exit_code == 1
    assert "too stiff" in r.stderr and "--gv" in r.stderr
    doc = _flat_v1(run(*args, "--json").stdout)
    assert doc["feasible"] is False and doc["alpha_g"] is None and "too stiff" in doc["reason"]


# ------------------------------------------------------------------ simulate


def test_simulate_defaults_validated():
    r = run("simulate")
    assert r.exit_code == 0, r.output
    for text in ("RiseTime", "SettlingTime", "Overshoot", "sampled loop", "follows the model: the simulated loop "
                 "follows the sampled-loop model"):
        assert text in r.output
    assert "does not follow the model" not in r.output


FOAM = ("--mass", "0.35", "--thrust", "12", "--gv", "2000", "--k-env", "800", "--d-env", "15")


def test_simulate_judges_the_sampled_loop_by_default_and_eq28_on_request():
    """Issue 9: the default design of the foam case overshoots eq. (28) (its loop with g_v is not eq. (28));
    simulate judges the loop as implemented by default, and --model eq28 gives the paper's verdict."""
    r = run("simulate", *FOAM, "--duration", "0.3")
    assert r.exit_code == 0, r.output
    assert "follows the sampled-loop model" in r.output and "Deviation from the sampled-loop model" in r.output
    doc = json.loads(run("simulate", *FOAM, "--duration", "0.3", "--json").stdout)
    assert doc["ok"] is True and doc["result"]["judged_against"] == "sampled"
    assert doc["result"]["metrics"]["max_deviation_estimate_n"] < 1e-9
    r = run("simulate", *FOAM, "--duration", "0.3", "--model", "eq28")
    assert r.exit_code == 1
    assert "eq. (28) model" in r.output and "deviates from model (28): max deviation of F_load_hat" in r.output
    doc = json.loads(run("simulate", *FOAM, "--duration", "0.3", "--model", "eq28", "--json").stdout)
    assert doc["ok"] is False and doc["result"]["judged_against"] == "eq28"


def test_simulate_bad_model_is_one_line_exit_2():
    r = run("simulate", "--model", "eq8")
    assert r.exit_code == 2
    assert r.stderr.strip().splitlines() == ["rfob: error: --model: 'eq8' is not one of sampled, eq28"]


def test_simulate_batch_names_the_model():
    doc = json.loads(run("simulate", "--runs", "3", "--mass-tol", "0.1", "--duration", "0.2", "--json").stdout)
    assert doc["result"]["judged_against"] == "sampled"


def test_simulate_json_and_design_file_round_trip(tmp_path):
    design_json = tmp_path / "d.json"
    design_json.write_text(run("design", "--env", "stiff", "--json").stdout)
    r = run("simulate", "--design", str(design_json), "--json")
    assert r.exit_code == 0, r.output
    doc = _flat_v1(r.stdout)
    assert doc["kind"] == "simulate" and doc["validated"] is True and doc["reasons"] == []
    assert doc["loop"]["env"] == "stiff"
    for key in ("rise_time_s", "settling_time_s", "overshoot_percent", "peak", "steady_state_error"):
        assert key in doc["metrics"]["estimate"]
    assert doc["settings"]["sample_time_s"] == 1e-4 and doc["run"]["diverged"] is False
    d = json.loads(design_json.read_text())
    assert doc["loop"]["c_f_per_kg"] == d["loop"]["c_f_per_kg"]


def test_simulate_alpha_greater_than_beta_diverges_exit_1():
    # Sec. III / Fig. 7b: beta < alpha can destabilise what beta = alpha keeps stable.
    args = ["simulate", "--k-env", "1000", "--d-env", "20", "--objective", "paper", "--json"]
    stable = run(*args)
    assert stable.exit_code == 0, stable.output
    r = run(*args, "--beta", "0.1")
    doc = _flat_v1(r.stdout)
    assert r.exit_code == 1 and doc["validated"] is False
    assert doc["run"]["diverged"] is True and "unstable" in " ".join(doc["reasons"])
    # check-bounds agrees: the loop as given is unstable (the same paper design as simulated)
    design = _flat_v1(run("design", "--k-env", "1000", "--d-env", "20", "--objective", "paper", "--json").stdout)
    chk = run("check-bounds", "--k-env", "1000", "--d-env", "20", "--alpha-g", repr(design["alpha_g"]),
              "--c-f", repr(design["c_f"]), "--beta", "0.1", "--json")
    assert chk.exit_code == 1 and _flat_v1(chk.stdout)["stable"] is False


def test_simulate_csv_and_plot(tmp_path):
    pytest.importorskip("matplotlib")
    csv_path, png = tmp_path / "run.csv", tmp_path / "run.png"
    r = run("simulate", "--duration", "0.2", "--csv", str(csv_path), "--plot", str(png))
    assert r.exit_code == 0, r.output
    lines = csv_path.read_text().splitlines()
    assert lines[0] == ("t_s,position_m,velocity_m_per_s,force_ref_n,force_load_n,force_load_hat_n,"
                        "force_dis_hat_n,current_a,velocity_hat_m_per_s,force_model_n,phase")
    assert len(lines) == 1 + 2000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_simulate_monte_carlo():
    r = run("simulate", "--runs", "40", "--mass-tol", "0.2", "--k-env-range", "1e3:1e5", "--duration", "0.3",
            "--seed", "3", "--json")
    doc = _flat_v1(r.stdout)
    assert doc["kind"] == "simulate-batch" and doc["n_runs"] == 40
    assert r.exit_code == (0 if doc["n_validated"] == 40 else 1)
    assert 0.0 <= doc["fraction_validated"] <= 1.0
    assert {"plant", "environment"} <= set(doc["worst_case"])


@pytest.mark.parametrize("args, pattern", [
    (["simulate", "--duration", "0"], "--duration: 0.0 is invalid: allowed > 0"),
    (["simulate", "--duration", "-1"], "--duration: -1.0 is invalid"),
    (["simulate", "--ts", "0.6", "--duration", "0.5"], "--ts: 0.6 is invalid: allowed < --duration"),
    (["simulate", "--ts", "1e-3"], "--gv: 1000.0 is invalid: allowed <= 0.5/Ts = 500 rad/s"),
    (["simulate", "--reference", "sine"], "--reference: 'sine' is invalid"),
    (["simulate", "--true-mass", "-1"], "--true-mass: must be a finite number > 0 kg"),
    (["simulate", "--design", "/nonexistent/d.json"], "--design /nonexistent/d.json: cannot read"),
    (["simulate", "--runs", "0"], "--runs: 0 is invalid"),
    (["simulate", "--runs", "5", "--k-env-range", "1e3-1e5"], "--k-env-range: expected LO:HI"),
    (["simulate", "--runs", "5", "--csv", "x.csv"], "--csv and --plot write one run's traces"),
    (["simulate", "--csv", "/nonexistent/dir/x.csv"], "directory /nonexistent/dir does not exist"),
])
def test_simulate_bad_input(args, pattern):
    r = run(*args)
    assert r.exit_code == 2, r.output
    assert pattern in r.stderr, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


def test_simulate_bad_design_file(tmp_path):
    f = tmp_path / "d.json"
    f.write_text('{"kind": "design", "schema_version": 2, "ok": true}')
    r = run("simulate", "--design", str(f))
    assert r.exit_code == 2 and "the loop block is missing" in r.stderr


def test_simulate_profile_csv(tmp_path):
    prof = tmp_path / "p.csv"
    prof.write_text("t,F_ref\n0,0\n0.05,1\n0.3,1\n")
    r = run("simulate", "--profile", str(prof), "--duration", "0.3", "--json")
    assert r.exit_code in (0, 1)
    assert _flat_v1(r.stdout)["reference"]["kind"] == "profile"
    bad = tmp_path / "bad.csv"
    bad.write_text("time,force\n0,abc\n")
    r = run("simulate", "--profile", str(bad))
    assert r.exit_code == 2 and "bad.csv" in r.stderr


# ------------------------------------------------------------------ identify

# the logged runs' K_Fn and M_mn (Table I): identify has no default for them
RUN = ("--thrust", "0.5", "--nominal-mass", "0.025")


def stationary_end_log():
    from helpers import stationary_end_log as make

    return make()


def _write_log(path, with_phase=True, with_force=True):
    from helpers import synthetic_log

    from rfob_cli.io.csvfiles import write_csv_atomic

    t, x, current, contact, f_load = synthetic_log()
    cols = {"t": t, "x": x, "current": current}
    if with_phase:
        cols["phase"] = contact.astype(float)
    if with_force:
        cols["force"] = f_load
    write_csv_atomic(path, cols)
    return path


def test_identify_recovers_truth_and_designs(tmp_path):
    from helpers import D_ENV, K_ENV, KCLMB, KVSC, M

    log = _write_log(tmp_path / "log.csv")
    # u = K_Fn I with K_Fn = K_F = 0.5: estimates are the physical values.
    # The closed-form log samples the current at t_k: --current-hold sampled.
    r = run("identify", str(log), *RUN, "--current-hold", "sampled", "--redesign", "--json")
    assert r.exit_code == 0, r.output
    doc = _flat_v1(r.stdout)
    assert doc["kind"] == "identify" and doc["converged"] is True
    got = {p["name"]: p["value"] for ph in ("free", "contact") for p in doc[ph]["parameters"]}
    truth = {"mass": M, "viscous_friction": KVSC, "coulomb_friction": KCLMB, "damping": D_ENV, "stiffness": K_ENV}
    for name, value in truth.items():
        assert got[name] == pytest.approx(value, rel=0.01), name
    assert doc["design"]["feasible"] is True and doc["design"]["inputs"]["env"] == "stiff-damping"
    assert doc["design"]["inputs"]["mass"] == pytest.approx(M, rel=0.01)


def test_identify_table_csv_and_plot(tmp_path):
    pytest.importorskip("matplotlib")
    log = _write_log(tmp_path / "log.csv", with_phase=False)
    traces, png = tmp_path / "est.csv", tmp_path / "est.png"
    r = run("identify", str(log), *RUN, "--current-hold", "sampled", "--csv", str(traces), "--plot", str(png))
    assert r.exit_code == 0, r.output
    assert "K_env" in r.output and "every estimate converged" in r.output
    header = traces.read_text().splitlines()[0].split(",")
    assert {"t_s", "mass_kg", "stiffness_n_per_m"} <= set(header)
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("content, pattern", [
    ("t,x\n0,0\n", r"missing column"),
    ("t,x,current\n" + "".join(f"{0.001 * i},0,0\n" for i in range(12)) + "0.012,0,abc\n", r"line 14"),
    ("t,x,current\n" + "".join(f"{0.001 * (i % 5)},0,0\n" for i in range(20)), r"time"),
    ("t,x,current\n0,0,0\n0.001,0,0\n", r"too few samples"),
])
def test_identify_bad_logs(tmp_path, content, pattern):
    f = tmp_path / "bad.csv"
    f.write_text(content)
    r = run("identify", str(f), *RUN)
    assert r.exit_code == 2, r.output
    assert re.search(pattern, r.stderr), r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


def test_identify_no_excitation_is_bad_input(tmp_path):
    from rfob_cli.io.csvfiles import write_csv_atomic

    import numpy as np

    t = np.arange(2000) * 1e-4
    write_csv_atomic(tmp_path / "flat.csv", {"t": t, "x": np.zeros_like(t), "current": np.zeros_like(t)})
    r = run("identify", str(tmp_path / "flat.csv"), *RUN)
    assert r.exit_code == 2, r.output
    assert "excitation" in r.stderr.lower() or "collinear" in r.stderr.lower(), r.stderr


def test_identify_forgetting_range_in_help_and_message(tmp_path):
    # issue 11: --forgetting 0.1 gave NaN for every estimate and exit 0
    from rfob_cli.identification.identify import FORGETTING_MIN

    assert f"[{FORGETTING_MIN:.6g}, 1]" in run("identify", "--help").stdout.replace("\n", " ")
    log = _write_log(tmp_path / "log.csv")
    for mu in ("0.1", "0.5", "0.979"):
        r = run("identify", str(log), *RUN, "--forgetting", mu, "--current-hold", "sampled")
        assert r.exit_code == 2, r.output
        assert re.search(r"--forgetting: must be in \[0\.98, 1\] \(a forgetting memory 1/\(1 - mu\) of at least 50 "
                         rf"samples; {mu} gives .*\), got {mu}", r.stderr), r.stderr
        assert r.stderr.count("\n") == 1 and "nan" not in r.stdout


def test_identify_singular_forgetting_window_is_exit_1(tmp_path):
    # the last forgetting window of the free phase is a standstill: the
    # estimate there is rounding noise; exit 1 with phase and factor named
    from rfob_cli.io.csvfiles import write_csv_atomic

    log = stationary_end_log()
    write_csv_atomic(tmp_path / "still.csv", {"t": log.time_s, "x": log.position_m, "current": log.current_a,
                                              "phase": np.zeros(log.n_samples)})
    r = run("identify", str(tmp_path / "still.csv"), "--thrust", "0.5", "--nominal-mass", "0.025",
            "--current-hold", "sampled", "--forgetting", "0.99", "--json")
    assert r.exit_code == 1 and r.stdout == "", r.output
    assert re.search(r"^rfob: error: .*still\.csv: phase free \(lines \d+-\d+\), forgetting factor 0\.99: the last "
                     r"199 effective samples .* singular to working precision", r.stderr), r.stderr
    assert r.stderr.count("\n") == 1


def test_identify_requires_thrust_and_nominal_mass(tmp_path):
    # issue 11: left out, they took Table I's values; on a 12 N/A motor K_env came out 24x too small
    log = _write_log(tmp_path / "log.csv")
    for given, missing in (((), "--thrust and --nominal-mass"), (("--thrust", "12"), "--nominal-mass"),
                           (("--nominal-mass", "0.5"), "--thrust")):
        r = run("identify", str(log), *given)
        assert r.exit_code == 2 and r.stdout == "", r.output
        assert r.stderr.startswith(f"rfob: error: {missing}: required, no default: "), r.stderr
        assert "--config FILE.toml or with --design FILE.json" in r.stderr and r.stderr.count("\n") == 1
    assert ("the nominal thrust coefficient K_Fn [N/A]" in run("identify", str(log), "--nominal-mass", "1").stderr)


def test_identify_takes_thrust_and_mass_from_config_or_design_file(tmp_path):
    log = _write_log(tmp_path / "log.csv")
    cfg = tmp_path / "axis.toml"
    cfg.write_text('thrust = 0.5\nnominal-mass = 0.025\ncurrent-hold = "sampled"\n')
    by_config = json.loads(run("identify", str(log), "--config", str(cfg), "--json").stdout)
    by_flags = json.loads(run("identify", str(log), *RUN, "--current-hold", "sampled", "--json").stdout)
    assert by_config["result"]["free"] == by_flags["result"]["free"]
    assert by_config["result"]["options"]["current_hold"] == "sampled"
    # a design document gives the logged run's K_Fn, M_mn (= alpha M) and g_v; a flag overrides it
    design = tmp_path / "d.json"
    design.write_text(run("design", "--mass", "0.05", "--thrust", "0.7", "--alpha", "0.5", "--json").stdout)
    opts = json.loads(run("identify", str(log), "--design", str(design), "--json").stdout)["result"]["options"]
    assert (opts["thrust_n_per_a"], opts["nominal_mass_kg"], opts["gv_rad_s"]) == (0.7, pytest.approx(0.025), 1000.0)
    opts = json.loads(run("identify", str(log), "--design", str(design), "--thrust", "0.6",
                          "--json").stdout)["result"]["options"]
    assert opts["thrust_n_per_a"] == 0.6
    cfg.write_text("thrust = 0.5\nmass = 1\n")
    r = run("identify", str(log), "--config", str(cfg))
    assert r.exit_code == 2 and "unknown key 'mass'" in r.stderr
    r = run("identify", str(log), "--design", str(tmp_path / "none.json"))
    assert r.exit_code == 2 and "--design" in r.stderr and "cannot read" in r.stderr


def test_identify_says_whether_estimates_are_physical(tmp_path):
    log = _write_log(tmp_path / "log.csv")
    res = json.loads(run("identify", str(log), "--thrust", "0.5", "--nominal-mass", "0.025", "--current-hold",
                         "sampled", "--json").stdout)["result"]
    assert res["units"] == "nominal" and "in units of the nominal thrust K_Fn = 0.5 N/A" in res["units_note"]
    assert "physical value = estimate * K_F/K_Fn" in res["units_note"]
    r = run("identify", str(log), *RUN, "--calibrated-thrust", "--current-hold", "sampled")
    assert "estimates: physical values (K_Fn = 0.5 N/A given as the motor's measured K_F)" in r.stdout
    r = run("identify", str(log), *RUN, "--current-hold", "sampled")
    assert "estimates: in units of the nominal thrust K_Fn = 0.5 N/A" in r.stdout.replace("\n", " ")


def write_lab_log(path):
    """The suite's synthetic log as a lab writes it: its own names, ms, mm, mA, no phase or force column."""
    from helpers import synthetic_log

    t, x, current, _, _ = synthetic_log()
    with open(path, "w") as fh:
        fh.write("stamp [ms],pos_mm,I_mA\n")
        fh.writelines(f"{a:.10g},{b:.10g},{c:.10g}\n" for a, b, c in zip(t * 1e3, x * 1e3, current * 1e3))
    return path


def test_identify_lab_style_log_from_the_readme(tmp_path):
    from helpers import D_ENV, K_ENV, KCLMB, KVSC, M

    # the README's command, on a log whose time column has no alias (stamp): --columns names it
    log = write_lab_log(tmp_path / "lab.csv")
    r = run("identify", str(log), "--columns", "t=stamp [ms]", *RUN, "--current-hold", "sampled", "--json")
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout)["result"]
    got = {p["name"]: p["value"] for ph in ("free", "contact") for p in res[ph]["parameters"]}
    truth = {"mass": M, "viscous_friction": KVSC, "coulomb_friction": KCLMB, "damping": D_ENV, "stiffness": K_ENV}
    for name, value in truth.items():
        assert got[name] == pytest.approx(value, rel=1e-3), name
    assert res["log_columns"] == ["t = 'stamp [ms]': ms (from the header) -> s, x 0.001",
                                  "x = 'pos_mm': mm (from the header) -> m, x 0.001",
                                  "current = 'I_mA': mA (from the header) -> A, x 0.001"]
    text = run("identify", str(log), "--columns", "t=stamp [ms]", *RUN, "--current-hold", "sampled").stdout
    assert "column t = 'stamp [ms]': ms (from the header) -> s, x 0.001" in text
    # without --columns the time column is not found: said, with the way out
    r = run("identify", str(log), *RUN)
    assert r.exit_code == 2 and "missing column(s) t" in r.stderr and "--columns t=" in r.stderr
    # an unknown unit is an error, never a guess
    cfg = tmp_path / "c.toml"
    cfg.write_text('position-unit = "inch"\n')
    r = run("identify", str(_write_log(tmp_path / "plain.csv")), *RUN, "--config", str(cfg))
    assert r.exit_code == 2 and "--position-unit: 'inch' is not a position unit" in r.stderr
    r = run("identify", str(log), "--columns", "t=stamp [ms],speed=pos_mm", *RUN)
    assert r.exit_code == 2 and "--columns: unknown role 'speed'" in r.stderr, r.stderr


def test_identify_phases_printed_and_ambiguous_log_refused(tmp_path):
    from helpers import synthetic_log

    from rfob_cli.io.csvfiles import write_csv_atomic

    log = _write_log(tmp_path / "log.csv", with_phase=False, with_force=False)
    r = run("identify", str(log), *RUN, "--current-hold", "sampled")
    assert r.exit_code == 0, r.output
    assert "phases: contact where |F_load_hat|" in r.stdout and "  free: lines 2-20013 (t = 0 to 2.0011 s)" in r.stdout
    # issue 11: time_s, pos_m, i_A, no phase or force column, no contact: every sample was called contact
    t, x, current, contact, _ = synthetic_log()
    free = tmp_path / "free.csv"
    write_csv_atomic(free, {"time_s": t[~contact], "pos_m": x[~contact], "i_A": current[~contact]})
    r = run("identify", str(free), *RUN, "--current-hold", "sampled")
    assert r.exit_code == 2 and r.stderr.count("\n") == 1, r.output
    assert "contact detection (" in r.stderr and "is ambiguous" in r.stderr
    assert "--phase-column CELL" in r.stderr and "--contact-after T" in r.stderr
    r = run("identify", str(free), *RUN, "--current-hold", "sampled", "--contact-after", "100", "--json")
    res = json.loads(r.stdout)["result"]
    assert r.exit_code == 0 and res["phase_source"] == "time" and res["contact"] is None, r.output


def test_identify_bad_option():
    r = run("identify", "nonexistent.csv", *RUN)
    assert r.exit_code == 2 and "nonexistent.csv" in r.stderr


# ------------------------------------------------------------------ analysis


def test_stability_defaults_to_the_design_loop():
    doc = _flat_v1(run("stability", "--json").stdout)
    design = _flat_v1(run("design", "--json").stdout)
    assert doc["kind"] == "stability" and doc["c_f"] == pytest.approx(design["c_f"], rel=1e-12)
    assert doc["loop"]["g_dob_rad_s"] == pytest.approx(design["g_dob"], rel=1e-12)
    assert doc["gain_margin"] == pytest.approx(doc["critical_c_f"] / doc["c_f"], rel=1e-12)
    assert doc["stable"] is True and doc["model"].startswith("velocity filter")


def test_stability_alpha_greater_than_beta_reports_rhp_zero_cause():
    r = run("stability", "--ideal-velocity", "--alpha", "1", "--beta", "0.5", "--g-dob", "100",
            "--g-rfob", "1000", "--c-f", "20", "--json")
    doc = _flat_v1(r.stdout)
    assert doc["rhp_zero_causes"] == ["alpha > beta"] and doc["rhp_zeros"]
    assert doc["critical_c_f"] < 20 and doc["stable"] is False and r.exit_code == 1


def test_stability_parameter_locus_and_plot(tmp_path):
    pytest.importorskip("matplotlib")
    png = tmp_path / "locus.png"
    r = run("stability", "--vary", "k-env", "--range", "1e3:1e5", "--points", "30", "--plot", str(png), "--json")
    assert r.exit_code == 0, r.output
    doc = _flat_v1(r.stdout)
    assert doc["parameter_locus"]["parameter"] == "k_env" and len(doc["parameter_locus"]["values"]) == 30
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_sensitivity_list_and_exit_code(tmp_path):
    r = run("sensitivity", "--g-dob", "250,500", "--json")
    assert r.exit_code == 0
    res = _flat_v1(r.stdout)["results"]
    assert [x["alpha_g"] for x in res] == [250.0, 500.0]
    assert res[1]["xi"] == pytest.approx(2 ** -0.5, rel=1e-12)  # eq. (4) at alpha g = g_v/2
    r = run("sensitivity", "--g-dob", "1000")
    assert r.exit_code == 1 and "violated" in r.output


def test_sweep_damping_alpha_g_is_gv_over_2_and_csv(tmp_path):
    out = tmp_path / "sweep.csv"
    # --ideal: the paper's verdict (its designs below D = 0.15 N s/m are unstable sampled at 0.1 ms, as
    # rfob design says at each of them)
    r = run("sweep", "--env", "damping", "--d-env", "1e-2:1e2", "--points", "25", "--csv", str(out), "--json",
            "--objective", "paper", "--ideal")
    assert r.exit_code == 0, r.output
    doc = _flat_v1(r.stdout)
    assert all(a == pytest.approx(500.0, rel=1e-12) for a in doc["alpha_g"])  # Fig. 8
    assert len(out.read_text().splitlines()) == 26


def test_sweep_matches_design_at_a_point():
    doc = _flat_v1(run("sweep", "--k-env", "6500:6500", "--points", "1", "--json").stdout)
    design = _flat_v1(run("design", "--json").stdout)
    assert doc["alpha_g"][0] == pytest.approx(design["alpha_g"], rel=1e-9)
    assert doc["c_f"][0] == pytest.approx(design["c_f"], rel=1e-9)


@pytest.mark.parametrize("args, code", [
    (["--points", "20000"], 0),
    # the paper's stiff designs near 1e6 N/m are unstable sampled at 0.1 ms (judged on the streamed path too)
    (["--points", "20000", "--objective", "paper", "--env", "stiff"], 1),
    (["--points", "9000", "--env", "damping", "--d-env", "1e-2:1e2"], 0),
    (["--points", "9000", "--objective", "paper", "--xi", "0.9"], 1),  # infeasible beyond a stiffness
])
def test_sweep_over_the_memory_budget_streams_the_same_output(tmp_path, monkeypatch, args, code):
    """Beyond the budget (lowered here) the sweep streams: the same terminal text, exit code and CSV bytes."""
    import rfob_cli
    import rfob_cli.synthesis.sweep as sw

    monkeypatch.setattr(sw, "VERIFY_POINTS", 2000)
    whole = run("sweep", *args, "--csv", str(tmp_path / "whole.csv"))
    assert whole.exit_code == code, whole.output
    streamed_calls = []

    def spy(*a, **kw):
        streamed_calls.append(kw.get("csv"))
        return sw.stream_sweep(*a, **kw)

    monkeypatch.setattr(sw, "MEMORY_BUDGET_BYTES", 1000)  # every sweep over it
    monkeypatch.setattr(rfob_cli, "stream_sweep", spy, raising=False)
    streamed = run("sweep", *args, "--csv", str(tmp_path / "streamed.csv"))
    assert streamed_calls == [str(tmp_path / "streamed.csv")]  # the streamed path was taken
    assert (streamed.exit_code, streamed.stdout, streamed.stderr) == (whole.exit_code, whole.stdout, whole.stderr)
    assert (tmp_path / "streamed.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()
    no_csv = run("sweep", *args)  # the summary alone streams too
    assert (no_csv.exit_code, no_csv.stdout) == (whole.exit_code, whole.stdout)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["streamed.csv", "whole.csv"]


@pytest.mark.parametrize("args, need", [
    (["--points", "10000000", "--json"], r"4\.4 GB"),
    (["--points", "10000000", "--csv", "{tmp}/s.csv", "--plot", "{tmp}/s.png"], r"4\.4 GB"),
    (["--points", "3000000", "--objective", "paper", "--json", "--csv", "{tmp}/s.csv"], r"540 MB"),
    (["--points", "5000000", "--objective", "paper", "--velocity-filter", "--plot", "{tmp}/s.png"], r"1\.45 GB"),
])
def test_sweep_too_large_for_json_or_plot_is_refused_up_front(tmp_path, args, need):
    r = run("sweep", *(a.replace("{tmp}", str(tmp_path)) for a in args))
    assert r.exit_code == 2 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    assert re.match(rf"^rfob: error: --points: \S+ points of a sweep need about {need} in memory, over the budget of "
                    r"450 MB \(at most \S+\); --json and --plot need the whole sweep in memory, --csv alone streams$",
                    r.stderr.strip()), r.stderr
    assert list(tmp_path.iterdir()) == []  # nothing written


@pytest.mark.parametrize("args, pattern", [
    (["stability", "--g-dob", "-1"], "--g-dob: must be a finite number > 0"),
    (["stability", "--vary", "mass"], "--vary: must be one of"),
    (["sensitivity", "--g-dob", "a,b"], "--g-dob: expected numbers separated by commas"),
    (["sensitivity", "--alpha", "0"], "--alpha"),
    (["sweep", "--k-env", "10:x"], "--k-env: expected LO:HI"),
    (["sweep", "--k-env", "1:10", "--d-env", "1:10"], "sweep one of them"),
    (["sweep", "--points", "0"], "--points"),
])
def test_analysis_bad_input(args, pattern):
    r = run(*args)
    assert r.exit_code == 2, r.output
    assert pattern in r.stderr, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


# ------------------------------------------------------------------ adapt


def test_adapt_default_settles_and_beats_the_fixed_design(tmp_path):
    r = run("adapt", "--json")
    assert r.exit_code == 0, r.output
    doc = _flat_v1(r.stdout)
    assert doc["kind"] == "adapt" and doc["settled"] is True
    kinds = [u["kind"] for u in doc["adaptive"]["updates"]]
    assert kinds == ["plant", "environment"]
    cmp = doc["comparison"]
    assert cmp["adaptive"]["oscillation_amplitude_n"] < 0.01 * cmp["fixed"]["oscillation_amplitude_n"]
    assert cmp["fixed"]["settled"] is False
    # the final design is `rfob design` on the identified parameters (alpha = 2 as the scenario)
    est = doc["adaptive"]["updates"][1]["estimates"]
    ref = _flat_v1(run("design", "--mass", repr(doc["adaptive"]["updates"][0]["estimates"]["mass_kg"]),
                         "--k-env", repr(est["stiffness_n_per_m"]), "--d-env", repr(est["damping_n_s_per_m"]),
                         "--alpha", "2", "--json").stdout)
    assert doc["loop"]["c_f_per_kg"] == pytest.approx(ref["c_f"], rel=1e-6)
    assert doc["loop"]["alpha_g_rad_s"] == pytest.approx(ref["alpha_g"], rel=1e-9)


def test_adapt_table_csv_plot(tmp_path):
    pytest.importorskip("matplotlib")
    out, png = tmp_path / "a.csv", tmp_path / "a.png"
    r = run("adapt", "--duration", "8", "--csv", str(out), "--plot", str(png))
    assert r.exit_code in (0, 1), r.output
    assert "Updates" in r.output and "adaptive" in r.output
    header = out.read_text().splitlines()[0].split(",")
    assert {"t_s", "force_load_n", "c_f_per_kg", "mass_kg"} <= set(header)
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_adapt_vertical_runs():
    r = run("adapt", "--scenario", "vertical", "--no-compare", "--json")
    assert r.exit_code in (0, 1), r.output
    doc = _flat_v1(r.stdout)
    assert doc["adaptive"]["scenario"] == "vertical" and doc["comparison"] is None
    mass = [u for u in doc["adaptive"]["updates"] if u["kind"] == "plant"][0]["estimates"]["mass_kg"]
    assert mass == pytest.approx(0.81, rel=0.01)


@pytest.mark.parametrize("args, pattern", [
    (["adapt", "--scenario", "diagonal"], "--scenario: must be horizontal or vertical"),
    (["adapt", "--duration", "-1"], "--duration"),
    (["adapt", "--true-k-env", "-5"], "--true-k-env: -5.0 is invalid: allowed >= 0"),
])
def test_adapt_bad_input(args, pattern):
    r = run(*args)
    assert r.exit_code == 2, r.output
    assert pattern in r.stderr, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


def test_simulate_csv_reads_back_into_identify(tmp_path):
    # The tool's own formats fit together: I is the current, F_load the force
    # sensor, phase the contact flag.  An approach alone excites M and k_vsc
    # but not the Coulomb term (the velocity never reverses): exit 1, said so.
    log = tmp_path / "sim.csv"
    r = run("simulate", "--gap", "5e-3", "--duration", "1", "--coulomb", "0.05", "--viscous", "0.5",
            "--csv", str(log))
    assert r.exit_code in (0, 1), r.output
    r = run("identify", str(log), *RUN, "--json")
    doc = _flat_v1(r.stdout)
    assert doc["phase_source"] == "column" and doc["rfob_error_rms_n"] is not None
    free = {p["name"]: p for p in doc["free"]["parameters"]}
    assert free["mass"]["value"] == pytest.approx(0.025, rel=0.01)
    assert free["viscous_friction"]["value"] == pytest.approx(0.5, rel=0.01)
    assert not free["coulomb_friction"]["converged"] and r.exit_code == 1


def test_adapt_duration_before_the_scenario_switch():
    r = run("adapt", "--scenario", "vertical", "--duration", "3")
    assert r.exit_code == 2 and "switch to position control at 5 s" in r.stderr


def test_review_regressions(tmp_path):
    # small forgetting factor: R_FF singular in the conditional projection;
    # since issue 11 a factor below the admissible range is refused (0.9: a
    # 19-sample window), the smallest admissible one runs to a verdict
    log = _write_log(tmp_path / "log.csv")
    r = run("identify", str(log), *RUN, "--forgetting", "0.9", "--current-hold", "sampled", "--json")
    assert r.exit_code == 2 and "--forgetting: must be in [0.98, 1]" in r.stderr, r.stderr
    r = run("identify", str(log), "--thrust", "0.5", "--nominal-mass", "0.025", "--forgetting", "0.98",
            "--current-hold", "sampled", "--json")
    assert r.exit_code == 1 and _flat_v1(r.stdout)["kind"] == "identify"
    # Ts = 0 is bad input, also with --runs
    for extra in ([], ["--runs", "2"]):
        r = run("simulate", "--ts", "0", *extra)
        assert r.exit_code == 2 and "--ts: 0.0 is invalid: allowed > 0" in r.stderr
    # a design file outside the tested ranges
    doc = json.loads(run("design", "--json").stdout)
    doc["loop"]["c_f_per_kg"] = 1e308
    f = tmp_path / "d.json"
    f.write_text(json.dumps(doc))
    r = run("simulate", "--design", str(f))
    assert r.exit_code == 2 and "field c_f_per_kg must be in [1e-12, 1e+12]" in r.stderr
    # --reference profile needs a file
    r = run("simulate", "--reference", "profile")
    assert r.exit_code == 2 and "--profile FILE.csv" in r.stderr


def test_loop_block_is_the_same_across_commands(tmp_path):
    # one loop, one block: design, check-bounds of that design, stability and
    # simulate (both default to the design), identify --redesign and the design
    # on its estimates, and adapt's final loop against the design it applied
    sys.path.insert(0, str(Path(__file__).parent / "golden"))
    from cases import write_log

    def loop_of(*args):
        r = subprocess.run(["rfob", *args, "--json"], capture_output=True, text=True)
        assert r.stdout, r.stderr
        return json.loads(r.stdout)["loop"]

    designed = loop_of("design")
    assert loop_of("check-bounds", "--alpha-g", repr(designed["alpha_g_rad_s"]),
                   "--c-f", repr(designed["c_f_per_kg"])) == designed
    assert loop_of("stability") == designed
    assert loop_of("simulate", "--duration", "0.2") == designed

    log = tmp_path / "log.csv"
    write_log(log)
    r = subprocess.run(["rfob", "identify", str(log), "--thrust", "0.5", "--nominal-mass", "0.025",
                        "--current-hold", "sampled", "--redesign", "--json"], capture_output=True, text=True)
    ident = json.loads(r.stdout)
    i = ident["result"]["design_inputs"]
    assert ident["loop"] == loop_of("design", "--mass", repr(i["mass"]), "--thrust", repr(i["thrust"]),
                                    "--gv", repr(i["gv"]), "--d-env", repr(i["d_env"]), "--k-env", repr(i["k_env"]))

    adapt = json.loads(subprocess.run(["rfob", "adapt", "--json"], capture_output=True, text=True).stdout)
    est = adapt["result"]["adaptive"]["updates"][-1]["estimates"]
    mass = adapt["result"]["adaptive"]["updates"][0]["estimates"]["mass_kg"]
    ref = loop_of("design", "--mass", repr(mass), "--thrust", "0.5", "--alpha", "2",
                  "--d-env", repr(est["damping_n_s_per_m"]), "--k-env", repr(est["stiffness_n_per_m"]))
    final = adapt["loop"]
    for key in ("env", "mass_kg", "thrust_n_per_a", "g_v_rad_s", "d_env_n_s_per_m", "k_env_n_per_m",
                "alpha", "beta", "c_f_per_kg", "nominal_mass_kg", "identified_mass_kg"):
        want = pytest.approx(ref[key], rel=1e-12) if isinstance(ref[key], float) else ref[key]
        assert final[key] == want, key
    assert final["alpha_g_rad_s"] == pytest.approx(ref["alpha_g_rad_s"], rel=1e-12)


def test_simulate_design_file_values_are_used_unless_a_flag_overrides(tmp_path):
    doc = json.loads(subprocess.run(["rfob", "design", "--json"], capture_output=True, text=True).stdout)
    doc["loop"].update(sample_time_s=5e-5, position_kp_per_s2=900.0, current_limit_a=3.0)
    f = tmp_path / "d.json"
    f.write_text(json.dumps(doc))
    got = json.loads(subprocess.run(["rfob", "simulate", "--design", str(f), "--duration", "0.2", "--json"],
                                    capture_output=True, text=True).stdout)
    assert got["loop"]["sample_time_s"] == 5e-5 and got["result"]["settings"]["sample_time_s"] == 5e-5
    assert got["loop"]["position_kp_per_s2"] == 900.0 and got["loop"]["current_limit_a"] == 3.0
    got = json.loads(subprocess.run(["rfob", "simulate", "--design", str(f), "--duration", "0.2", "--ts", "1e-4",
                                     "--kp", "1000", "--json"], capture_output=True, text=True).stdout)
    assert got["loop"]["sample_time_s"] == 1e-4 and got["loop"]["position_kp_per_s2"] == 1000.0
    assert got["loop"]["current_limit_a"] == 3.0


def test_identify_design_verdict_is_the_exit_code(tmp_path):
    # review finding: an infeasible design on the estimates exited 1 while the
    # document said ok; and --design without design inputs printed no JSON
    import numpy as np
    from helpers import synthetic_log

    from rfob_cli.io.csvfiles import write_csv_atomic

    t, x, current, contact, _ = synthetic_log(k=1e10, d=0.0)
    path = tmp_path / "stiff.csv"
    write_csv_atomic(path, {"t": t, "x": x, "current": current, "phase": contact.astype(float)})
    r = subprocess.run(["rfob", "identify", str(path), *RUN, "--current-hold", "sampled", "--redesign", "--gv", "1",
                        "--stiffness-bounds", "0:1e12", "--json"], capture_output=True, text=True)
    doc = json.loads(r.stdout)
    assert r.returncode == 1 and doc["ok"] is False and doc["loop"] is None
    assert any("no feasible design on the estimates" in x for x in doc["reasons"])

    free = tmp_path / "free.csv"
    keep = ~contact
    write_csv_atomic(free, {"t": t[keep], "x": x[keep], "current": current[keep],
                            "phase": np.zeros(int(keep.sum()))})
    r = subprocess.run(["rfob", "identify", str(free), *RUN, "--current-hold", "sampled", "--redesign", "--json"],
                       capture_output=True, text=True)
    doc = json.loads(r.stdout)
    assert r.returncode == 1 and doc["ok"] is False
    assert "--redesign: the log gives no design inputs (see the warnings)" in doc["reasons"]


def test_stability_verdict_follows_the_sampled_loop():
    # issue 9: the default verdict is the sampled loop with its delay; --ideal gives the continuous one
    r = run("stability", "--ts", "5e-4", "--delay", "3", "--json", "--objective", "paper")
    doc = json.loads(r.stdout)
    assert r.exit_code == 1 and doc["ok"] is False and doc["result"]["stable"] is True
    assert doc["result"]["verdict_model"] == "sampled" and doc["result"]["sampled_loop"]["stable"] is False
    assert "the sampled loop (Ts = 0.0005 s, delay 3) is unstable" in doc["reasons"][0]
    r = run("stability", "--ts", "5e-4", "--delay", "3", "--ideal", "--json", "--objective", "paper")
    doc = json.loads(r.stdout)
    assert r.exit_code == 0 and doc["ok"] is True and doc["result"]["verdict_model"] == "continuous"
    r = run("stability", "--objective", "paper")
    assert r.exit_code == 0 and "Sampled loop (ZOH plant" in r.stdout and "phase margin (lag)" in r.stdout
    m = json.loads(run("stability", "--json", "--objective", "paper").stdout)["result"]["sampled_loop"]["margins"]
    assert round(m["delay_margin_samples"], 2) == 15.74 and round(m["gain_margin"], 2) == 46.23


def test_stability_sampled_options_need_a_loop():
    r = run("stability", "--g-dob", "500", "--ts", "1e-4")
    assert r.exit_code == 2 and "the sampled loop needs a C_f" in r.stderr


def test_check_bounds_judges_the_implemented_loop():
    # issue 9: check-bounds' exit code follows the loop with the velocity filter and sampled, by default;
    # --require chooses the checks, --ideal is the paper's four; the JSON names each check's verdict
    args = ["check-bounds", "--alpha-g", "342.9", "--c-f", "2.2901", "--ts", "5e-4", "--delay", "5", "--json"]
    r = run(*args)
    doc = json.loads(r.stdout)
    assert r.exit_code == 1 and doc["reasons"] == ["failed: stability_sampled"]
    checks = {c["id"]: c["ok"] for c in doc["result"]["constraints"] + doc["result"]["implementation_checks"]}
    assert checks == {"5": True, "35": True, "alpha<=beta": True, "stability": True, "stability_gv": True,
                      "stability_sampled": False}
    assert doc["loop"]["delay_samples"] == 5 and doc["result"]["sampled"]["stable"] is False
    r = run(*args, "--ideal")
    assert r.exit_code == 0 and json.loads(r.stdout)["result"]["required"] == ["5", "band", "alpha<=beta", "stability"]
    r = run(*args, "--require", "5,stability")
    assert r.exit_code == 0
    r = run(*args[:-1], "--require", "stability_sampled")
    assert r.exit_code == 1 and "failed: stability_sampled" in r.stdout and "Sampled loop" in r.stdout
    r = run(*args, "--require", "bogus")
    assert r.exit_code == 2 and "--require: 'bogus' is invalid" in r.stderr
    r = run(*args, "--require", "5", "--ideal")
    assert r.exit_code == 2 and "--ideal: give --ideal or --require, not both" in r.stderr


def test_simulate_a_loop_given_directly_against_a_spec():
    # issue 9: a given loop is simulated without a feasible design file, and "follows the model" is apart
    # from "meets a spec"
    args = ["simulate", "--c-f", "0.8", "--alpha-g", "900", "--beta", "0.9", "--k-env", "3e4", "--duration", "0.3"]
    doc = json.loads(run(*args, "--json").stdout)
    assert doc["loop"]["c_f_per_kg"] == 0.8 and doc["loop"]["alpha_g_rad_s"] == 900.0 and doc["loop"]["beta"] == 0.9
    assert doc["result"]["follows_model"] is True and doc["result"]["spec"] is None and doc["ok"] is True
    r = run(*args, "--max-settling", "0.1", "--json")
    doc = json.loads(r.stdout)
    assert r.exit_code == 1 and doc["result"]["follows_model"] is True and doc["result"]["spec"]["met"] is False
    assert doc["reasons"] == ["the true force settles in 0.2238 s (2 %), limit 0.1 s"]
    r = run(*args, "--max-settling", "0.5", "--max-overshoot", "50")
    assert r.exit_code == 0 and "meets the spec" in r.stdout
    r = run("simulate", "--g-dob", "300")
    assert r.exit_code == 2 and "add --c-f" in r.stderr


@pytest.mark.parametrize("args, pattern", [
    (["stability", "--ts", "1e-300"], "--ts: 1e-300 is invalid: allowed >= 1e-07"),
    (["check-bounds", "--alpha-g", "342.9", "--c-f", "2.29", "--ts", "10"], "--ts: 10.0 is invalid: allowed <= 1"),
    (["check-bounds", "--alpha-g", "342.9", "--c-f", "2.29", "--ts", "1e-12"], "--ts: 1e-12 is invalid"),
])
def test_sampled_loop_sample_time_out_of_range_is_exit_2(args, pattern):
    # at Ts = 1e-300 every pole rounds to z = 1: the verdict would be noise, so it is bad input
    r = run(*args)
    assert r.exit_code == 2 and pattern in r.stderr and r.stderr.count("\n") == 1 and r.stdout == ""


# A design that meets every constraint of the paper while the loop the drive runs is unstable (the
# loop with g_v has a gain margin of 1.001 at the plant input; sampled at Ts = 0.1 ms it diverges).
_UNRUNNABLE = ("design", "--gv", "1e6", "--mass", "1", "--thrust", "1", "--k-env", "1", "--d-env", "1")


def test_design_whose_sampled_loop_is_unstable_is_a_finding_not_a_result():
    import rfob_cli as api

    r = run(*_UNRUNNABLE, "--json")
    assert r.exit_code == 1, r.output
    doc = json.loads(r.stdout)
    assert doc["ok"] is False and doc["result"]["feasible"] is True  # the paper's verdict is kept
    assert any("sampled loop (Ts = 0.0001 s, delay 0) is unstable" in x for x in doc["reasons"])
    # independently: the discrete closed loop built from the document's loop has a pole outside the unit circle
    loop = api.loop_from_dict(doc["loop"])
    assert np.max(np.abs(np.linalg.eigvals(api.sampled_loop(loop).a))) > 1.0
    text = run(*_UNRUNNABLE)
    assert text.exit_code == 1
    assert "not usable as implemented" in text.stdout and "--ideal" in text.stdout
    paper = run(*_UNRUNNABLE, "--ideal", "--json")
    assert paper.exit_code == 0 and json.loads(paper.stdout)["ok"] is True


# g_v Ts = 0.60: the fast design at the default floor (0.4 with g_v) is unstable sampled at Ts = 0.1 ms
_FLOOR_TOO_LOW = ("design", "--mass", "0.1199", "--thrust", "1", "--gv", "6015.8", "--k-env", "796.44",
                  "--d-env", "4.0972")


def _spectral_radius(api, loop):
    return float(np.max(np.abs(np.linalg.eigvals(api.sampled_loop(loop, margins=False).a))))


def test_a_floor_not_given_is_raised_until_the_drive_can_run_the_design():
    import rfob_cli as api

    r = run(*_FLOOR_TOO_LOW, "--json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["result"]["inputs"]["objective"]["min_damping"] == 0.5
    assert doc["result"]["warnings"][0].startswith("the damping floor is raised from 0.4 to 0.5 (--min-damping not given)")
    raised = doc["result"]["choices"][-1]                  # the raise, a field a script reads
    assert (raised["parameter"], raised["value"]) == ("min_damping", 0.5)
    assert _spectral_radius(api, api.loop_from_dict(doc["loop"])) < 1.0   # independently: stable sampled
    text = run(*_FLOOR_TOO_LOW)
    assert text.exit_code == 0 and "the damping floor is raised from 0.4 to 0.5" in text.stdout
    assert "choice min_damping = 0.5: raised from the default 0.4" in text.stdout
    # stability designs the same loop (C_f), and says so on stderr
    st = run_main("stability", *_FLOOR_TOO_LOW[1:], "--json")
    assert st.returncode == 0, st.stderr
    assert "rfob: the damping floor is raised from 0.4 to 0.5" in st.stderr
    # --ideal: the paper's verdict, which does not judge the implemented loop: nothing raised
    ideal = json.loads(run(*_FLOOR_TOO_LOW, "--ideal", "--json").stdout)
    assert ideal["ok"] is True and ideal["result"]["inputs"]["objective"]["min_damping"] == 0.4
    # export designs the same loop, and says so on stderr
    ex = run_main("export", *_FLOOR_TOO_LOW[1:])
    assert ex.returncode == 0, ex.stderr
    assert "rfob: the damping floor is raised from 0.4 to 0.5" in ex.stderr
    np.testing.assert_allclose(json.loads(ex.stdout)["loop"]["c_f_per_kg"], doc["loop"]["c_f_per_kg"], rtol=1e-12)
    # and the exported file carries it (a note of the design, after the checks' own findings)
    note = json.loads(ex.stdout)["result"]["findings"][-1]
    assert (note["severity"], note["check"]) == ("note", "design")
    assert note["message"].startswith("the damping floor is raised from 0.4 to 0.5")
    kept = json.loads(run_main("export", *_FLOOR_TOO_LOW[1:], "--min-damping", "0.5").stdout)
    assert not any(f["check"] == "design" for f in kept["result"]["findings"])


def test_a_floor_the_user_gives_is_kept_and_a_higher_one_suggested():
    import rfob_cli as api

    r = run(*_FLOOR_TOO_LOW, "--min-damping", "0.4", "--json")
    assert r.exit_code == 1, r.output
    doc = json.loads(r.stdout)
    assert any("sampled loop (Ts = 0.0001 s, delay 0) is unstable" in x for x in doc["reasons"])
    assert "a higher --min-damping" in doc["reasons"][-1]
    assert _spectral_radius(api, api.loop_from_dict(doc["loop"])) > 1.0
    # the hint followed: a floor of 0.6 gives a design whose sampled loop is stable (checked independently)
    ok = run(*_FLOOR_TOO_LOW, "--min-damping", "0.6", "--json")
    assert ok.exit_code == 0, ok.output
    assert _spectral_radius(api, api.loop_from_dict(json.loads(ok.stdout)["loop"])) < 1.0
    # the paper's rules have no floor to raise: not suggested there (its design unstable sampled at 1 ms)
    paper = run(*_FLOOR_TOO_LOW, "--objective", "paper", "--ts", "1e-3", "--json")
    assert paper.exit_code == 1, paper.output
    reasons = json.loads(paper.stdout)["reasons"]
    assert "drive cannot run it" in reasons[-1] and "--min-damping" not in reasons[-1]
    # a floor not given is raised where it helps (here g_v Ts = 100: a shorter Ts is the remedy): not suggested
    none = json.loads(run(*_UNRUNNABLE, "--json").stdout)
    assert "--min-damping" not in none["reasons"][-1] and "a shorter --ts" in none["reasons"][-1]
    assert none["result"]["inputs"]["objective"]["min_damping"] == 0.4


def test_design_through_the_entry_point_says_why_it_cannot_be_run_on_stderr():
    r = run_main(*_UNRUNNABLE)
    assert r.returncode == 1
    assert r.stderr.strip().splitlines()[-1].startswith("rfob: the design meets the paper's constraints but")


# --- simulate: a run over the memory budget is streamed (issue 12, item 3) ---------------------------

@pytest.mark.parametrize("args, pattern", [
    (["--duration", "10000", "--plot", "x.png"],
     r"^rfob: error: --plot: needs the run's traces in memory: 1e\+08 samples \(Ts = 0.0001 s\) need about 14.4 GB "
     r"in memory, over the budget of 450 MB \(at most 3.12e\+06, --duration 312.5 s\); plot a shorter run, or write "
     r"this one with --csv \(streamed\)$"),
    (["--duration", "400", "--csv", "x.csv", "--plot", "x.png"], r"^rfob: error: --plot: .* 576 MB in memory, over"),
    (["--duration", "400", "--csv", "x.csv", "--max-overshoot", "-1"], r"^rfob: error: --max-overshoot: -1.0 is invalid"),
    (["--duration", "10000", "--substeps", "200", "--csv", "x.csv"], r"^rfob: error: --substeps: 2e\+10 plant sub-steps"),
])
def test_simulate_streamed_refusals(tmp_path, monkeypatch, args, pattern):
    """What a streamed run cannot do is refused up front, one line, exit 2, and nothing is written:
    a plot (it needs the traces; the message names the memory, the budget and what works), a bad spec
    limit (checked before the CSV is), the work limit."""
    from helpers import one_error

    monkeypatch.chdir(tmp_path)
    one_error(run("simulate", *args), pattern, stream="stderr")
    assert list(tmp_path.iterdir()) == []


def test_simulate_streamed_prints_what_the_in_memory_run_prints(tmp_path, monkeypatch):
    """With the budget lowered so that a 0.2 s run is streamed (the in-memory simulate then must not
    run), rfob simulate prints the same table, the same JSON (but the wall time) and writes the same
    CSV as without streaming, with an approach, noise and a spec."""
    import rfob_cli
    from rfob_cli.simulation import stream

    args = ["simulate", "--duration", "0.2", "--gap", "1e-3", "--noise-std", "1e-7", "--seed", "5",
            "--max-overshoot", "50"]
    plain_txt = run(*args, "--csv", str(tmp_path / "plain.csv"))
    plain_json = run(*args, "--json")
    assert plain_txt.exit_code == plain_json.exit_code == 0, plain_txt.output

    def refuse(*a, **k):
        raise AssertionError("the in-memory simulate ran")

    monkeypatch.setattr(stream, "MEMORY_BUDGET_BYTES", 10_000)
    monkeypatch.setattr(rfob_cli, "simulate", refuse, raising=False)
    streamed_txt = run(*args, "--csv", str(tmp_path / "streamed.csv"))
    streamed_json = run(*args, "--json")
    assert streamed_txt.exit_code == streamed_json.exit_code == 0, streamed_txt.output
    assert streamed_txt.stdout == plain_txt.stdout
    assert (tmp_path / "streamed.csv").read_bytes() == (tmp_path / "plain.csv").read_bytes()
    a, b = json.loads(plain_json.stdout), json.loads(streamed_json.stdout)
    assert a["result"]["run"].pop("wall_time_s") >= 0 and b["result"]["run"].pop("wall_time_s") >= 0
    assert a == b
    one_line = run("simulate", "--duration", "0.2", "--plot", str(tmp_path / "x.png"))
    assert one_line.exit_code == 2 and one_line.stderr.count("\n") == 1


def test_sweep_text_keeps_the_units_in_brackets():
    # rich read "[s]" in "2 % settling time of ... [s]" as a strike-through tag and dropped it
    from helpers import cli

    r = cli("sweep", "--points", "80")
    assert r.exit_code in (0, 1), r.output
    assert "2 % settling time of F = (1 + s/g) F_hat [s]: " in r.stdout, r.stdout


_SWEEP_ON_DRIVE = ("sweep", "--mass", "0.1199", "--thrust", "1", "--gv", "6015.8", "--d-env", "4.0972",
                   "--k-env", "10:1e4", "--points", "12")


def test_sweep_judges_its_designs_on_the_drive_and_exits_1_where_it_cannot_run_them():
    import rfob_cli as api

    r = run(*_SWEEP_ON_DRIVE, "--json")
    assert r.exit_code == 1, r.output
    doc = json.loads(r.stdout)
    drive = doc["result"]["drive"]
    assert doc["ok"] is False and doc["reasons"][0].startswith("the drive cannot run the sampled loop (Ts = 0.0001 s")
    assert drive["checked_index"] == list(range(12)) and 0 < len(drive["unstable_index"]) < 12
    # independently: the loop of each point, sampled, by the eigenvalues of its A
    res = doc["result"]
    for i in range(12):
        loop = api.Loop.from_gains(mass_kg=0.1199, thrust_n_per_a=1.0, g_v_rad_s=6015.8, d_env_n_s_per_m=4.0972,
                                   k_env_n_per_m=res["k_env"][i], g_dob_rad_s=res["g_dob"][i], c_f_per_kg=res["c_f"][i],
                                   sample_time_s=1e-4)
        assert (_spectral_radius(api, loop) >= 1.0) is (i in drive["unstable_index"]), i
    text = run(*_SWEEP_ON_DRIVE)
    assert text.exit_code == 1 and "not usable as implemented: the drive cannot run the sampled loop" in text.stdout
    assert "rfob design at such a point tries damping floors of 0.5-0.9 (--min-damping not given)" in text.stdout
    given = run(*_SWEEP_ON_DRIVE, "--min-damping", "0.4")   # a floor given: a higher one may help
    assert given.exit_code == 1 and "(a higher --min-damping, a shorter --ts" in given.stdout
    # --ideal: the design constraints only, nothing judged
    ideal = run(*_SWEEP_ON_DRIVE, "--ideal", "--json")
    assert ideal.exit_code == 0 and json.loads(ideal.stdout)["result"]["drive"] is None
    # a shorter Ts: every point runnable, exit 0, said
    short = run(*_SWEEP_ON_DRIVE, "--ts", "2e-5")
    assert short.exit_code == 0 and "sampled loop (Ts = 2e-05 s, delay 0, zoh): stable at all 12 points" in short.stdout


@pytest.mark.parametrize("args, message", [
    (["--ts", "0"], "--ts: must be a finite number > 0 s, got 0"),
    (["--ts", "nan"], "--ts: must be a finite number, got nan"),
    # outside the sampled model's range, refused before the sweep runs (it was judged "stable")
    (["--ts", "1e-9"], "--ts: 1e-09 is invalid: allowed >= 1e-07"),
    (["--ts", "2", "--ideal"], "--ts: 2.0 is invalid: allowed <= 1"),
    (["--delay", "9"], "--delay: 9 is invalid: allowed an integer from 0 to 8 samples"),
    (["--discretization", "euler"], "--discretization"),
])
def test_sweep_s_drive_options_refuse_bad_values_in_one_line(args, message):
    r = run_main("sweep", "--points", "5", *args)
    assert r.returncode == 2 and r.stdout == ""
    assert len(r.stderr.strip().splitlines()) == 1 and message in r.stderr, r.stderr


def test_sweep_on_the_drive_says_what_was_judged_and_what_may_help(tmp_path):
    # no point with a design: nothing is claimed stable
    none = run("sweep", "--points", "12", "--k-env", "1e5:1e6", "--xi", "0.3", "--eta", "5", "--objective", "paper")
    assert none.exit_code == 1 and "not judged, no point judged has a design" in none.stdout
    # some without a design: counted apart
    some = run("sweep", "--points", "12", "--k-env", "10:1e6", "--xi", "0.5", "--eta", "0.5", "--objective", "paper")
    assert some.exit_code == 1 and re.search(r"stable at all \d+ points with a design \(\d+ without\)", some.stdout)
    # Table I's stiff designs near 1e6 N/m: no floor of 0.5-0.9 lets the drive run them (rfob design says
    # so there), so the hint claims no raise, it says what rfob design tries
    stiff = run("sweep", "--env", "stiff", "--points", "25")
    assert stiff.exit_code == 1 and "tries damping floors of 0.5-0.9 (--min-damping not given)" in stiff.stdout
    design = run("design", "--env", "stiff", "--k-env", "1e6")
    assert design.exit_code == 1 and "no damping floor of 0.5-0.9 (--min-damping) gives a design" in design.stdout
    # g_v Ts >= pi: no floor helps, said
    nyquist = run("sweep", "--points", "5", "--ts", "1")
    assert nyquist.exit_code == 1 and "g_v Ts = 1e+03 >= pi: no damping floor helps" in nyquist.stdout
    # a floor from --config counts as given: a higher one may help; 0.9 or more: not suggested
    cfg = tmp_path / "floor.toml"
    cfg.write_text("min-damping = 0.45\n")
    given = run(*_SWEEP_ON_DRIVE, "--config", str(cfg))
    assert given.exit_code == 1 and "(a higher --min-damping, a shorter --ts" in given.stdout
    high = run(*_SWEEP_ON_DRIVE, "--min-damping", "0.95")
    assert "--min-damping," not in high.stdout
