"""The console the commands print to: rich's, or a plain one where rich prints plain text.

Where the output is not a terminal (a pipe, a file, a script's capture, the
tests' runner) rich prints its text without styles, and importing
``rich.console`` only to do that was about 26 ms of the 250 ms a whole
``rfob design`` takes (``python -X importtime``; ``rich.markup`` alone pulls
in ``rich.text``, 15 ms).  :class:`PlainConsole` prints what rich prints
there, for what these commands give it: text with the markup of a few styles
(:data:`PLAIN_STYLES`), in lines that fit the console's width or with
``soft_wrap``.  Anything else (another object, another style, a control
character, a line rich would wrap) it hands to rich's own ``Console``,
imported then, so the output is rich's whatever the text.
``tests/test_console.py`` compares the two on every command's output.

Rich is used throughout where it styles (a terminal, ``FORCE_COLOR``,
``TTY_COMPATIBLE=1``), and wherever its choice of width or colour depends on
more than this module repeats (Windows, Jupyter, IDLE, an encoding other
than UTF-8).
"""

from __future__ import annotations

import os
import re
import sys
from typing import Any, TextIO

from rich.cells import cell_len

__all__ = ["PLAIN_STYLES", "PlainConsole", "make_console", "escape", "plain_markup", "rich_needed"]

#: Styles whose markup the plain console removes itself (each one its own normal form in rich).
PLAIN_STYLES = frozenset({"bold", "dim", "italic", "red", "green", "yellow", "bold red", "bold green",
                          "bold yellow"})

# rich.markup's patterns (rich 13-15): a tag, and a tag as escape() finds it
_RE_TAGS = re.compile(r"((\\*)\[([a-z#/@][^[]*?)])")
_RE_ESCAPE = re.compile(r"(\\*)(\[[a-z#/@][^[]*?])")
# what rich's Text strips or expands (control codes, tabs): the plain console leaves those to rich
_CONTROL = re.compile(r"[\x00-\x09\x0b-\x1f\x7f]")


def escape(markup: str) -> str:
    """Text with its square brackets escaped so that console markup prints it as it is:
    ``rich.markup.escape``, without importing ``rich.text`` (the tests compare the two)."""

    def doubled(match: re.Match) -> str:
        backslashes, text = match.groups()
        return f"{backslashes}{backslashes}\\{text}"

    markup = _RE_ESCAPE.sub(doubled, markup)
    if markup.endswith("\\") and not markup.endswith("\\\\"):
        return markup + "\\"
    return markup


def plain_markup(markup: str) -> str | None:
    """The text console markup prints without styles, as ``rich.markup.render`` parses it; None
    where it holds a tag other than the opening and closing tags of :data:`PLAIN_STYLES` (rich's
    general markup: links, handlers, other styles, a closing tag that closes nothing)."""
    if "[" not in markup:
        return markup
    out: list[str] = []
    stack: list[str] = []
    position = 0
    for match in _RE_TAGS.finditer(markup):
        full, escapes, tag = match.groups()
        start, end = match.span()
        if start > position:
            out.append(markup[position:start].replace("\\[", "["))
        position = end
        if escapes:
            backslashes, escaped = divmod(len(escapes), 2)
            out.append("\\" * backslashes)
            if escaped:  # an escaped tag: its text
                out.append(full[len(escapes):].replace("\\[", "["))
                continue
        if tag.startswith("/"):
            name = tag[1:]
            if name == "":
                if not stack:
                    return None
                stack.pop()
            elif name in stack and name in PLAIN_STYLES:
                del stack[len(stack) - 1 - stack[::-1].index(name)]
            else:
                return None
        elif tag in PLAIN_STYLES:
            stack.append(tag)
        else:
            return None
    if position < len(markup):
        out.append(markup[position:].replace("\\[", "["))
    return "".join(out)


def rich_needed(file: Any, environ: Any = os.environ) -> bool:
    """Whether rich's Console must print to ``file``: it would style the text or choose its width
    by more than :class:`PlainConsole` repeats (rich's ``Console.is_terminal`` and ``size``)."""
    if sys.platform == "win32" or "IPython" in sys.modules or "idlelib" in sys.modules:
        return True
    tty_compatible = environ.get("TTY_COMPATIBLE", "")
    if tty_compatible == "1":
        return True
    force_color = environ.get("FORCE_COLOR")
    if tty_compatible != "0":
        if force_color is not None and force_color != "":
            return True
        try:
            if file.isatty():
                return True
        except (AttributeError, ValueError):
            return True
    return not (getattr(file, "encoding", "utf-8") or "utf-8").lower().startswith("utf")


class PlainConsole:
    """Prints as rich's ``Console(emoji=False)`` prints to a file that is not a terminal; the text it
    does not handle itself goes to such a Console (module docstring).

    Parameters
    ----------
    file : text stream, optional
        Where to print; ``sys.stdout`` at each print by default (as rich).
    """

    def __init__(self, file: TextIO | None = None) -> None:
        self._file = file
        self._rich: Any = None

    @property
    def file(self) -> TextIO:
        return self._file or sys.stdout

    @property
    def encoding(self) -> str:
        return (getattr(self.file, "encoding", "utf-8") or "utf-8").lower()

    @property
    def width(self) -> int:
        """Rich's width: ``COLUMNS``, else the size of the first of stdin, stdout and stderr that is a
        terminal, else 80."""
        columns = os.environ.get("COLUMNS")
        if columns is not None and columns.isdigit():
            return int(columns)
        width = None
        for fd in (0, 1, 2):
            try:
                width = os.get_terminal_size(fd).columns
            except (AttributeError, ValueError, OSError):
                continue
            break
        return width or 80

    def rich(self) -> Any:
        """Rich's Console printing to the same file (imported and made once, when first needed)."""
        if self._rich is None:
            from rich.console import Console

            self._rich = Console(emoji=False, file=self._file)
        return self._rich

    def print(self, *objects: Any, sep: str = " ", end: str = "\n", highlight: bool | None = None,
              soft_wrap: bool | None = None, markup: bool | None = None, **options: Any) -> None:
        """``Console.print``: plain text written here; whatever else, by rich's Console."""
        text = self._plain(objects, end, soft_wrap, markup, options)
        if text is None:
            self.rich().print(*objects, sep=sep, end=end, highlight=highlight, soft_wrap=soft_wrap,
                              markup=markup, **options)
            return
        self.file.write(text)
        self.file.flush()

    def _plain(self, objects, end, soft_wrap, markup, options) -> str | None:
        if not objects:
            return "\n"  # rich prints a new line, whatever ``end``
        if options or len(objects) > 1 or not isinstance(objects[0], str) or _CONTROL.search(end):
            return None
        text = objects[0] if markup is False else plain_markup(objects[0])
        if text is None or _CONTROL.search(text):
            return None
        if not soft_wrap:
            width = self.width
            if any(cell_len(line) > width for line in text.split("\n")):
                return None  # rich wraps it
        return text + end


def make_console() -> Any:
    """The console of a command's output on stdout: rich's where it styles or must choose (see
    :func:`rich_needed`), else :class:`PlainConsole`."""
    if rich_needed(sys.stdout):
        from rich.console import Console

        return Console(emoji=False)
    return PlainConsole()
