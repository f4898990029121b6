"""Motion logs: reading, validation and atomic CSV writing."""

import os

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rfob_cli.identification import logs as logio
from rfob_cli.errors import DataError
from rfob_cli.identification.logs import MIN_ROWS, log_from_arrays, read_log
from rfob_cli.io.csvfiles import write_csv_atomic


def rows(n=20, ts=1e-4, phase=False, force=False):
    out = []
    for k in range(n):
        cells = [f"{k * ts:.7g}", f"{1e-3 * np.sin(k / 5):.9g}", f"{0.1 * k:.6g}"]
        if phase:
            cells.append("free" if k < n // 2 else "contact")
        if force:
            cells.append(f"{0.0 if k < n // 2 else 1.5:.6g}")
        out.append(",".join(cells))
    return out


def write(tmp_path, lines, name="log.csv"):
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p


HEADER = "t,x,current"


def test_round_trip_with_write_csv_atomic(tmp_path):
    t = np.arange(100) * 1e-4
    x = 1e-3 * np.sin(t * 50)
    cur = np.cos(t)
    force = np.where(t > 5e-3, 2.0, 0.0)
    path = tmp_path / "a.csv"
    write_csv_atomic(path, {"t": t, "x": x, "current": cur, "phase": t > 5e-3, "force": force},
                     fmt="%.17g")
    log = read_log(path)
    assert_allclose(log.time_s, t, rtol=0, atol=0)
    assert_allclose(log.position_m, x, rtol=0, atol=0)
    assert_allclose(log.current_a, cur, rtol=0, atol=0)
    assert_allclose(log.force_n, force, rtol=0, atol=0)
    assert np.array_equal(log.contact, t > 5e-3)
    assert log.sample_time_s == pytest.approx(1e-4, rel=1e-12)
    assert list(log.line_numbers[:2]) == [2, 3]
    assert not list(tmp_path.glob(".a.csv.*"))          # no temporary left


def test_header_units_aliases_and_extra_columns(tmp_path):
    lines = ["# exported by a controller", "",
             'Time [s], Position (m), "current_a", Phase, note, force_n']
    for k in range(15):
        lines.append(f"{k * 1e-3},{k * 1e-6},{0.5},{'Contact' if k > 7 else 'FREE'},ok,{k}")
    log = read_log(write(tmp_path, lines))
    assert log.n_samples == 15
    assert log.contact.sum() == 7
    assert_allclose(log.force_n, np.arange(15.0))
    assert log.line_numbers[0] == 4


@pytest.mark.parametrize("sep", [";", " ", "\t"])
def test_other_separators(tmp_path, sep):
    lines = [sep.join(["t", "x", "current"])] + [sep.join(r.split(",")) for r in rows()]
    log = read_log(write(tmp_path, lines))
    assert log.n_samples == 20


def test_comments_and_blank_lines_keep_line_numbers(tmp_path):
    body = rows()
    body[6] = body[6].replace(body[6].split(",")[1], "oops")
    lines = ["# comment", HEADER] + body[:3] + ["", "# note"] + body[3:]
    # body[6] sits after: 2 header-ish lines, 3 rows, 2 skipped lines, 3 rows
    with pytest.raises(DataError, match=r"line 11, column 2 \(x\): 'oops' is not a number"):
        read_log(write(tmp_path, lines))
    good = ["# comment", HEADER] + rows()[:3] + ["", "# note"] + rows()[3:]
    log = read_log(write(tmp_path, good, "good.csv"))
    assert list(log.line_numbers[:5]) == [3, 4, 5, 8, 9]


@pytest.mark.parametrize("edit, match", [
    (lambda L: ["t,x"] + L[1:], r"line 1: missing column\(s\) current"),
    (lambda L: ["t,x,current,x"] + [r + ",0" for r in L[1:]], r"line 1: column 'x' appears twice"),
    (lambda L: L[:4] + ["0.0003,abc,0.3"] + L[5:], r"line 5, column 2 \(x\): 'abc' is not a number"),
    (lambda L: L[:3] + ["0.0002,0.001,"] + L[4:], r"line 4, column 3 \(current\): empty cell"),
    (lambda L: L[:5] + [L[5] + ",7"] + L[6:], r"line 6: expected 3 cells \(t, x, current\), found 4"),
    (lambda L: L[:5] + ["0.0004,0.1"] + L[6:], r"line 6: expected 3 cells \(t, x, current\), found 2"),
    (lambda L: L[:6] + ["0.0005,nan,0.5"] + L[7:], r"line 7, column 2 \(x\): nan is not finite"),
    (lambda L: L[:6] + ["0.0005,0.001,inf"] + L[7:], r"line 7, column 3 \(current\): inf is not finite"),
    (lambda L: L[:8] + ["0.0006,0.1,0.1"] + L[9:], r"line 9, column 1 \(t\): time 0.0006 does not increase"),
    (lambda L: L[:9] + L[10:], r"line 10, column 1 \(t\): time 0.0009 is off the uniform grid"),
    (lambda L: L[:MIN_ROWS], r"too few samples: 9 data rows, at least 10 needed"),
    (lambda L: ["# nothing"], r"empty log"),
])
def test_malformed_logs_name_line_and_column(tmp_path, edit, match):
    lines = edit([HEADER] + rows())
    with pytest.raises(DataError, match=match):
        read_log(write(tmp_path, lines))


def test_bad_phase_label_names_line_and_column(tmp_path):
    lines = ["t,x,current,phase"] + rows(phase=True)
    lines[8] = lines[8].replace("free", "touch")
    with pytest.raises(DataError, match=r"line 9, column 4 \(phase\): 'touch' is not a phase label"):
        read_log(write(tmp_path, lines))


def test_phase_labels_and_force(tmp_path):
    lines = ["t,x,current,phase,force"] + rows(phase=True, force=True)
    lines[3] = lines[3].replace("free", " Non-Contact ")
    lines[15] = lines[15].replace("contact", "1")
    log = read_log(write(tmp_path, lines))
    assert log.contact.sum() == 10 and not log.contact[2] and log.contact[14]


def test_unreadable_file(tmp_path):
    with pytest.raises(DataError, match=r"cannot read log"):
        read_log(tmp_path / "missing.csv")


def test_log_from_arrays_validates_like_read_log():
    t = np.arange(20) * 1e-3
    with pytest.raises(DataError, match=r"column x: 19 values, expected 20"):
        log_from_arrays(t, np.zeros(19), np.zeros(20))
    t2 = t.copy()
    t2[5] = t2[4]
    with pytest.raises(DataError, match=r"row 6, column t: time .* does not increase"):
        log_from_arrays(t2, np.zeros(20), np.zeros(20))
    x = np.zeros(20)
    x[3] = np.nan
    with pytest.raises(DataError, match=r"row 4, column x: nan is not finite"):
        log_from_arrays(t, x, np.zeros(20))
    with pytest.raises(DataError, match=r"too few samples"):
        log_from_arrays(t[:5], x[:5], x[:5])


def test_write_csv_atomic_keeps_old_file_on_failure(tmp_path, monkeypatch):
    path = tmp_path / "out.csv"
    path.write_text("old\n")
    with pytest.raises(DataError, match=r"column 'b' has 2 values, column 'a' has 3"):
        write_csv_atomic(path, {"a": [1, 2, 3], "b": [1, 2]})
    with pytest.raises(DataError, match=r"contains a comma"):
        write_csv_atomic(path, {"a,b": [1]})
    with pytest.raises(DataError, match=r"no columns"):
        write_csv_atomic(path, {})

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "column_stack", boom)
    from rfob_cli.io.files import OutputError

    with pytest.raises(OutputError, match="disk full"):
        write_csv_atomic(path, {"a": [1.0, 2.0]})
    assert path.read_text() == "old\n"
    assert sorted(os.listdir(tmp_path)) == ["out.csv"]


def test_write_csv_atomic_values(tmp_path):
    path = tmp_path / "v.csv"
    write_csv_atomic(path, {"t_s": [0.0, 0.5], "flag": [True, False], "v": [np.nan, 1.25]})
    assert path.read_text().splitlines() == ["t_s,flag,v", "0,1,nan", "0.5,0,1.25"]


def test_fast_and_slow_paths_agree_on_line_numbers(tmp_path):
    # the fast path (no comments) and the scan (comments) number lines alike
    body = rows()
    bad = body[:7] + ["0.0007,1e-3,x1"] + body[8:]
    with pytest.raises(DataError, match=r"line 9, column 3 \(current\)"):
        read_log(write(tmp_path, [HEADER] + bad, "a.csv"))
    with pytest.raises(DataError, match=r"line 10, column 3 \(current\)"):
        read_log(write(tmp_path, ["# c", HEADER] + bad, "b.csv"))
    assert logio.GRID_TOLERANCE == 0.25


# ------------------------------------------------------------------ columns and units (issue 11)


def scaled_rows(scale_t, scale_x, scale_i, n=20, extra=""):
    # t = k 0.1 ms, x = k um, I = 0.1 A, written in the log's own units
    return [f"{k * 1e-4 * scale_t:.12g},{k * 1e-6 * scale_x:.12g},{0.1 * scale_i:.12g}{extra}" for k in range(n)]


@pytest.mark.parametrize("header, scales, described", [
    ("t [ms],x [um],current [mA]", (1e3, 1e6, 1e3),
     ["t = 't [ms]': ms (from the header) -> s, x 0.001", "x = 'x [um]': um (from the header) -> m, x 1e-06",
      "current = 'current [mA]': mA (from the header) -> A, x 0.001"]),
    ("time_ms,pos_mm,i_mA", (1e3, 1e3, 1e3),
     ["t = 'time_ms': ms (from the header) -> s, x 0.001", "x = 'pos_mm': mm (from the header) -> m, x 0.001",
      "current = 'i_mA': mA (from the header) -> A, x 0.001"]),
    ("Time (us),Position (nm),I [uA]", (1e6, 1e9, 1e6),
     ["t = 'Time (us)': us (from the header) -> s, x 1e-06", "x = 'Position (nm)': nm (from the header) -> m, x 1e-09",
      "current = 'I [uA]': uA (from the header) -> A, x 1e-06"]),
    ("time_s,pos_m,i_A", (1, 1, 1),
     ["t = 'time_s': s (from the header), no conversion", "x = 'pos_m': m (from the header), no conversion",
      "current = 'i_A': A (from the header), no conversion"]),
    ("t,x,current", (1, 1, 1),
     ["t = 't': no unit in the header, taken as s (--time-unit to give another)",
      "x = 'x': no unit in the header, taken as m (--position-unit to give another)",
      "current = 'current': no unit in the header, taken as A (--current-unit to give another)"]),
])
def test_header_units_are_converted_and_described(tmp_path, header, scales, described):
    # issue 11: `t [ms]`, `x [um]`, `current [mA]` were read as s, m and A
    log = read_log(write(tmp_path, [header] + scaled_rows(*scales)))
    assert log.sample_time_s == pytest.approx(1e-4, rel=1e-9)
    assert_allclose(log.position_m, np.arange(20) * 1e-6, rtol=1e-9, atol=1e-18)
    assert_allclose(log.current_a, 0.1, rtol=1e-12)
    assert [c.describe() for c in log.columns] == described


def test_columns_option_and_unit_options(tmp_path):
    path = write(tmp_path, ["stamp,enc,amps,F_N,mode"] +
                 [r + f",{k * 1e-3},{'free' if k < 10 else 'contact'}" for k, r in enumerate(scaled_rows(1e3, 1e6, 1))])
    log = read_log(path, columns=logio.parse_columns("t=stamp,x=enc,current=amps,force=F_N,phase=mode"),
                   units={"t": "ms", "x": "counts"}, counts_per_m=1e6)
    assert log.sample_time_s == pytest.approx(1e-4, rel=1e-9)
    assert_allclose(log.position_m, np.arange(20) * 1e-6, rtol=1e-9, atol=1e-18)
    assert_allclose(log.force_n, np.arange(20) * 1e-3, rtol=1e-12)
    assert log.contact.sum() == 10
    assert [c.describe() for c in log.columns] == [
        "t = 'stamp': ms (from --time-unit) -> s, x 0.001", "x = 'enc': counts (from --position-unit) -> m, x 1e-06",
        "current = 'amps': no unit in the header, taken as A (--current-unit to give another)",
        "force = 'F_N': N (from the header), no conversion", "phase = 'mode': phase labels"]
    # a cell named by --columns matches case-insensitively when that is unique
    assert read_log(path, columns={"t": "STAMP", "x": "Enc", "current": "amps"}).n_samples == 20


@pytest.mark.parametrize("header, kw, match", [
    ("t (s),x (furlong),current", {}, r"line 1, column 2 \(x, 'x \(furlong\)'\): 'furlong' is an unknown unit; "
                                       r"allowed: m, cm, mm, um"),
    ("t [mm],x,current", {}, r"column 1 \(t, 't \[mm\]'\): 'mm' is a position unit, not a time one; allowed: s,"),
    ("t,x [counts],current", {}, r"column 2 \(x, 'x \[counts\]'\): position in 'counts' needs --counts-per-m"),
    ("t,x,current", {"counts_per_m": 1e6}, r"--counts-per-m: given, but the position column is not in counts"),
    ("t [ms],x,current", {"units": {"t": "s"}}, r"the header says 'ms', --time-unit says 's'"),
    ("t,x,current", {"units": {"x": "inch"}}, r"--position-unit: 'inch' is not a position unit; allowed: m,"),
    ("t,x,current,x_mm", {}, r"column 'x' appears twice \(columns 2 and 4: 'x', 'x_mm'\); name the one to use "
                             r"with --columns x=\.\.\."),
    ("t,x,current", {"columns": {"t": "tt"}}, r"column 'tt' given for t \(--columns\) is not in the header "
                                              r"\(header has 't', 'x', 'current'\)"),
    ("t,x,Amp,AMP", {"columns": {"current": "amp"}}, r"column 'amp' given for current \(--columns\) matches "
                                                     r"several header cells"),
    ("t,x,current [MA]", {}, r"'MA' is an unknown unit"),   # mA is milliampere; MA is no guess
])
def test_unit_and_column_errors(tmp_path, header, kw, match):
    with pytest.raises(DataError, match=match):
        read_log(write(tmp_path, [header] + scaled_rows(1, 1, 1)), **kw)


@pytest.mark.parametrize("header", ["t,x_s,current", "t,x,torque_Nm", "t,speed_m,current"])
def test_plain_names_ending_in_a_unit_are_not_misread(tmp_path, header):
    # a suffix is a unit only when the name before it is the column's and it is
    # that column's unit: x_s (a set-point?) is not a position in seconds,
    # torque_Nm not a current (nor nanometres), speed_m not a position
    with pytest.raises(DataError, match=r"missing column\(s\) (x|current)"):
        read_log(write(tmp_path, [header] + scaled_rows(1, 1, 1)))
    # named by --columns, a cell whose suffix is no unit of its role has no annotation
    if header == "t,x,torque_Nm":
        log = read_log(write(tmp_path, [header] + scaled_rows(1, 1, 1)), columns={"current": "torque_Nm"})
        assert log.columns[2].describe() == ("current = 'torque_Nm': no unit in the header, taken as A "
                                             "(--current-unit to give another)")


@pytest.mark.parametrize("text, match", [
    ("t=time_s,x", r"columns: expected ROLE=COLUMN pairs separated by commas \(roles t, x, current, force, phase\), "
                   r"got 'x'"),
    ("time=time_s", r"columns: unknown role 'time'"),
    ("t=a,t=b", r"columns: role 't' is given twice"),
    ("t=", r"columns: expected ROLE=COLUMN"),
])
def test_parse_columns_errors(text, match):
    from rfob_cli.errors import ParameterError

    with pytest.raises(ParameterError, match=match):
        logio.parse_columns(text)
