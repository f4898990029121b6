"""Golden outputs: every command's JSON and CSV equal those of commit 311ccd9.

The fixtures in ``tests/golden/v1`` were written by ``tests/golden/capture.py``
before the restructuring (schema version 1).  Each case is run again with the
installed ``rfob``; the version-1 document is mapped onto the version-2
layout by the renames listed below (the envelope's ``ok``/``reasons``/
``loop``/``result``, unit-suffixed loop fields) and every value is compared:
numbers to ``rtol = 1e-9`` (``atol = 1e-12``), everything else exactly.  A
value the mapping drops is listed in ``DROPPED`` with the reason.
"""

import csv
import io
import json
import math
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

GOLDEN = Path(__file__).parent / "golden"
sys.path.insert(0, str(GOLDEN))
from cases import CASES, write_log  # noqa: E402
from capture import thin_csv  # noqa: E402

RTOL, ATOL = 1e-9, 1e-12
# identify, and adapt (which identifies on line), sum a log's products in the order the platform's BLAS
# and numpy's SIMD kernels choose: on another x86 machine (AMD EPYC, numpy 2.4.6) identify_log's M_m
# moved by 1.1e-8 relative and adapt's by up to 3e-8.  Those kinds compare to the fast cases' 1e-6
# (FAST_RTOL), still far below any deliberate change; a repeated pole (adapt's final design, a triple
# root at -6.749 rad/s) splits by sqrt(eps) of its size, so pole parts there also to 1e-6 absolute.
PLATFORM_KINDS = {"identify", "adapt"}
PLATFORM_RTOL = 1e-6
# adapt's trace (CSV): in the vertical scenario k_clmb and F_d are nearly collinear (the velocity
# seldom reverses), and the estimates' rounding grows with that conditioning: k_clmb 1.7e-5 and F_d
# 1.5e-6 relative on that machine, every other column below 7e-9
PLATFORM_CSV_RTOL = 1e-4

# Deliberate changes since version 1, each with the check that replaces equality (path -> check(old, new)).
# The impact force is the peak true force over the whole contact phase (issue 9: the 10 ms window
# under-reported it on heavy plants), so it can only grow; its window setting is None (whole phase).
CHANGED = {
    # check-bounds also checks the loop as implemented (issue 9): failures of those checks are appended
    "reason": lambda old, new: new == old or (
        isinstance(old, str) and isinstance(new, str) and new.startswith(old + ", ")
        and set(new[len(old) + 2:].split(", ")) <= {"stability_gv", "stability_sampled"}),
    "run/impact_force_n": lambda old, new: new >= old * (1 - 1e-12),
    "settings/impact_window_s": lambda old, new: old == 0.01 and new is None,
    # issue 9: a paper design slower than the admissible best says so ("slow: ..."), and rfob design
    # warns of a fragile or unstable predicted loop (margins at the plant input): warnings appended
    # after version 1's, which are still compared one by one
    "warnings#len": lambda old, new: old <= new <= old + 3,
    "design/warnings#len": lambda old, new: old <= new <= old + 1,
    "final_design/warnings#len": lambda old, new: old <= new <= old + 1,
}

# version-1 names of the loop -> version-2 loop fields
LOOP_V1 = {
    "env": "env", "alpha_g": "alpha_g_rad_s", "alpha": "alpha", "beta": "beta",
    "g_dob": "g_dob_rad_s", "g_rfob": "g_rfob_rad_s", "nominal_mass": "nominal_mass_kg",
    "identified_mass": "identified_mass_kg", "c_f": "c_f_per_kg",
}
INPUTS_V1 = {
    "env": "env", "mass": "mass_kg", "thrust": "thrust_n_per_a", "gv": "g_v_rad_s",
    "d_env": "d_env_n_s_per_m", "k_env": "k_env_n_per_m", "alpha": "alpha", "beta": "beta",
    "g_dob": "g_dob_rad_s", "g_rfob": "g_rfob_rad_s", "c_f": "c_f_per_kg",
}
CONTROLLER_V1 = {
    "nominal_mass_kg": "nominal_mass_kg", "nominal_thrust_n_per_a": "nominal_thrust_n_per_a",
    "identified_mass_kg": "identified_mass_kg", "identified_thrust_n_per_a": "identified_thrust_n_per_a",
    "dob_cutoff_rad_s": "g_dob_rad_s", "rfob_cutoff_rad_s": "g_rfob_rad_s",
    "force_gain_per_kg": "c_f_per_kg", "velocity_cutoff_rad_s": "g_v_rad_s",
}
# where a design without a loop (none found) keeps what version 1 wrote at the top
NO_LOOP = {"loop/env": "result/inputs/env", "loop/alpha": "result/inputs/alpha", "loop/beta": "result/inputs/alpha"}
# adapt's per-run "final" block (schema 1) -> the final Loop's fields
FINAL_V1 = {"g_rad_s": "g_dob_rad_s", "force_gain_per_kg": "c_f_per_kg"}
VERDICT_V1 = {"feasible", "validated", "converged", "settled"}
DROPPED = {
    "schema_version": "1 -> 2, by design",
    "wall_time_s": "a timing",
    "source": "where the design came from: printed, no longer part of the loop",
    "check-bounds gamma, choices": "always null / empty for a check (nothing is chosen)",
    "simulate design beta, g_rfob, g_dob, c_f, gv": "the design's, before --beta/--g-rfob; "
                                                    "the loop block holds what ran (the controller's)",
}
# CSV: every column is kept; names follow CSV_V1 below; the sweep's NaN cell
# is "nan" (was empty) and its numbers have 17 significant digits (were repr).


def _flat(obj, prefix=""):
    out = {}
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.update(_flat(v, f"{prefix}/{k}" if prefix else k))
    elif isinstance(obj, list):
        out[prefix + "#len"] = len(obj)
        for i, v in enumerate(obj):
            out.update(_flat(v, f"{prefix}[{i}]"))
    else:
        out[prefix] = obj
    return out


# simulate's step metrics: python-control's stepinfo keys -> StepInfo's fields
STEP_V1 = {"RiseTime": "rise_time_s", "SettlingTime": "settling_time_s", "SettlingMin": "settling_min",
           "SettlingMax": "settling_max", "Overshoot": "overshoot_percent", "Undershoot": "undershoot_percent",
           "Peak": "peak", "PeakTime": "peak_time_s", "SteadyStateValue": "steady_state_value",
           "SteadyStateError": "steady_state_error"}


def _map_path(kind, path):
    """The version-2 path of a version-1 path (None: dropped)."""
    head, _, rest = path.partition("/")
    if head == "metrics" and path.rsplit("/", 1)[-1] in STEP_V1:
        path = path.rsplit("/", 1)[0] + "/" + STEP_V1[path.rsplit("/", 1)[-1]]
    leaf = path.rsplit("/", 1)[-1]
    if leaf.startswith("wall_time_s") or path in ("schema_version",) or leaf == "source":
        return None
    if path in ("kind", "rfob_version"):
        return path
    if path in VERDICT_V1:
        return "ok"
    if kind in ("design", "check-bounds"):
        if path == "reason":
            return "result/reason"
        if path in LOOP_V1:
            return "loop/" + LOOP_V1[path]
        if head == "inputs" and kind == "check-bounds":
            return "loop/" + INPUTS_V1[rest]
        if kind == "check-bounds" and head.split("[")[0].split("#")[0] in ("gamma", "choices"):
            return None
        return "result/" + path
    if kind == "stability":
        if head == "inputs":
            return "result/ideal_velocity" if rest == "ideal_velocity" else "loop/" + INPUTS_V1[rest]
        return "result/" + path
    if kind in ("sensitivity", "sweep"):
        return "result/" + path
    if kind in ("simulate", "simulate-batch"):
        if head.split("[")[0].split("#")[0] == "reasons":
            return None  # compared below: the reasons list moved to the envelope unchanged
        if head == "design":
            if kind == "simulate" and rest in ("beta", "g_rfob", "g_dob", "c_f", "gv", "alpha_g"):
                return None
            return "loop/" + INPUTS_V1[rest]
        if head == "controller":
            return "loop/" + CONTROLLER_V1.get(rest, rest)
        return "result/" + path
    if kind == "identify":
        if head == "design" and rest in LOOP_V1:
            return "loop/" + LOOP_V1[rest]
        return "result/" + path
    if kind == "adapt":
        if head == "final_design" and rest in LOOP_V1:
            return "loop/" + LOOP_V1[rest]
        if rest.startswith("final/"):  # each run's final loop: the adaptive one is the document's loop
            name = FINAL_V1.get(rest[len("final/"):], rest[len("final/"):])
            return "loop/" + name if head == "adaptive" else f"result/{head}/final_loop/{name}"
        return "result/" + path
    raise AssertionError(f"unknown kind {kind}")


def _equal(a, b, kind=None, path=""):
    if isinstance(a, bool) or isinstance(b, bool) or not isinstance(a, (int, float)) \
            or not isinstance(b, (int, float)):
        return a == b
    if kind in PLATFORM_KINDS:
        return math.isclose(a, b, rel_tol=PLATFORM_RTOL, abs_tol=PLATFORM_RTOL if "poles" in path else ATOL)
    return math.isclose(a, b, rel_tol=RTOL, abs_tol=ATOL)


def _untmp(text):
    return re.sub(r"/tmp/[\w.-]+", "{tmp}", text)


# The commands that design run with --objective paper: their fixtures are the paper's rules (version 1,
# before design by an objective, issue 9).  The default objective (fast) has its own fixtures,
# tests/golden/v2_fast (test_golden_fast below).
DESIGNING = {"design", "stability", "sweep", "simulate", "adapt", "export", "identify"}


def _paper(argv):
    argv = [*argv, "--objective", "paper"] if argv[0] in DESIGNING and "--c-f" not in argv else list(argv)
    # version 1 judged simulations against eq. (28); the default is now the sampled-loop model (issue 9),
    # whose own fixtures are tests/golden/v2_fast
    if argv[0] == "simulate":
        return [*argv, "--model", "eq28"]
    # version 1's design verdict was the paper's (its constraints); the default now also needs the loop
    # with g_v and the sampled loop stable (issue 9; design_very_stiff, K = 1e9, is not: exit 1 without
    # --ideal, tests/test_schemas.py and tests/test_cli.py)
    # (the sweep's too: it judges its designs on the sampled loop since then, and Table I's stiff sweep to
    # 1e6 N/m and damping sweep from 1e-3 N s/m hold designs the drive cannot run, as rfob design says there)
    return [*argv, "--ideal"] if argv[0] in ("design", "sweep") else argv


def _run(argv, tmp):
    args = [a.replace("{tmp}", tmp) for a in _paper(argv)]
    return subprocess.run(["rfob", *args], capture_output=True, text=True)


# version-1 CSV column -> the one CSV convention (names with SI units)
CSV_V1 = {
    # simulate
    "t": "t_s", "x": "position_m", "v": "velocity_m_per_s", "F_ref": "force_ref_n", "F_load": "force_load_n",
    "F_load_hat": "force_load_hat_n", "F_dis_hat": "force_dis_hat_n", "I": "current_a",
    "v_hat": "velocity_hat_m_per_s", "F_model": "force_model_n",
    # adapt
    "time_s": "t_s", "force_gain_per_kg": "c_f_per_kg",
    # sweep
    "k_env": "k_env_n_per_m", "d_env": "d_env_n_s_per_m", "alpha_g": "alpha_g_rad_s", "g_dob": "g_dob_rad_s",
    "c_f": "c_f_per_kg", "wn": "wn_rad_s", "p": "p_rad_s",
    **{f"pole{j}_{part}": f"pole{j}_{part}_rad_s" for j in (1, 2, 3) for part in ("re", "im")},
}


def _compare_csv(old_text, new_text, rtol=2e-9):
    old = list(csv.reader(io.StringIO(old_text)))
    new = list(csv.reader(io.StringIO(thin_csv(new_text))))
    assert [CSV_V1.get(c, c) for c in old[0]] == new[0], "CSV header changed beyond the renames"
    assert old[1] == new[1], "CSV row count changed"
    assert len(old) == len(new)
    for r, (ro, rn) in enumerate(zip(old[2:], new[2:])):
        for name, a, b in zip(old[0], ro, rn):
            fa = math.nan if a in ("", "nan") else float(a)
            fb = math.nan if b in ("", "nan") else float(b)
            if math.isnan(fa) or math.isnan(fb):
                assert math.isnan(fa) and math.isnan(fb), (r, name, a, b)
            else:
                # cells are printed to 10 significant digits
                assert math.isclose(fa, fb, rel_tol=rtol, abs_tol=1e-12), (r, name, a, b)


@pytest.mark.parametrize("name, argv, files", CASES, ids=[c[0] for c in CASES])
def test_golden(name, argv, files):
    want = json.loads((GOLDEN / "v1" / f"{name}.json").read_text())
    with tempfile.TemporaryDirectory() as tmp:
        write_log(Path(tmp) / "log.csv")
        proc = _run(argv, tmp)
        assert proc.returncode == want["exit_code"], proc.stderr
        if want["stdout"] is None:  # a bad-input case: the same one-line message
            assert proc.stdout.strip() == ""
            assert _untmp(proc.stderr) == _untmp(want["stderr"])
            return
        doc = json.loads(proc.stdout)
        assert doc["schema_version"] == 2
        kind = want["stdout"]["kind"]
        if "reasons" in want["stdout"]:
            assert doc["reasons"] == want["stdout"]["reasons"]
        new = _flat(doc)
        old = _flat(want["stdout"])
        missing, different = [], []
        for path, value in old.items():
            target = _map_path(kind, path)
            if target is None:
                continue
            if target not in new and doc["loop"] is None and target in NO_LOOP:
                target = NO_LOOP[target]  # no design: version 1 still wrote env, alpha, beta = alpha
            if target not in new:
                # a null of version 1 whose object (e.g. the loop of an infeasible design) is null now
                if value is None or (path.endswith("#len") and value == 0):
                    continue
                missing.append(path)
            elif path in CHANGED:
                if not CHANGED[path](value, new[target]):
                    different.append(f"{path} -> {target}: {value!r} -> {new[target]!r} is not the named change")
            elif not _equal(value, new[target], kind, path):
                different.append(f"{path} -> {target}: {value!r} != {new[target]!r}")
        assert not missing, f"version-1 values with no version-2 place: {missing[:20]}"
        assert not different, "values changed:\n" + "\n".join(different[:20])
        for f in files:
            _compare_csv((GOLDEN / "v1" / f"{name}.{f}").read_text(), (Path(tmp) / f).read_text(),
                         rtol=PLATFORM_CSV_RTOL if kind in PLATFORM_KINDS else 2e-9)


from fast_cases import FAST_CASES  # noqa: E402

FAST_RTOL = 1e-6
# values that are not results: timings and the version string
FAST_SKIP = ("rfob_version", "wall_time_s")


@pytest.mark.parametrize("name, argv", FAST_CASES, ids=[c[0] for c in FAST_CASES])
def test_golden_fast(name, argv):
    """The default objective's outputs (tests/golden/v2_fast, written by tests/golden/fast_cases.py):
    every key present, every number to rtol 1e-6 (the optimiser is deterministic; the tolerance
    covers the platform's LAPACK), everything else exactly."""
    want = json.loads((GOLDEN / "v2_fast" / f"{name}.json").read_text())
    proc = subprocess.run(["rfob", *argv], capture_output=True, text=True)
    assert proc.returncode == want["exit_code"], proc.stderr
    old, new = _flat(want["stdout"]), _flat(json.loads(proc.stdout))
    skip = [p for p in old if any(p.split("/")[-1].startswith(s) for s in FAST_SKIP)]
    assert sorted(set(old) - set(skip)) == sorted(set(new) - set(skip)), "keys changed"
    different = []
    for path, value in old.items():
        if path in skip:
            continue
        b = new[path]
        if isinstance(value, float) or isinstance(b, float):
            if not (value is not None and b is not None
                    and math.isclose(value, b, rel_tol=FAST_RTOL, abs_tol=1e-12)):
                different.append(f"{path}: {value!r} != {b!r}")
        elif value != b:
            different.append(f"{path}: {value!r} != {b!r}")
    assert not different, "values changed:\n" + "\n".join(different[:20])


from report_page import OUT as REPORT_PAGE, page_cells  # noqa: E402


def test_golden_report_page():
    """The page of `rfob report` (tests/golden/v2_fast/report_page.json, written by
    tests/golden/report_page.py): the same sections, rows and cells; numbers to rtol 1e-6 (as the
    fast cases), text exactly.  Its --json summary is a fast case (report_default)."""
    want = json.loads(REPORT_PAGE.read_text())
    got = page_cells(want["argv"])
    assert got["exit_code"] == want["exit_code"]
    assert list(got["sections"]) == list(want["sections"]), "sections changed"
    different = []
    for sid, rows in want["sections"].items():
        new = got["sections"][sid]
        if [len(r) for r in new] != [len(r) for r in rows]:
            different.append(f"#{sid}: rows or columns changed")
            continue
        for i, (old_row, new_row) in enumerate(zip(rows, new)):
            for a, b in zip(old_row, new_row):
                same = (a == b or (isinstance(a, float) and isinstance(b, float)
                                   and math.isclose(a, b, rel_tol=FAST_RTOL, abs_tol=1e-12)))
                if not same:
                    different.append(f"#{sid} row {i}: {a!r} != {b!r}")
    assert not different, "cells changed:\n" + "\n".join(different[:20])
