"""The design report (rfob_cli.report, ``rfob report``): the page, the command, and the page in a real browser.

* the renderer: every section of ``SECTIONS`` (a ``<section id>``, in order), every image a decodable
  embedded PNG, no script and no external URL, hostile text escaped, the numbers of the tables equal
  to those of the result objects (each number cell carries its exact value in ``data-value``);
* the command (typer's CliRunner, and the entry point in a subprocess where a test needs it): exit
  codes 0/1/2, one stderr line for bad input with nothing written, ``--json`` against its schema,
  ``--design FILE``, ``--ts/--delay``, matplotlib missing;
* the page in Debian's Chromium (``apt-get install chromium``; ``.ci/run`` installs it), driven by
  Playwright pointed at ``/usr/bin/chromium`` (no browser download): it loads with no console error
  and no page error, every section is visible and every ``<img>`` decoded (naturalWidth > 0).  It
  skips only where Chromium is absent and ``CI`` is not set; under CI a missing browser fails.
"""

from __future__ import annotations

import base64
import json
import os
import re
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from typer.testing import CliRunner

import rfob_cli as api
from rfob_cli.cli.app import app
from rfob_cli.errors import MissingExtraError
from rfob_cli.report.html import FIGURES, SECTIONS, render_html

from helpers import parse_report as parse

runner = CliRunner()
SECTION_IDS = [sid for sid, _ in SECTIONS]
INFEASIBLE = dict(env="stiff", k_env=1e10, gv=1.0, mass=1e-4)
INFEASIBLE_ARGS = ["--env", "stiff", "--k-env", "1e10", "--gv", "1", "--mass", "1e-4"]
OUT_DIR = Path(__file__).parent / "output"  # screenshots of the browser test (ignored by git)


def value(cell: tuple[str, str | None]) -> float:
    assert cell[1] is not None, f"cell {cell[0]!r} carries no data-value"
    return float(cell[1])


def png_size(data: bytes) -> tuple[int, int]:
    """Width and height from a PNG's IHDR chunk (after checking the signature)."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def feasible():
    report = api.gather_report(api.design(), command="rfob report --output x.html")
    return report, render_html(report)


@pytest.fixture(scope="module")
def infeasible():
    report = api.gather_report(api.design(**INFEASIBLE), command="rfob report")
    return report, render_html(report)


# ---------------------------------------------------------------- the renderer


def test_every_section_present_in_order_with_a_heading(feasible):
    report, page = feasible
    p = parse(page)
    assert p.sections == SECTION_IDS
    for sid, heading in SECTIONS:
        assert re.search(rf'<section id="{sid}"><h2>{re.escape(heading.replace(">", "&gt;"))}</h2>', page), sid
    assert report.ok and 'class="verdict ok"' in page


def test_every_image_is_an_embedded_png(feasible):
    _, page = feasible
    p = parse(page)
    assert p.figures == list(FIGURES)
    assert len(p.images) == len(FIGURES)
    for img in p.images:
        assert img["alt"]
        prefix = "data:image/png;base64,"
        assert img["src"].startswith(prefix)
        width, height = png_size(base64.b64decode(img["src"][len(prefix):], validate=True))
        assert width > 200 and height > 200


def test_self_contained_no_script_no_external_url(feasible):
    _, page = feasible
    p = parse(page)
    assert "script" not in p.tags and "link" not in p.tags and "iframe" not in p.tags
    for attr in re.findall(r'(?:src|href)="([^"]*)"', page):
        assert attr.startswith(("data:image/png;base64,", "#")), attr
    assert "url(" not in page.split("</style>")[0]  # no stylesheet fetch either


def test_hostile_text_is_escaped(feasible):
    report, _ = feasible
    from dataclasses import replace

    evil = '<script>alert(1)</script>"><img src=x onerror=alert(2)>&amp;'
    page = render_html(replace(report, command=evil, source=evil, export_error=None,
                               warnings=(evil,)))
    p = parse(page)
    assert "script" not in p.tags
    assert len(p.images) == len(FIGURES)  # no img smuggled in
    assert "onerror" not in "".join(k for img in p.images for k in img)
    escaped = "&lt;script&gt;alert(1)&lt;/script&gt;&quot;&gt;&lt;img src=x onerror=alert(2)&gt;&amp;amp;"
    assert page.count(escaped) == 3  # command, source, warning


def test_numbers_are_those_of_the_result_objects(feasible):
    report, page = feasible
    p = parse(page)
    loop, perf, sampled = report.loop, report.performance, report.check.sampled
    assert value(p.row("design", "C_f (force gain)")[1]) == loop.c_f_per_kg
    assert value(p.row("design", "g_DOB")[1]) == loop.g_dob_rad_s
    assert value(p.row("design", "xi")[1]) == report.design.xi
    assert value(p.row("inputs", "sample time Ts")[1]) == loop.sample_time_s
    # the shown text is the rounded value of the exact one
    assert p.row("design", "C_f (force gain)")[1][0] == f"{loop.c_f_per_kg:.5g} 1/kg"
    # constraints: each row's value and slack
    items = tuple(report.design.constraints) + tuple(report.check.implementation_checks)
    rows = p.rows["constraints"][1:]
    assert len(rows) == len(items)
    for row, c in zip(rows, items):
        assert row[0][0] == c.description
        assert value(row[1]) == c.value
        if c.margin is not None:
            assert value(row[3]) == c.margin
        assert row[4][0] == ("pass" if c.ok else "FAIL")
    # continuous poles: eq. (28), the cancelled modes, with the velocity filter
    d = report.design
    s_rows = [r for r in p.rows["poles"] if len(r) == 2 and r[0][1] is not None]
    want = [*d.poles, *d.cancelled_poles, *d.poles_with_velocity_filter]
    assert [complex(value(a), value(b)) for a, b in s_rows] == [complex(z) for z in want]
    # sampled poles: z and s = ln(z)/Ts
    z_rows = [r for r in p.rows["poles"] if len(r) == 5 and r[0][1] is not None]
    assert [complex(value(r[0]), value(r[1])) for r in z_rows] == list(sampled.poles_z)
    assert [value(r[3]) for r in z_rows] == [s.real for s in sampled.poles_s]
    # margins, both columns
    gm = p.row("margins", "gain margin (increase)")
    assert value(gm[1]) == perf.margins_with_velocity_filter.gain_increase_margin
    assert value(gm[2]) == perf.margins_sampled.gain_increase_margin
    assert value(p.row("margins", "modulus margin 1/max|S|")[2]) == perf.margins_sampled.modulus_margin
    # the three predicted models
    settle = p.row("predicted", "settling time 2 %")
    assert [value(c) for c in settle[1:]] == [m.settling_time_s for m in perf.models]
    # the simulated step against the model
    sim = p.row("simulation", "overshoot")
    v = report.validation
    assert [value(c) for c in sim[1:]] == [v.estimate_info.overshoot_percent, v.true_info.overshoot_percent,
                                            v.model_info.overshoot_percent]
    assert value(p.row("root-locus", "critical C_f")[1]) == report.stability.critical_c_f
    # the exported controller's coefficients
    co = report.export.coefficients
    assert value(p.row("controller", "c_f_per_kg")[1]) == co.c_f_per_kg
    assert p.row("controller", "DOB Q-filter g_DOB/(s+g_DOB)")[4][0] == f"{co.dob.pole:.10g}"
    assert f"{co.dob.pole:.10g} (q_D + " in page  # the update law with its numbers


def test_reproduce_section_has_version_command_and_loop(feasible):
    report, page = feasible
    section = page.split('<section id="reproduce">')[1].split("</section>")[0]
    assert f"rfob {api.__version__}" in section
    assert "rfob report --output x.html" in section
    loop_json = section.split("<pre>")[2].split("</pre>")[0].replace("&quot;", '"')
    assert json.loads(loop_json)["c_f_per_kg"] == report.loop.c_f_per_kg


def test_infeasible_report_keeps_every_section_and_says_why(infeasible):
    report, page = infeasible
    assert not report.ok and report.loop is None
    p = parse(page)
    assert p.sections == SECTION_IDS
    assert p.images == []
    assert 'class="verdict bad"' in page
    assert "no feasible design: " in page and "too stiff for this velocity filter" in page
    assert value(p.row("inputs", "environment stiffness K_env")[1]) == 1e10


def test_a_loop_without_design_is_reported_as_read(feasible):
    report, _ = feasible
    r = api.gather_report(report.loop, source="design file d.json")
    page = render_html(r)
    assert r.design is None and r.ok
    assert "the loop as read from the design file d.json: nothing was chosen here" in page
    p = parse(page)
    assert value(p.row("design", "C_f (force gain)")[1]) == report.loop.c_f_per_kg
    assert len(p.images) == len(FIGURES)


def test_reasons_follow_the_findings(feasible):
    report, _ = feasible
    from dataclasses import replace

    broken = replace(report, export=None, export_error="the sample time is too long",
                     validation=replace(report.validation, validated=False, reasons=("overshoot",)))
    assert broken.reasons == ("the simulated step does not follow the model: overshoot",
                              "no controller export: the sample time is too long")
    page = render_html(broken)
    assert "no export: the sample time is too long" in page and 'class="verdict bad"' in page


def test_without_matplotlib_a_missing_extra_error(feasible, infeasible, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(MissingExtraError, match="install the plot extra"):
        render_html(feasible[0])
    assert render_html(infeasible[0]).startswith("<!DOCTYPE html>")  # nothing to draw: no matplotlib needed


# ---------------------------------------------------------------- the command


def run(*args):
    return runner.invoke(app, ["report", *args])


def test_cli_writes_the_page_exit_0(tmp_path):
    out = tmp_path / "r.html"
    r = run("--output", str(out))
    assert r.exit_code == 0, r.stderr
    assert r.stdout == f"wrote {out}\n" and r.stderr == ""
    page = out.read_text(encoding="utf-8")
    assert parse(page).sections == SECTION_IDS
    assert f"rfob report --output {out}" in page


def test_cli_json_summary_validates(tmp_path):
    from test_schemas import errors

    out = tmp_path / "r.html"
    r = run("--ts", "2e-4", "--delay", "1", "--output", str(out), "--json")
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    assert errors("report", doc) == []
    assert doc["ok"] is True and doc["result"]["sections"] == SECTION_IDS and doc["result"]["figures"] == 3
    assert doc["loop"]["sample_time_s"] == 2e-4 and doc["loop"]["delay_samples"] == 1
    page = out.read_text(encoding="utf-8")
    assert "Sampled (Ts = 0.0002 s, delay 1)" in page
    assert "rfob report --ts 0.0002 --delay 1 --output" in page


def test_cli_infeasible_still_writes_the_page_exit_1(tmp_path):
    out = tmp_path / "r.html"
    r = run(*INFEASIBLE_ARGS, "--output", str(out))
    assert r.exit_code == 1
    assert r.stderr.startswith("rfob: no feasible design: ") and r.stderr.count("\n") == 1
    assert 'class="verdict bad"' in out.read_text(encoding="utf-8")


def test_cli_design_file(tmp_path):
    design = tmp_path / "d.json"
    design.write_text(runner.invoke(app, ["design", "--env", "stiff", "--json"]).stdout)
    out = tmp_path / "r.html"
    r = run("--design", str(design), "--ts", "2e-4", "--output", str(out), "--json")
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["loop"]["env"] == "stiff" and doc["loop"]["sample_time_s"] == 2e-4
    assert f"source: design file {design}" in out.read_text(encoding="utf-8")


@pytest.mark.parametrize("args, pattern", [
    ([], "--output: required"),
    (["--output", "{tmp}/r.html", "--mass", "-1"], "--mass: must be a finite number > 0 kg, got -1"),
    (["--output", "{tmp}/r.html", "--duration", "0"], "--duration: 0.0 is invalid"),
    (["--output", "{tmp}/r.html", "--delay", "9"], "--delay: 9 is invalid"),
    (["--output", "{tmp}/r.html", "--ts", "-1"], "--ts: must be a finite number > 0"),
    (["--output", "{tmp}/r.html", "--env", "stiff", "--d-env", "3"], "--d-env: the stiff environment"),
    (["--output", "{tmp}/no/such/dir/r.html"], "does not exist"),
    (["--output", "{tmp}"], "--output: "),
    (["--output", "{tmp}/r.html", "--design", "{tmp}/missing.json"], "--design"),
])
def test_cli_bad_input_one_line_exit_2_nothing_written(tmp_path, args, pattern):
    r = run(*[a.replace("{tmp}", str(tmp_path)) for a in args])
    assert r.exit_code == 2, r.stdout + r.stderr
    assert pattern in r.stderr, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert r.stdout == ""
    assert not (tmp_path / "r.html").exists()


def test_cli_design_file_with_design_options_is_bad_input(tmp_path):
    design = tmp_path / "d.json"
    design.write_text(runner.invoke(app, ["design", "--json"]).stdout)
    r = run("--design", str(design), "--mass", "0.3", "--output", str(tmp_path / "r.html"))
    assert r.exit_code == 2 and "give the design file or the design options, not both" in r.stderr


def test_cli_help_names_the_output_and_the_exit_codes():
    r = run("--help")
    assert r.exit_code == 0
    text = " ".join(r.stdout.split())
    for word in ("--output", "--design", "--ts", "--delay", "--duration", "--objective", "--config", "--json",
                 "Exit code 0", "exits 1", "2: bad input"):
        assert word in text, word


def test_cli_without_matplotlib_one_line_and_the_old_file_kept(tmp_path):
    out = tmp_path / "r.html"
    out.write_text("old report")
    code = ("import sys; sys.modules['matplotlib'] = None; sys.argv = ['rfob'] + sys.argv[1:]; "
            "from rfob_cli.cli.app import main; main()")
    r = subprocess.run([sys.executable, "-c", code, "report", "--output", str(out)],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.startswith("rfob: error: plots need matplotlib; install the plot extra: ")
    assert r.stderr.count("\n") == 1
    assert out.read_text() == "old report" and [p.name for p in tmp_path.iterdir()] == ["r.html"]


def test_cli_start_up_imports_no_report_module():
    # `rfob design` start-up is unchanged: the report, matplotlib and scipy load only inside `rfob report`
    code = ("import sys, rfob_cli.cli.app; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('matplotlib', 'scipy') "
            "or m.startswith('rfob_cli.report')]; print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr


# ---------------------------------------------------------------- the page in a real browser

CHROMIUM = Path("/usr/bin/chromium")
BROWSER_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _browser_or_skip():
    """Playwright and Debian's Chromium; a skip only off CI (under CI a missing browser is a failure)."""
    if not CHROMIUM.exists():
        if os.environ.get("CI"):
            pytest.fail(f"{CHROMIUM} is missing under CI: .ci/run installs Debian's chromium")
        pytest.skip(f"{CHROMIUM} not installed (apt-get install chromium; .ci/run does it)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        if os.environ.get("CI"):
            raise
        pytest.skip("playwright not installed (pip install '.[test]')")
    return sync_playwright


@pytest.mark.parametrize("case", ["feasible", "infeasible"])
def test_page_in_headless_chromium(case, tmp_path):
    sync_playwright = _browser_or_skip()
    out = tmp_path / "report.html"
    args = INFEASIBLE_ARGS if case == "infeasible" else []
    r = run(*args, "--output", str(out))
    assert r.exit_code == (1 if case == "infeasible" else 0), r.stderr
    problems: list[str] = []
    with sync_playwright() as pw, tempfile.TemporaryDirectory() as profile:
        context = pw.chromium.launch_persistent_context(
            profile, executable_path=str(CHROMIUM), headless=True, args=BROWSER_ARGS,
            viewport={"width": 1200, "height": 900})
        try:
            page = context.new_page()
            page.on("console", lambda m: problems.append(f"console {m.type}: {m.text}")
                    if m.type in ("error", "warning") else None)
            page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
            page.on("requestfailed", lambda q: problems.append(f"request failed: {q.url}"))
            response = page.goto(out.as_uri(), wait_until="load")
            assert response is None or response.ok
            assert page.title().startswith("rfob design report: ")
            assert page.evaluate("[...document.querySelectorAll('section')].map(s => s.id)") == SECTION_IDS
            for sid in SECTION_IDS:
                section = page.locator(f"section#{sid}")
                assert section.is_visible(), sid
                assert section.locator("h2").inner_text() == dict(SECTIONS)[sid]
                box = section.bounding_box()
                assert box is not None and box["width"] > 300 and box["height"] > 40, (sid, box)
            images = page.evaluate(
                "[...document.images].map(i => [i.closest('figure').id, i.complete, i.naturalWidth, "
                "i.naturalHeight, i.getBoundingClientRect().width])")
            want = [] if case == "infeasible" else list(FIGURES)
            assert [i[0] for i in images] == want
            for fig, complete, width, height, shown in images:
                assert complete and width > 200 and height > 200 and shown > 200, (fig, width, height, shown)
            verdict = page.locator("#verdict")
            assert verdict.is_visible()
            assert ("no feasible design" in verdict.inner_text()) is (case == "infeasible")
            OUT_DIR.mkdir(exist_ok=True)
            page.screenshot(path=str(OUT_DIR / f"report_{case}.png"), full_page=True)
        finally:
            context.close()
    assert problems == []
