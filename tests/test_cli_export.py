"""``rfob export`` and the implementation options of ``rfob simulate`` (CliRunner and one real process)."""

import json
import os
import shutil
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from rfob_cli.cli.app import app

runner = CliRunner()


def run(*args):
    return runner.invoke(app, list(args))


def test_help_lists_the_options():
    r = run("export", "--help")
    assert r.exit_code == 0
    for opt in ("--format", "--out", "--ts", "--delay", "--discretization", "--precision", "--design", "--c-f"):
        assert opt in r.stdout


def test_json_to_stdout_is_the_document():
    r = run("export", "--discretization", "dob=tustin", "--delay", "1")
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["kind"] == "export" and doc["ok"] is True and doc["reasons"] == []
    assert doc["loop"]["dob_discretization"] == "tustin" and doc["loop"]["rfob_discretization"] == "zoh"
    assert doc["result"]["delay_samples"] == 1 and doc["result"]["sampled_loop"]["stable"] is True
    co = doc["result"]["coefficients"]
    assert co["dob"]["b0"] > 0 and co["rfob"]["b0"] == 0
    assert [s["step"] for s in doc["result"]["update_law"]][:2] == ["measure", "velocity"]


def test_python_and_markdown_to_stdout():
    r = run("export", "--format", "python")
    assert r.exit_code == 0 and r.stdout.startswith('"""DOB/RFOB force controller')
    compile(r.stdout, "rfob_ctrl.py", "exec")
    r = run("export", "--format", "markdown", "--ts", "5e-4")
    assert r.exit_code == 0 and "## Sampled closed loop" in r.stdout and "Ts = 0.0005 s" in r.stdout


def test_c_to_a_directory(tmp_path):
    r = run("export", "--format", "c", "--out", str(tmp_path))
    assert r.exit_code == 0, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rfob_ctrl.c", "rfob_ctrl.h"]
    assert "sampled closed loop (ZOH plant, delay 0 samples): stable" in r.stdout and "wrote" in r.stdout


def test_design_file_and_loop_given_directly(tmp_path):
    design = tmp_path / "d.json"
    design.write_text(run("design", "--env", "stiff", "--json").stdout)
    a = json.loads(run("export", "--design", str(design)).stdout)
    assert a["loop"]["env"] == "stiff"
    b = json.loads(run("export", "--alpha-g", "342.9", "--c-f", "2.2901").stdout)
    assert b["loop"]["alpha_g_rad_s"] == 342.9 and b["loop"]["c_f_per_kg"] == 2.2901


def test_refused_export_exits_1_and_writes_nothing(tmp_path):
    args = ["--mass", "0.35", "--thrust", "12", "--gv", "2000", "--k-env", "800", "--d-env", "15",
            "--ts", "1.2e-3", "--objective", "paper"]
    r = run("export", "--format", "c", "--out", str(tmp_path), "--discretization", "forward-euler", *args)
    assert r.exit_code == 1
    assert "export refused" in r.stderr and "forward Euler needs g_v Ts < 2" in r.stderr
    assert list(tmp_path.iterdir()) == []
    # zoh at the same Ts is exported, with its thin margins as warnings (in the summary with --out,
    # on stderr when stdout holds the file)
    r = run("export", "--format", "c", "--out", str(tmp_path), *args)
    assert r.exit_code == 0 and "warning: " in r.stdout and "phase margin 28.8 deg < 30" in r.stdout
    r = run("export", "--format", "python", *args)
    assert r.exit_code == 0 and "rfob: warning: " in r.stderr and "phase margin 28.8 deg < 30" in r.stderr
    # JSON still reports the refused verdict as a document
    r = run("export", "--discretization", "forward-euler", *args)
    doc = json.loads(r.stdout)
    assert r.exit_code == 1 and doc["ok"] is False and doc["reasons"]


def test_design_file_with_a_bad_implementation_is_exit_2(tmp_path):
    doc = json.loads(run("design", "--json").stdout)
    for value in (float("nan"), 1e400, 2.5, "1", 9):
        doc["loop"]["delay_samples"] = value
        path = tmp_path / "d.json"
        path.write_text(json.dumps(doc).replace("NaN", "NaN").replace("Infinity", "1e400"))
        r = run("export", "--design", str(path))
        assert r.exit_code == 2 and "delay_samples" in r.stderr and "Traceback" not in r.stderr, (value, r.stderr)
    doc["loop"]["delay_samples"] = 0
    doc["loop"]["dob_discretization"] = "matched"
    path.write_text(json.dumps(doc))
    r = run("export", "--design", str(path))
    assert r.exit_code == 2 and "dob_discretization" in r.stderr


def test_coulomb_model_that_destabilises_the_loop_is_refused():
    # 1 N against v_s = 1 mm/s is a 1000 N s/m slope at rest: the sampled loop is unstable there
    r = run("export", "--coulomb-hat", "1.0", "--objective", "paper")
    assert r.exit_code == 1 and "is unstable: spectral radius 1.09" in r.stderr
    assert run("export", "--coulomb-hat", "0.01", "--objective", "paper").exit_code == 0


def test_no_phase_warning_below_a_plant_resonance():
    # undamped stiff environment: |L| is infinite at sqrt(K/M); the crossover below it needs lead, not lag,
    # to reach -1, so only the lag margin (77.5 deg) is judged
    r = run("export", "--env", "stiff", "--mass", "0.35", "--thrust", "12", "--gv", "2000", "--k-env", "3e4",
            "--eta", "1", "--objective", "paper")
    assert r.exit_code == 0 and r.stderr == ""
    m = json.loads(r.stdout)["result"]["sampled_loop"]["margins"]
    assert round(m["phase_margin_deg"], 1) == -74.5 and round(m["lag_margin_deg"], 1) == 77.5


def test_unstable_sampled_loop_is_a_finding():
    r = run("export", "--ts", "5e-4", "--delay", "3", "--objective", "paper")
    assert r.exit_code == 1 and "sampled closed loop (Ts = 0.0005 s, delay 3) is unstable" in r.stderr


@pytest.mark.parametrize("args, pattern", [
    (["--ts", "4e-3"], "--ts: 0.004 is invalid: g_v = 1000 rad/s is at or above the Nyquist frequency"),
    (["--ts", "-1"], "--ts: must be a finite number > 0 s, got -1"),
    (["--ts", "nan"], "--ts: must be a finite number, got nan"),
    (["--discretization", "matched"], "--discretization: 'matched' is invalid"),
    (["--discretization", "dob=tustin,dob=zoh"], "(each filter once)"),
    (["--format", "cobol"], "--format: 'cobol' is invalid: allowed one of json, c, python, markdown"),
    (["--precision", "float16"], "--precision: 'float16' is invalid"),
    (["--delay", "9"], "--delay: 9 is invalid: allowed an integer from 0 to 8"),
    (["--delay", "-1"], "--delay: -1 is invalid"),
    (["--format", "c"], "--format c writes two files"),
    (["--out", "/nonexistent/dir"], "--out: /nonexistent/dir is not an existing directory"),
    (["--xi", "0.5", "--c-f", "2", "--alpha-g", "300"], "--c-f: a loop given directly has no xi"),
    (["--g-dob", "300"], "add --c-f"),
    (["--current-limit", "0"], "--current-limit: must be a finite number > 0 A"),
    (["--coulomb-hat", "-1"], "--coulomb-hat: -1.0 is invalid"),
    (["--ts", "1e-300"], "--ts: 1e-300 is invalid: allowed >= 1e-07"),
    (["--viscous-hat", "1e308"], "--viscous-hat: 1e+308 is invalid: allowed <= 1e+09"),
    (["--precision", "float32", "--current-limit", "1e39"], "--current-limit: 1e+39 is invalid: allowed <= 1e+30"),
    (["--g-rfob", "1e9"], "the sample time 0.0001 is invalid: g_RFOB = 1e+09 rad/s is at or above the Nyquist"),
    (["--g-rfob", "1e-6", "--ts", "1e-4"], "g_RFOB Ts = 1e-10 is below 1e-09"),
])
def test_bad_input_one_line_exit_2(args, pattern):
    r = run("export", *args)
    assert r.exit_code == 2, r.stdout
    assert pattern in r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert r.stdout == ""


def test_unwritable_out_is_exit_2(unwritable_dir):
    before = set(unwritable_dir.iterdir())
    r = run("export", "--format", "c", "--out", str(unwritable_dir))
    assert r.exit_code == 2 and "cannot write in" in r.stderr and r.stderr.count("\n") == 1
    assert not {p for p in unwritable_dir.iterdir() if p.name.startswith((".rfob_ctrl", "rfob_ctrl"))} - before


def test_a_failed_write_leaves_no_temporary_and_no_partial_set(tmp_path, monkeypatch):
    # a write that fails while staging touches no target; a rename that fails (here the second, of the
    # .c file) leaves no temporary file behind and is reported as bad output (exit 2)
    from rfob_cli.io import files

    real = os.replace
    calls = []

    def failing(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real(src, dst)

    (tmp_path / "rfob_ctrl.h").write_text("old header")
    monkeypatch.setattr(files.os, "replace", failing)
    r = run("export", "--format", "c", "--out", str(tmp_path))
    assert r.exit_code == 2 and "No space left on device" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rfob_ctrl.h"]  # no temporary file is left
    # a failure while writing the second temporary file leaves both targets as they were
    monkeypatch.setattr(files.os, "replace", real)
    calls.clear()
    real_fsync = os.fsync

    def failing_fsync(fd):
        calls.append(fd)
        if len(calls) == 2:
            raise OSError(5, "Input/output error")
        return real_fsync(fd)

    (tmp_path / "rfob_ctrl.h").write_text("old header")
    monkeypatch.setattr(files.os, "fsync", failing_fsync)
    r = run("export", "--format", "c", "--out", str(tmp_path))
    assert r.exit_code == 2 and "Input/output error" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rfob_ctrl.h"]
    assert (tmp_path / "rfob_ctrl.h").read_text() == "old header"


def test_simulate_takes_the_implementation_options():
    r = run("simulate", "--duration", "0.2", "--discretization", "tustin", "--delay", "1", "--json")
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["loop"]["velocity_discretization"] == "tustin" and doc["loop"]["delay_samples"] == 1
    r = run("simulate", "--discretization", "bogus")
    assert r.exit_code == 2 and "--discretization: 'bogus' is invalid" in r.stderr


@pytest.mark.skipif(shutil.which("rfob") is None, reason="the rfob script is not installed")
def test_installed_script_exports(tmp_path):
    proc = subprocess.run(["rfob", "export", "--format", "c", "--out", str(tmp_path), "--ts", "5e-4"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "rfob_ctrl.c").read_text().count("rfob_ctrl_step") >= 1
