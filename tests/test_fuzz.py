"""Fuzz every command's options and input files (hypothesis, in-process).

Each example runs the console-script entry point (``rfob_cli.cli.app.main``,
so usage errors take the one-line path of the real ``rfob``) in this process
with stdout and stderr captured, output files in a fresh temporary
directory, and asserts the contract of every command:

* the exit code is 0, 1 or 2 and nothing else escapes (no exception);
* no traceback in the output;
* exit 2 prints exactly one line on stderr, ``rfob: error: ...``, nothing on stdout;
* with ``--json`` and exit 0 or 1, stdout is one strict JSON document (no
  NaN or Infinity: ``json.loads`` with ``parse_constant`` raising);
* on exit 2 no file is left in the output directory (no target, no temporary).

Option values mix valid numbers, edge numbers (0, -0, nan, inf, 1e308,
1e-320, huge integers), empty and garbage strings and ``a:b`` ranges; the
options that size a run (``--duration``, ``--runs``, ``--points``, ...) take
small valid values or invalid ones only, so each example is quick.  File
contents (config TOML, design JSON, profile and log CSV) are mutations of
valid files.  The budget is small and, under CI, derandomised (conftest.py).
"""

import contextlib
import io
import json
import os
import sys
import tempfile
from pathlib import Path
from unittest import mock

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import importlib

cli = importlib.import_module("rfob_cli.cli.app")  # the module (rfob_cli.cli.app is also the Typer app)

FUZZ = settings(max_examples=int(os.environ.get("RFOB_FUZZ_EXAMPLES", "20")), deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

EDGE_NUMBERS = ["0", "-0", "0.0", "nan", "-nan", "NaN", "inf", "-inf", "Infinity", "1e308", "-1e308", "1e309",
                "1e-320", "-1e-320", "5e-324", str(10 ** 40), str(-(10 ** 40)), str(10 ** 400), "1", "-1", "2",
                "0.5", "0.001", "1e-9", "1e9", "1000", "1e3", "1_000", "0x10", "1e", "--1", ".", "1,5"]
GARBAGE = ["", " ", "abc", "none", "null", "true", "\x1b[31m", "é", "١", "1 2", "1e3:1e5", "1:", ":", "a:b",
           "0:0", "1e5:1e3", "nan:1", "1:inf", "-1:1", "1:2:3", "10:1e6"]
numbers = st.one_of(
    st.sampled_from(EDGE_NUMBERS),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-(10 ** 30), max_value=10 ** 30).map(str),
)
ranges = st.tuples(numbers, numbers).map(":".join)
values = st.one_of(numbers, ranges, st.sampled_from(GARBAGE),
                  st.text(alphabet=st.characters(blacklist_characters="\x00"), max_size=8))

CHOICES = {
    "--env": ["damping", "stiff", "stiff-damping"],
    "--objective": ["fast", "paper", "settling-time", "bandwidth"],
    "--discretization": ["zoh", "tustin", "forward", "backward", "zoh:tustin"],
    "--reference": ["step", "ramp", "square", "profile"],
    "--contact": ["unilateral", "bilateral"],
    "--format": ["c", "python", "markdown", "text", "json"],
    "--scenario": ["horizontal", "vertical"],
    "--vary": ["beta", "alpha", "g_dob", "c_f", "mass", "k_env", "d_env", "gv"],
    "--projection": ["on", "off", "true", "false"],
    "--current-hold": ["sampled", "zoh"],
    "--require": ["stability", "stability_gv", "stability_sampled", "(5)", "(35)"],
    "--time-unit": ["s", "ms", "us"],
    "--position-unit": ["m", "mm", "um", "counts"],
    "--current-unit": ["A", "mA"],
    "--force-unit": ["N", "mN"],
}
choice_values = {opt: st.one_of(st.sampled_from(vals), values) for opt, vals in CHOICES.items()}

# options that size the run: small valid values or invalid ones, never a large valid one
SIZE_VALID = {
    "--duration": ["0.02", "0.05", "0.1"], "--runs": ["1", "2", "3"], "--points": ["1", "2", "7", "30"],
    "--substeps": ["1", "3", "10"], "--ts": ["1e-4", "2e-4", "5e-4", "1e-3"], "--gap": ["0", "1e-4", "1e-3"],
    "--delay": ["0", "1", "2"], "--precision": ["3", "10", "17"],
}
SIZE_INVALID = ["0", "-0", "-1", "nan", "inf", "-inf", "1e308", "1e-320", str(10 ** 40), "", "abc", "1:2", "0.5e"]
size_values = {opt: st.sampled_from(valid + SIZE_INVALID) for opt, valid in SIZE_VALID.items()}

# every run starts from these (the fuzzed options come after and override them)
BASE = {"simulate": ["--duration", "0.05"], "adapt": ["--duration", "0.3"], "stability": ["--points", "5"],
        "sweep": ["--points", "10"]}
OUTPUTS = {"--csv": "out.csv", "--out": "out.dat"}
SKIPPED = {"--plot", "--scheduler", "--help", "--version"}  # matplotlib (slow), a network connection
INPUT_FILES = {"--config", "--design", "--design-file", "--profile"}


def _commands():
    import typer.main

    group = typer.main.get_command(cli.app)
    table = {}
    for name, command in group.commands.items():
        opts, flags = [], []
        for p in command.params:
            if not p.opts or not p.opts[0].startswith("--") or p.opts[0] in SKIPPED:
                continue
            (flags if getattr(p, "is_flag", False) else opts).append(p.opts[0])
        table[name] = (opts, flags)
    return table


COMMANDS = _commands()


# ---------------------------------------------------------------- running one command


def invoke(argv, cwd):
    """``rfob ARGV`` in this process, in ``cwd``: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    code = None
    with mock.patch.object(cli, "_install_signal_handlers", lambda: None), \
            mock.patch.object(sys, "argv", ["rfob", *argv]), \
            contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        os.chdir(cwd)
        try:
            cli.main()
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        finally:
            os.chdir(here)
    return code, out.getvalue(), err.getvalue()


def _no_constant(name):
    raise ValueError(f"non-standard JSON constant {name}")


def check_contract(argv, cwd, before):
    code, out, err = invoke(argv, cwd)
    context = f"rfob {' '.join(map(repr, argv))}\nexit {code}\nstdout: {out[-2000:]!r}\nstderr: {err[-2000:]!r}"
    assert code in (0, 1, 2), context
    assert "Traceback" not in out and "Traceback" not in err, context
    if code == 2:
        assert out == "", context
        assert err.endswith("\n") and err.count("\n") == 1 and err.startswith("rfob: error: "), context
        left = sorted(set(os.listdir(cwd)) - before)
        assert left == [], f"files left on failure: {left}\n{context}"
    elif "--json" in argv:
        json.loads(out, parse_constant=_no_constant)
    return code, out, err


@st.composite
def command_lines(draw, command):
    opts, flags = COMMANDS[command]
    argv = [command, *BASE.get(command, [])]
    chosen = draw(st.lists(st.sampled_from(opts), max_size=4, unique=True)) if opts else []
    for opt in chosen:
        if opt in INPUT_FILES:
            continue  # the file tests below
        if opt in OUTPUTS:
            argv += [opt, OUTPUTS[opt]]
        elif opt in size_values:
            argv += [opt, draw(size_values[opt])]
        else:
            argv += [opt, draw(choice_values.get(opt, values))]
    argv += draw(st.lists(st.sampled_from(flags), max_size=2, unique=True)) if flags else []
    if command == "identify":
        argv.insert(1, "log.csv")
    return argv


def _run_in_tmp(argv, files=None):
    with tempfile.TemporaryDirectory() as tmp:
        for name, text in (files or {}).items():
            Path(tmp, name).write_text(text, encoding="utf-8", errors="surrogateescape")
        return check_contract(argv, tmp, set(os.listdir(tmp)))


# ---------------------------------------------------------------- valid inputs to mutate


def _valid_log(rows=600):
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from helpers import synthetic_log

    t, x, cur, contact, f_load = synthetic_log(t_free=0.03, t_contact=0.03)
    lines = ["t,x,current,phase,force"]
    for row in zip(t.tolist()[:rows], x.tolist(), cur.tolist(), contact.tolist(), f_load.tolist()):
        lines.append(f"{row[0]!r},{row[1]!r},{row[2]!r},{'contact' if row[3] else 'free'},{row[4]!r}")
    return "\n".join(lines) + "\n"


def _valid_design():
    with tempfile.TemporaryDirectory() as tmp:
        code, out, _ = invoke(["design", "--json"], tmp)
    assert code == 0
    return json.loads(out)


VALID_LOG = _valid_log()
VALID_DESIGN = _valid_design()
VALID_PROFILE = "t,F_ref\n0,0\n0.01,1\n0.03,1\n0.04,0.5\n"


@pytest.mark.parametrize("command", sorted(COMMANDS))
@FUZZ
@given(data=st.data())
def test_options(command, data):
    argv = data.draw(command_lines(command))
    _run_in_tmp(argv, {"log.csv": VALID_LOG} if command == "identify" else None)


# ---------------------------------------------------------------- file contents

CONFIG_KEYS = ["env", "mass", "thrust", "gv", "k-env", "d-env", "k_env", "alpha", "xi", "eta", "gamma", "objective",
               "min-damping", "settling-time", "bandwidth", "ts", "delay", "discretization", "schema_version",
               "unknown", "c-f", "beta", "g-dob"]
toml_values = st.one_of(
    numbers.filter(lambda s: s.strip() != ""),
    st.sampled_from(["nan", "+inf", "-inf", "1e308", "1e-320", str(10 ** 30), str(10 ** 400), "true", "[]",
                     "[1, 2]", "{}", "'stiff'", '"damping"', '"fast"', '"x"', "1979-05-27", "", "= 1"]),
    st.text(max_size=6).map(json.dumps),
)
config_files = st.one_of(
    st.lists(st.tuples(st.sampled_from(CONFIG_KEYS), toml_values), max_size=5).map(
        lambda kv: "".join(f"{k} = {v}\n" for k, v in kv)),
    st.text(max_size=60),
)


@pytest.mark.parametrize("command", ["design", "check-bounds", "simulate", "export"])
@FUZZ
@given(text=config_files)
def test_config_contents(command, text):
    argv = [command, "--config", "cfg.toml", *BASE.get(command, [])]
    if command == "export":
        argv += ["--out", "out.dat"]
    elif command == "check-bounds":
        argv += ["--c-f", "2.29", "--alpha-g", "342.9"]
    _run_in_tmp([*argv, "--json"] if command != "export" else argv, {"cfg.toml": text})


def _leaves(doc, path=()):
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _leaves(v, (*path, i))
    yield path


json_leaf = st.one_of(st.none(), st.booleans(), st.integers(min_value=-(10 ** 400), max_value=10 ** 400),
                      st.floats(allow_nan=False, allow_infinity=False), st.sampled_from([0, -0.0, 1e308, 5e-324]),
                      st.text(max_size=6), st.just([]), st.just({}))
DESIGN_PATHS = list(_leaves(VALID_DESIGN))


@st.composite
def design_files(draw):
    doc = json.loads(json.dumps(VALID_DESIGN))
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(DESIGN_PATHS))
        if not path:
            continue
        parent = doc
        try:
            for key in path[:-1]:
                parent = parent[key]
            if draw(st.booleans()) and isinstance(parent, dict):
                parent.pop(path[-1], None)
            else:
                parent[path[-1]] = draw(json_leaf)
        except (KeyError, IndexError, TypeError):
            continue
    text = json.dumps(doc)
    special = draw(st.sampled_from(["", "nan", "inf", "cut", "big"]))
    if special == "nan":
        text = text.replace("0.", "NaN, \"x\": 0.", 1)
    elif special == "inf":
        text = text.replace(": 1", ": Infinity", 1)
    elif special == "cut":
        text = text[: draw(st.integers(0, len(text)))]
    elif special == "big":
        text = text.replace(": 1", ": 1" + "0" * 400, 1)
    return text


@pytest.mark.parametrize("command", ["simulate", "export"])
@FUZZ
@given(text=design_files())
def test_design_file_contents(command, text):
    argv = [command, "--design", "d.json", *BASE.get(command, [])]
    argv += ["--out", "out.dat"] if command == "export" else ["--json", "--csv", "out.csv"]
    _run_in_tmp(argv, {"d.json": text})


CSV_CELLS = st.one_of(numbers, st.sampled_from(["", "free", "contact", "x", "1;2", '"', "#"]))


@st.composite
def csv_files(draw, valid):
    lines = valid.splitlines()
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(lines) - 1))
        cells = lines[i].split(",")
        how = draw(st.sampled_from(["cell", "drop", "add", "line", "cut"]))
        if how == "cell":
            cells[draw(st.integers(0, len(cells) - 1))] = draw(CSV_CELLS)
            lines[i] = ",".join(cells)
        elif how == "drop" and len(cells) > 1:
            lines[i] = ",".join(cells[:-1])
        elif how == "add":
            lines[i] = lines[i] + "," + draw(CSV_CELLS)
        elif how == "line":
            lines[i] = draw(st.text(max_size=20))
        else:
            lines = lines[: i + 1]
    return "\n".join(lines) + draw(st.sampled_from(["\n", "", "\r\n"]))


@FUZZ
@given(text=csv_files(VALID_LOG))
def test_log_contents(text):
    _run_in_tmp(["identify", "log.csv", "--thrust", "0.5", "--nominal-mass", "0.025", "--json", "--csv", "out.csv"],
                {"log.csv": text})


@FUZZ
@given(text=csv_files(VALID_PROFILE))
def test_profile_contents(text):
    _run_in_tmp(["simulate", "--profile", "p.csv", "--duration", "0.05", "--json", "--csv", "out.csv"],
                {"p.csv": text})
