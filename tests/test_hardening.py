"""Bad files and bad output targets end in one clear error (exit 2), never a traceback.

Config and design files: a size limit, numbers and nesting that the parsers
cannot handle, and every value checked by the rules of its flag with the
file and key named.  Output targets: directories, links, devices.  The kernel
loads only the shared object shipped in the package.
"""

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import cli as run
from helpers import one_error as _one_error


# ---------------------------------------------------------------- config files


@pytest.mark.parametrize("text, pattern", [pytest.param(t, p, id=t[:24]) for t, p in [
    ("mass = " + "9" * 309, r"--config: key 'mass' in .*c\.toml is too large to be a number \(an integer of 309 digits\)"),
    ("mass = " + "9" * 5000, r"c\.toml is not valid TOML: an integer has more than 4300 digits"),
    ("mass = " + "[" * 5000 + "]" * 5000, r"c\.toml is not valid TOML: arrays or tables nested too deeply"),
    ("mass = " + "{a = " * 3000 + "1" + "}" * 3000, r"nested too deeply"),
    ("mass = {a = 1}", r"key 'mass' in .*c\.toml must be a number, got a table"),
    ("mass = 1e9", r"^rfob: error: --config: key 'mass' in .*c\.toml: must be in \[0.0001, 10000\] kg"),
    ("mass = nan", r"--config: key 'mass' in .*c\.toml: must be a finite number, got nan"),
    ("gv = 1e400", r"--config: key 'gv' in .*c\.toml: must be a finite number, got inf"),
    ("xi = 0.9", r"--config: key 'xi' in .*c\.toml: no eta > 0 meets \(35\)"),
    ('env = "damping"\nk-env = 5', r"--config: key 'k-env' in .*c\.toml: the damping environment .* has no stiffness"),
    ('env = "stiff"\nd_env = 5', r"--config: key 'd_env' in .*c\.toml: the stiff environment .* has no damping"),
]])
def test_bad_config_values_name_the_file_and_key(tmp_path, text, pattern):
    f = tmp_path / "c.toml"
    f.write_text(text)
    _one_error(run("design", "--config", f), pattern)


def test_a_flag_over_a_config_value_is_blamed_as_the_flag(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("mass = 0.03\nk-env = 6000\n")
    _one_error(run("design", "--config", f, "--mass", "1e9"), r"^rfob: error: --mass: must be in")
    # the file's stiffness with the flag's damping model: the file's key is the term that is not there
    _one_error(run("design", "--config", f, "--env", "damping"), r"--config: key 'k-env' in .*c\.toml: the damping")


def test_config_value_checked_in_simulate_and_check_bounds_too(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("c-f = 1e30\n")
    _one_error(run("check-bounds", "--config", f, "--g-dob", "100"), r"--config: key 'c-f' in .*c\.toml: must be in")
    f.write_text("gv = -3\n")
    _one_error(run("simulate", "--config", f, "--duration", "0.05"), r"--config: key 'gv' in .*c\.toml: must be")


@pytest.mark.parametrize("source", ["/dev/zero", "big"])
def test_config_size_is_limited(tmp_path, source):
    if source == "big":
        source = tmp_path / "big.toml"
        source.write_text("# padding\n" * 200_000)  # 2 MB of comments: valid TOML, too large
    elif not Path(source).exists():
        pytest.skip("no /dev/zero")
    start = time.perf_counter()
    _one_error(run("design", "--config", source), r"--config .*: larger than 1 MiB")
    assert time.perf_counter() - start < 5.0


def test_config_that_is_a_directory(tmp_path):
    _one_error(run("design", "--config", tmp_path), r"--config .*: cannot read: Is a directory")


# ---------------------------------------------------------------- design files


def _design_doc(tmp_path, **changes):
    result = run("design", "--json")
    doc = json.loads(result.stdout)
    doc.update(changes)
    f = tmp_path / "d.json"
    f.write_text(json.dumps(doc))
    return f


@pytest.mark.parametrize("changes, pattern", [
    ({"schema_version": 99}, r"--design .*d\.json: schema_version 99 is not one this rfob reads \(1 or 2\)"),
    ({"schema_version": None}, r"schema_version None is not one this rfob reads \(1 or 2\)"),
    ({"kind": "sweep"}, r"not written by `rfob design --json`"),
])
def test_design_file_kind_and_version_checked(tmp_path, changes, pattern):
    f = _design_doc(tmp_path, **changes)
    for command in (["simulate", "--duration", "0.05"], ["export"]):
        _one_error(run(*command, "--design", f), pattern)


def test_design_file_without_a_version(tmp_path):
    f = _design_doc(tmp_path)
    doc = json.loads(f.read_text())
    del doc["schema_version"]
    f.write_text(json.dumps(doc))
    _one_error(run("simulate", "--design", f), r"no schema_version; this rfob reads .* schema_version 1 or 2")


def test_design_file_sample_time_is_checked_as_the_file_s(tmp_path):
    f = _design_doc(tmp_path)
    doc = json.loads(f.read_text())
    doc["loop"]["sample_time_s"] = 5.0
    f.write_text(json.dumps(doc))
    _one_error(run("simulate", "--design", f, "--duration", "10"),
               r"--design .*d\.json: loop: field sample_time_s 5.0 is invalid: allowed <= 1")


# ---------------------------------------------------------------- output targets


@pytest.mark.parametrize("name", ["out/", "existing/", "existing"])
def test_csv_onto_a_directory_is_refused_before_the_run(tmp_path, monkeypatch, name):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "existing").mkdir()
    start = time.perf_counter()
    result = run("simulate", "--duration", "200", "--csv", name)  # refused before 2e6 samples are run
    assert result.exit_code == 2 and "directory" in result.output, result.output
    assert time.perf_counter() - start < 5.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["existing"]
    assert list((tmp_path / "existing").iterdir()) == []


def test_csv_through_a_symlink_keeps_the_link_and_the_mode(tmp_path):
    real = tmp_path / "real.csv"
    real.write_text("old\n")
    real.chmod(0o600)
    link = tmp_path / "link.csv"
    link.symlink_to(real.name)
    result = run("sweep", "--k-env", "1000:10000", "--points", "5", "--csv", link)
    assert result.exit_code in (0, 1), result.output
    assert link.is_symlink()
    assert real.read_text().startswith("k_env") or "," in real.read_text().splitlines()[0]
    assert len(real.read_text().splitlines()) == 6
    assert (real.stat().st_mode & 0o777) == 0o600
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.csv", "real.csv"]


def test_control_characters_in_file_names_are_escaped(tmp_path):
    name = tmp_path / "a\x1b[2Jb\n.toml"
    line = _one_error(run("design", "--config", name), r"cannot read")
    assert "\x1b" not in line and "\\x1b[2Jb\\n.toml" in line
    result = run("simulate", "--duration", "0.05", "--csv", tmp_path / "no\x07dir" / "x.csv")
    assert result.exit_code == 2 and "\x07" not in result.output and "\\x07" in result.output


# ---------------------------------------------------------------- the simulation kernel


def test_kernel_loads_only_the_shipped_library(tmp_path):
    from rfob_cli.simulation import kernel

    shipped = kernel.kernel_path()
    if shipped is None:
        pytest.skip("C kernel not compiled")
    other = tmp_path / "other.so"
    other.write_bytes(shipped.read_bytes())  # a loadable library elsewhere
    env = dict(os.environ, RFOB_SIMKERNEL=str(other))
    code = "from rfob_cli.simulation import kernel; print(kernel.kernel_path())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert Path(out.stdout.strip()) == shipped


# ---------------------------------------------------------------- memory and work bounded up front

@pytest.mark.parametrize("args, message", [
    (["simulate", "--duration", "10000", "--csv", "out.csv", "--plot", "out.png"],  # --csv alone streams
     r"^rfob: error: --plot: needs the run's traces in memory: 1e\+08 samples \(Ts = 0\.0001 s\) need about "
     r"14\.4 GB in memory, over the budget of 450 MB \(at most 3\.12e\+06, --duration 312\.5 s\)"),
    (["sweep", "--points", "10000000", "--csv", "out.csv", "--json"],  # --csv alone streams
     r"^rfob: error: --points: 1e\+07 points of a sweep need about 4\.4 GB in memory, over the budget of 450 MB"),
    (["sweep", "--points", "3000000", "--objective", "paper", "--json"],
     r"^rfob: error: --points: 3e\+06 points of a sweep need about 540 MB in memory"),
    (["simulate", "--duration", "20", "--substeps", "100000"],
     r"^rfob: error: --substeps: 2e\+10 plant sub-steps \(samples x sub-steps\) is over the limit of 1e\+10"),
    (["simulate", "--runs", "10000000", "--duration", "2"],
     r"^rfob: error: --runs: 2e\+12 plant sub-steps \(runs x samples x sub-steps\) is over the limit of 1e\+12"),
])
def test_memory_and_work_over_budget_are_refused_up_front(tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    r = run(*args)
    assert r.exit_code == 2 and r.stdout == ""
    assert re.match(message, r.stderr.strip()) and r.stderr.count("\n") == 1, r.stderr
    assert list(tmp_path.iterdir()) == []  # refused before anything was written


def test_the_largest_sweep_within_the_budget_is_accepted():
    from rfob_cli.errors import ParameterError
    from rfob_cli.loop.validation import MEMORY_BUDGET_BYTES, within_memory
    from rfob_cli.synthesis.sweep import BYTES_PER_POINT

    within_memory("values", "points of a sweep", 1_000_000, BYTES_PER_POINT)  # the default objective at 1e6
    with pytest.raises(ParameterError, match=r"^values: 1\.02e\+06 points of a sweep need about 450 MB in memory, over the budget of 450 MB"):
        within_memory("values", "points of a sweep", MEMORY_BUDGET_BYTES // BYTES_PER_POINT + 1, BYTES_PER_POINT)


# ---------------------------------------------------------------- one range for a loop's numbers

# --beta and --g-rfob name an RFOB of the loop in every command that takes them; each refuses a value
# outside the range rfob's numerics are tested on (simulate and export took any positive number: issue
# 12, `simulate --beta 1e308` "validated")
@pytest.mark.parametrize("command", [
    ["check-bounds", "--alpha-g", "499.1", "--c-f", "2.1"],
    ["simulate", "--duration", "0.05"],
    ["export", "--format", "json", "--alpha-g", "499.1", "--c-f", "2.1"],
])
@pytest.mark.parametrize("option, value, allowed", [
    ("--beta", "1e308", r"\[0\.001, 1000\]"), ("--beta", "1e4", r"\[0\.001, 1000\]"),
    ("--g-rfob", "1e11", r"\[1e-06, 1e\+10\] rad/s"),
])
def test_loop_options_have_one_range_in_every_command(tmp_path, monkeypatch, command, option, value, allowed):
    monkeypatch.chdir(tmp_path)
    r = run(*command, option, value)
    assert r.exit_code == 2, r.output
    _one_error(r, rf"^rfob: error: {option}: must be in {allowed}")
