"""rfob_cli/identification/logs.py: the C reader of a log's body
(``rfob_parse_csv`` of the simulation kernel) against the numpy reader.

Every case is read twice, with the C reader and with it hidden: the same
MotionLog to the bit, or the same DataError (file, line, column).  A body
that is anything but plain goes to the numpy reader, which names the
defect; the tests check that the C reader was used where it should be.
"""

import numpy as np
import pytest

from rfob_cli.errors import DataError
from rfob_cli.identification.logs import read_log
from rfob_cli.simulation import kernel

pytestmark = pytest.mark.skipif(not kernel.kernel_available(), reason="C kernel not compiled")

H = "t,x,current,phase"


def _rows(n=12, sep=",", phase=True):
    out = []
    for k in range(n):
        cells = [f"{k * 1e-4:.10g}", f"{1e-6 * k * k:.10g}", f"{0.1 + k:.10g}"]
        if phase:
            cells.append("contact" if k > 5 else "free")
        out.append(sep.join(cells))
    return out


def _body(**kw):
    return "\n".join(_rows(**kw))


# name -> (file text, the C reader reads it)
CASES = {
    "plain": (H + "\n" + _body() + "\n", True),
    "crlf": (H + "\r\n" + "\r\n".join(_rows()) + "\r\n", True),
    "cr only": (H + "\r" + "\r".join(_rows()) + "\r", False),
    "bom, comments, unit header": ("\ufeff# rig 3\n\n# x [um]\nt [ms],x (\u00b5m),current_mA,phase\n"
                                   + _body(), True),
    "blank lines": (H + "\n" + "\n\n".join(_rows()) + "\n\n", True),
    "comment lines": (H + "\n" + "\n# note, with a comma\n".join(_rows()), True),
    "indented comment": (H + "\n" + "\n  # c\n".join(_rows()), False),
    "blank-only line": (H + "\n" + "\n   \n".join(_rows()), False),
    "comment after a row": (H + "\n" + "\n".join(r + " # c" for r in _rows()), False),
    "semicolons": (H.replace(",", ";") + "\n" + _body(sep=";"), True),
    "whitespace": (H.replace(",", " ") + "\n" + _body(sep="  \t "), True),
    "labels": (H + "\n" + _body().replace("contact", " Contact ").replace("free", "Non-Contact"), True),
    "labels 0/1": (H + "\n" + _body().replace("contact", "1").replace("free", "0"), True),
    "unknown label": (H + "\n" + _body().replace("contact", "touch", 1), False),
    "nan": (H + "\n" + _body().replace("0.1,", "nan,", 1), False),
    "empty cell": (H + "\n" + _body().replace("0.1,", ",", 1), False),
    "extra cell": (H + "\n" + _body() + ",5\n", False),
    "short row": (H + "\n" + _body() + "\n1,2\n", False),
    "quoted number": (H + "\n" + _body().replace("0.1,", '"0.1",', 1), False),
    "hex number": (H + "\n" + _body().replace("0.1,", "0x1,", 1), False),
    "non-ascii cell": (H + "\n" + _body().replace("free", "fr\u00e9e", 1), False),
    "overflowing number": (H + "\n" + _body().replace("0.1,", "1e400,", 1), True),
    "23 digits": (H + "\n" + _body().replace("0.1,", "0.12345678901234567890123,", 1), True),
    "exponents, signs, -0": (H + "\n" + _body().replace("0.1,", "+1.5E-3,", 1).replace(",0,", ",-0,", 1)
                             .replace("1.1,", "11e-1,", 1).replace("2.1,", ".21e+1,", 1), True),
    "too few rows": (H + "\n" + _body(n=5), True),
    "form feed": (H + "\n" + _body().replace("\n", "\x0c", 1), False),
    "no phase column": ("t,x,current\n" + _body(phase=False), True),
    "time decreases": (H + "\n" + _body().replace("0.0001,", "0.0002,", 1), True),
    "header only": (H + "\n", True),
    "empty file": ("", False),
}


def _read(path):
    try:
        log = read_log(path)
    except DataError as exc:
        return str(exc)
    return {k: getattr(log, k) for k in ("time_s", "position_m", "current_a", "contact", "force_n",
                                          "line_numbers", "sample_time_s", "columns")}


@pytest.mark.filterwarnings("ignore:loadtxt")  # the numpy reader on a header-only log
@pytest.mark.parametrize("name", list(CASES))
def test_c_reader_equals_numpy_reader(name, tmp_path, monkeypatch):
    text, plain = CASES[name]
    path = tmp_path / "log.csv"
    path.write_text(text, encoding="utf-8", newline="")
    used = []
    real = kernel.parse_csv_rows

    def spy(*args, **kw):
        out = real(*args, **kw)
        used.append(out is not None)
        return out

    monkeypatch.setattr(kernel, "parse_csv_rows", spy)
    with_c = _read(path)
    assert any(used) == plain
    monkeypatch.setattr(kernel, "parse_csv_rows", lambda *a, **k: None)
    numpy_reader = _read(path)
    if isinstance(numpy_reader, str):
        assert with_c == numpy_reader
        assert str(path) in with_c
        return
    assert not isinstance(with_c, str), with_c
    for key, value in numpy_reader.items():
        if isinstance(value, np.ndarray):
            assert value.dtype == with_c[key].dtype, key
            assert value.tobytes() == with_c[key].tobytes(), key
        else:
            assert with_c[key] == value, key


def test_numbers_are_read_exactly_as_python_reads_them(tmp_path):
    """Decimal strings of every length and exponent: the C reader's fast
    path (digits < 2^53, |power of ten| <= 22) and its strtod fallback give
    float(cell)."""
    rng = np.random.default_rng(5)
    vals = np.concatenate([rng.standard_normal(300) * 10.0 ** rng.integers(-30, 30, 300),
                           [0.0, 1.0, 0.1, 9007199254740993.0, 1e22, 1e23, 5e-324, 1.7976931348623157e308]])
    cells = []
    for i, v in enumerate(vals):
        fmt = ["%.17g", "%.10g", "%.3e", "%.25f", "%r"][i % 5]
        cells.append(repr(float(v)) if fmt == "%r" else fmt % v)
    lines = ["t,x,current"] + [f"{k * 1e-4:.10g},{c},0" for k, c in enumerate(cells)]
    path = tmp_path / "num.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    data, _, lines_no = kernel.parse_csv_rows(path.read_bytes(), len(lines[0]) + 1, sep=",", ncol=3,
                                              numeric_columns=[0, 1, 2], phase_column=None, first_line=2)
    assert [float(c) for c in cells] == data[1].tolist()
    assert lines_no.tolist() == list(range(2, len(cells) + 2))


def test_defects_still_name_file_line_and_column(tmp_path):
    """With the C reader present, a defect is named by the numpy reader."""
    lines = [H] + _rows(20)
    lines[7] = lines[7].replace("0.0006", "0.0006x")
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(DataError, match=r"bad\.csv: line 8, column 1 \(t\): '0\.0006x' is not a number"):
        read_log(path)
