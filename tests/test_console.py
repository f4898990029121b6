"""``rfob_cli.cli.console``: the plain console prints what rich's Console prints to a file that is not a
terminal (rich is the reference here), and the commands' text output is the same with either."""

import io
import re
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st
from rich.console import Console
from rich.errors import MarkupError
from rich.markup import escape as rich_escape
from rich.style import Style
from rich.text import Text
from typer.testing import CliRunner

import rfob_cli.cli.console as con
from rfob_cli.cli.app import app

sys.path.insert(0, str(Path(__file__).resolve().parent / "golden"))
from cases import write_log  # noqa: E402

MARKUP_CORNERS = [
    "", "plain", "[bold]b[/bold]", "[bold red]FAIL[/bold red]: x", "[dim]N/m[/dim]", "[red]no[/]",
    "[bold]a[italic]b[/bold]c[/italic]", "t [ms]", "x [um] and [mA]", "\\[bold] not a tag", "\\\\[bold]b[/bold]",
    "\\\\\\[bold]", "a\\[b", "[/]", "[/bold]", "[bold]unclosed", "[link=http://x]y[/link]", "[@click]z[/]",
    "[bold ]x[/bold ]", "[Bold]x[/Bold]", "[green]a[/green][yellow]b[/yellow]", "[1] [a-z]", "[#ff0000]x[/]",
    "[ bold]x", "back\\", "[bold]x\\[/bold]", "[red bold]x[/red bold]", "[[bold]]", "[bold]]",
]


@pytest.mark.parametrize("text", MARKUP_CORNERS)
def test_escape_is_richs(text):
    assert con.escape(text) == rich_escape(text)


@given(st.text(alphabet="[]/\\@#=abdlo ", max_size=30))
def test_escape_is_richs_on_any_text(text):
    assert con.escape(text) == rich_escape(text)


def rich_plain(markup):
    """What rich prints for ``markup`` without styles, or None where its markup is an error."""
    try:
        return Text.from_markup(markup, emoji=False).plain
    except MarkupError:
        return None


@pytest.mark.parametrize("markup", MARKUP_CORNERS + [rich_escape(t) for t in MARKUP_CORNERS])
def test_plain_markup_is_richs_or_handed_to_rich(markup):
    mine = con.plain_markup(markup)
    if mine is not None:
        assert mine == rich_plain(markup)


@given(st.lists(st.sampled_from(["[bold]", "[/bold]", "[red]", "[/red]", "[/]", "[bold red]", "[/bold red]",
                                 "\\", "[", "]", "x", " ", "[ms]", "[dim]", "[/dim]"]), max_size=12))
def test_plain_markup_is_richs_on_any_sequence_of_its_tags(parts):
    markup = "".join(parts)
    mine = con.plain_markup(markup)
    if mine is not None:  # handed to rich otherwise: no claim
        assert mine == rich_plain(markup), markup


def test_plain_markup_handles_the_styles_the_commands_use_and_refuses_others():
    assert con.plain_markup("[bold red]FAIL[/bold red] [dim]s[/dim] [italic]T[/italic] [green]ok[/]") == \
        "FAIL s T ok"
    for other in ("[link=http://x]y[/link]", "[@click]z[/]", "[blue]x[/blue]", "t [ms]", "[/bold]", "[/]"):
        assert con.plain_markup(other) is None, other


@pytest.mark.parametrize("style", sorted(con.PLAIN_STYLES))
def test_the_plain_styles_are_their_own_normal_form_in_rich(style):
    # a closing tag matches an opening one by rich's normal form; the plain console compares the text
    assert Style.normalize(style) == style


def printed(console_factory, *objects, width, monkeypatch, **kw):
    monkeypatch.setenv("COLUMNS", str(width))
    out = io.StringIO()
    console_factory(out).print(*objects, **kw)
    return out.getvalue()


TEXTS = ["", "one line", "[bold]title[/bold]\n  a  1.0  [dim]s[/dim]", "x" * 79, "x" * 80, "x" * 81,
         "word " * 30, "trailing   ", "  leading", "a\n\nb\n", "tab\there", "cr\rhere", "μ ± ξ → ≤ " * 5,
         "全角" * 30, "[bold red]FAIL[/bold red]: " + "reason " * 20, "t [ms]", "[/]"]


@pytest.mark.parametrize("text", TEXTS)
@pytest.mark.parametrize("width", [20, 80])
@pytest.mark.parametrize("kw", [{}, {"soft_wrap": True, "highlight": False}, {"markup": False, "soft_wrap": True},
                                {"end": ""}], ids=["wrap", "soft", "nomarkup", "end"])
def test_plain_console_prints_as_rich_does(text, width, kw, monkeypatch):
    try:
        ref = printed(lambda f: Console(file=f, emoji=False), text, width=width, monkeypatch=monkeypatch, **kw)
    except MarkupError:  # rich's error, raised by rich's Console (the text handed to it)
        with pytest.raises(MarkupError):
            printed(con.PlainConsole, text, width=width, monkeypatch=monkeypatch, **kw)
        return
    assert printed(con.PlainConsole, text, width=width, monkeypatch=monkeypatch, **kw) == ref


def test_plain_console_prints_a_new_line_and_hands_other_objects_to_rich(monkeypatch):
    assert printed(con.PlainConsole, width=80, monkeypatch=monkeypatch) == "\n"
    c = con.PlainConsole(io.StringIO())
    c.print("[bold]a[/bold]")
    assert c._rich is None  # handled here
    c.print(Text("x"))
    assert c._rich is not None and c.file.getvalue() == "a\nx\n"


def test_the_width_is_richs(monkeypatch):
    monkeypatch.setenv("COLUMNS", "123")
    assert con.PlainConsole().width == Console().width == 123
    monkeypatch.delenv("COLUMNS")
    assert con.PlainConsole().width == Console(file=io.StringIO()).width


class _Stream(io.StringIO):
    def __init__(self, tty=False, encoding="utf-8"):
        super().__init__()
        self._tty, self._encoding = tty, encoding

    def isatty(self):
        return self._tty

    @property
    def encoding(self):
        return self._encoding


@pytest.mark.parametrize("stream, environ, needed", [
    (_Stream(), {}, False),
    (_Stream(tty=True), {}, True),
    (_Stream(), {"FORCE_COLOR": "1"}, True),
    (_Stream(), {"FORCE_COLOR": ""}, False),
    (_Stream(), {"TTY_COMPATIBLE": "1"}, True),
    (_Stream(tty=True), {"TTY_COMPATIBLE": "0"}, False),
    (_Stream(encoding="ascii"), {}, True),
], ids=["pipe", "terminal", "force-color", "force-color-empty", "tty-compatible", "tty-incompatible", "ascii"])
def test_rich_is_used_wherever_it_would_style_or_choose(stream, environ, needed):
    assert con.rich_needed(stream, environ) is needed
    if not needed:  # rich agrees that it prints plain text there
        assert not Console(file=stream, _environ=environ).is_terminal


def _command_cases(tmp):
    log = tmp / "log.csv"
    write_log(log)
    return [
        ["design"], ["design", "--env", "damping"], ["design", "--env", "stiff"], ["design", "--d-env", "61.1"],
        ["design", "--mass", "0.35", "--thrust", "12", "--gv", "2000", "--k-env", "800", "--d-env", "15"],
        ["design", "--objective", "paper"], ["design", "--k-env", "1e10", "--mass", "1e-4", "--gv", "1"],
        ["check-bounds", "--alpha-g", "342.9", "--c-f", "2.2901"],
        ["check-bounds", "--alpha-g", "900", "--c-f", "0.8", "--beta", "0.9", "--k-env", "3e4"],
        ["stability"], ["simulate", "--duration", "0.2"], ["simulate", "--runs", "4", "--mass-tol", "0.2", "--seed", "1"],
        ["sweep", "--points", "9"], ["sensitivity"], ["adapt"],
        ["identify", str(log), "--thrust", "0.5", "--nominal-mass", "0.025"],
    ]


def timeless(text):
    """The text but the wall time a Monte Carlo batch prints (it differs between any two runs, and its
    length moves the alignment of the block: there runs of spaces count as one)."""
    if "wall time" not in text:
        return text
    return re.sub(r" +", " ", re.sub(r"(samples, wall time +[^ ]+, )[0-9.e+-]+", r"\1<t>", text))


def test_every_commands_text_is_the_same_with_the_plain_console_as_with_richs(tmp_path, monkeypatch):
    # rich's Console is the reference; at 80 columns the plain console prints every one itself but
    # a long line of identify's, at 40 more lines are rich's to wrap
    made = []

    def plain():
        made.append(con.PlainConsole())
        return made[-1]

    runner = CliRunner()
    for width in ("80", "40"):
        for argv in _command_cases(tmp_path):
            monkeypatch.setattr(con, "make_console", plain)
            made.clear()
            ours = runner.invoke(app, argv, env={"COLUMNS": width})
            monkeypatch.setattr(con, "make_console", lambda: Console(emoji=False))
            ref = runner.invoke(app, argv, env={"COLUMNS": width})
            assert ours.exit_code == ref.exit_code and ours.exit_code in (0, 1), (argv, ours.output)
            assert timeless(ours.stdout) == timeless(ref.stdout), (width, argv)
            assert made and ref.stdout
            if width == "80" and argv[0] != "identify":  # its "implied design inputs" line is rich's to wrap
                assert all(c._rich is None for c in made), argv  # printed here, rich not imported for it


def test_rfob_design_to_a_pipe_does_not_import_richs_console():
    probe = ("import sys, io\nsys.argv = ['rfob', 'design']\nfrom rfob_cli.cli.app import main\n"
             "out, sys.stdout = sys.stdout, io.StringIO()\ntry:\n    main()\nexcept SystemExit:\n    pass\n"
             "text, sys.stdout = sys.stdout.getvalue(), out\n"
             "print('feasible' in text, 'rich.console' in sys.modules, 'rich.text' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert r.stdout.split() == ["True", "False", "False"], r.stdout + r.stderr
