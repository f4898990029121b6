"""Terminal tables of ``rfob_cli.cli.render``: laid out by ``render_table``, checked against rich's own
``Table`` (the layout they replace) and for what a narrow terminal must never do to a number."""

import io
import re
import subprocess
import sys

import pytest
from rich.console import Console
from rich.table import Table

from rfob_cli.cli.render import render_table

CONSTRAINT_COLUMNS = [("check", "left"), ("value", "right"), ("bounds", "right"), ("slack", "right"),
                      ("ok", "center")]
CONSTRAINT_ROWS = [
    ["(5) alpha*g_DOB <= g_v/2", "486.92", "(-inf, 500] rad/s", "+2.62%", ("pass", "green")],
    ["(35) D/M < (2+eta) xi k\nsqrt(K/M) <= g_v/2 + D/M", "566.92", "(80, 580] rad/s", "+2.26%", ("pass", "green")],
    ["Sec. III alpha <= beta", "0.9", "[1, inf)", "-10.00%", ("FAIL", "bold red")],
]
STEP_COLUMNS = [("metric", "left"), ("eq. (28)", "right"), ("with g_v = 1000 rad/s", "right"),
                ("sampled, Ts = 0.0001 s, delay 0", "right")]
STEP_ROWS = [["rise time 10-90 %", "0.0053531 s", "0.0039777 s", "0.0040325 s"],
             ["bandwidth -3 dB", "463.55 rad/s", "587.87 rad/s", "585.32 rad/s"]]


class AsciiConsole(Console):
    """A console whose terminal cannot show box-drawing characters."""

    @property
    def encoding(self):
        return "ascii"


def ours(columns, rows, width, title="T", console_class=Console):
    out = io.StringIO()
    render_table(console_class(file=out, width=width, emoji=False, color_system=None), title, columns, rows)
    return out.getvalue()


def rich_reference(columns, rows, width, title="T"):
    """The same table drawn by rich's Table (markup for the styled cells, as the old code gave it)."""
    out = io.StringIO()
    console = Console(file=out, width=width, emoji=False, color_system=None)
    table = Table(title=title, title_justify="left")
    for head, justify in columns:
        table.add_column(head, justify=justify)
    for row in rows:
        table.add_row(*(c if isinstance(c, str) else f"[{c[1]}]{c[0]}[/{c[1]}]" for c in row))
    console.print(table)
    return out.getvalue()


def strip(text):
    return "\n".join(line.rstrip() for line in text.splitlines())


@pytest.mark.parametrize("columns, rows", [(CONSTRAINT_COLUMNS, CONSTRAINT_ROWS), (STEP_COLUMNS, STEP_ROWS)],
                         ids=["constraints", "predicted-step"])
@pytest.mark.parametrize("width", [120, 200])
def test_a_table_that_fits_is_drawn_as_rich_draws_it(columns, rows, width):
    # rich pads the title line to the table's width; no other difference
    assert strip(ours(columns, rows, width)) == strip(rich_reference(columns, rows, width))


def test_headers_wrap_at_spaces_and_sit_at_the_bottom_of_their_row_as_rich_puts_them():
    # 80 columns: the step table's headers wrap; the layout equals rich's here too
    assert strip(ours(STEP_COLUMNS, STEP_ROWS, 92)) == strip(rich_reference(STEP_COLUMNS, STEP_ROWS, 92))
    lines = ours(STEP_COLUMNS, STEP_ROWS, 92).splitlines()
    head = [line for line in lines if line.startswith("┃")]
    assert len(head) == 2 and "metric" in head[-1] and "metric" not in head[0]


NUMBERS = [["1e+06", "3.1441e+05", "0.077833", "-1.86e+04..1.86e+04", ("no", "red")],
           ["31079", "499.99", "0.0175912", "0..2.5e+06", "yes"]]
NUMBER_COLUMNS = [("k_env", "right"), ("alpha*g", "right"), ("xi", "right"), ("bounds", "right"),
                  ("feasible", "right")]


@pytest.mark.parametrize("width", [80, 60, 40, 20])
def test_a_narrow_console_never_breaks_or_cuts_a_number(width):
    # rich's Table cut such cells short with an ellipsis ("-1.86e+04..1…" in `rfob identify` at 80
    # columns): a number that is not whole is never printed
    text = ours(NUMBER_COLUMNS, NUMBERS, width)
    assert "…" not in text
    body = [line for line in text.splitlines() if line.startswith("│")]
    cells = [[c.strip() for c in line.strip("│").split("│")] for line in body]
    assert cells == [[c if isinstance(c, str) else c[0] for c in row] for row in NUMBERS]


def test_the_widest_column_wraps_first_and_the_table_then_fits():
    text = ours(CONSTRAINT_COLUMNS, CONSTRAINT_ROWS, 60)
    assert max(len(line) for line in text.splitlines()) <= 60
    # the check column (text) wrapped at spaces, every word kept
    checks = " ".join(line.split("│")[1].strip() for line in text.splitlines() if line.startswith("│"))
    for row in CONSTRAINT_ROWS:
        for word in row[0].split():
            assert word in checks.split()


def test_cells_are_text_not_markup():
    # a file name or unit in brackets is printed as it is (rich markup would swallow "[bold]" or raise)
    text = ours([("name", "left"), ("unit", "left")], [["[bold]x[/bold].csv", "[counts]"]], 80)
    assert "[bold]x[/bold].csv" in text and "[counts]" in text


@pytest.mark.parametrize("cell", ["C:\\dir\\", "x\\", "\\[bold]"], ids=["path", "trailing", "before-tag"])
@pytest.mark.parametrize("style", ["", "red"])
def test_a_backslash_is_printed_as_it_is(cell, style):
    # rich's escape() doubles a final backslash (one that would escape a following tag): right before a
    # style's closing tag, not before the padding
    text = ours([("a", "left"), ("b", "right")], [[(cell, style) if style else cell, "1"]], 80)
    row = next(line for line in text.splitlines() if line.startswith("│"))
    assert row == f"│ {cell} │ 1 │"


def test_wide_characters_and_tabs_keep_the_box_straight():
    # a CJK character takes two terminal cells, a tab is expanded: every line of the box as wide
    from rich.cells import cell_len

    for width in (80, 16):
        text = ours([("name", "left"), ("v", "right")], [["東京 東京東京", "1"], ["a\tb", "22"]], width)
        assert len({cell_len(line) for line in text.splitlines()[1:]}) == 1, text
    assert "東京東京" in ours([("name", "left"), ("v", "right")], [["東京 東京東京", "1"]], 16)


def test_styled_cells_carry_their_style_and_their_width():
    out = io.StringIO()
    console = Console(file=out, width=80, force_terminal=True, color_system="standard", emoji=False)
    render_table(console, "T", [("ok", "center"), ("v", "right")], [[("FAIL", "bold red"), "1"], ["pass", "22"]])
    text = out.getvalue()
    assert "\x1b[1;31mFAIL\x1b[0m" in text
    plain = re.sub(r"\x1b\[[0-9;]*m", "", text)
    widths = {len(line) for line in plain.splitlines()[1:]}
    assert len(widths) == 1  # every row as wide as the box


def test_a_console_without_unicode_gets_an_ascii_box():
    text = ours(STEP_COLUMNS, STEP_ROWS, 200, console_class=AsciiConsole)
    assert text.isascii() and "| metric" in text and text.splitlines()[1].startswith("+-")


def test_an_empty_table_has_its_header_and_its_frame():
    text = ours([("time (s)", "left"), ("kind", "left")], [], 80)
    assert [line[0] for line in text.splitlines()[1:]] == ["┏", "┃", "┡", "└"]


def test_rfob_design_does_not_import_rich_table():
    # its start-up budget (issues 9, 13): the tables are laid out here, rich.table is ~20 M instructions
    code = ("import sys; sys.argv = ['rfob', 'design']\nfrom rfob_cli.cli import main\n"
            "try: main()\nexcept SystemExit: pass\n"
            "print(sorted(m for m in sys.modules if m.startswith('rich.table')), file=sys.stderr)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert "feasible: every constraint is met" in r.stdout
    assert r.stderr.strip() == "[]"
