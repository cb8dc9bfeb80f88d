"""The run report: written by every plan, rewritten by ``voar report``, opened in a real browser.

The browser is Debian's Chromium (``make test`` installs it where it can), driven by Playwright,
with every request that is not the file itself refused: the page must need nothing else.
Where Chromium or Playwright is missing the browser test skips with one line, and fails
instead when ``VOAR_REQUIRE_BROWSER=1`` (as ``.ci/run`` sets it).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import stat
from pathlib import Path

import pytest

from voar.report.page import SECTIONS

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
SMALL = ["--set", "optimizer.generations=10", "--set", "site.cell_m=3", "--set", "network.photos=30"]
#: What the page may not miss, the privacy and tiles sections aside (this job has no zones and one tile).
EXPECTED = [sid for sid, _ in SECTIONS if sid not in ("privacy", "tiles", "simulation")]


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    from conftest import run_cli_module

    root = tmp_path_factory.mktemp("report")
    store = root / "store"
    # Not --quiet: stderr is no terminal here, so the plan prints progress lines (test below).
    code, out, err = run_cli_module(["demo", "--json", *SMALL, "--set", f'store.path="{store}"'])
    assert code == 0, err
    summary = json.loads(out)
    return store, summary["run_id"], Path(summary["run_dir"]), err


def test_a_plan_without_a_terminal_prints_progress_lines(planned):
    stderr = planned[3]
    lines = [line for line in stderr.splitlines() if line.startswith("voar-progress: ")]
    assert lines, stderr
    assert re.match(r"voar-progress: 10/10 generations, best score [\d,]+ \(functional coverage [\d.]+%\), ", lines[-1]), lines[-1]
    assert all(re.search(r"\d+/10 generations, .*eval/s, \d+ s elapsed", line) for line in lines)
    assert "\x1b[" not in stderr  # no terminal codes in a log


@pytest.mark.parametrize("value", ["soon", "-1", "nan"])
def test_a_bad_progress_interval_is_one_sentence(value, monkeypatch, cli):
    monkeypatch.setenv("VOAR_PROGRESS_S", value)
    code, _, err = cli("demo", "--set", "optimizer.generations=1", "--set", "site.cell_m=5", "--set", 'store.path="/nonexistent/never"')
    assert code == 2 and "VOAR_PROGRESS_S" in err and err.count("\n") == 1
    assert not Path("/nonexistent/never").exists()


def test_progress_lines_come_at_most_every_interval_and_always_last():
    from voar.progress import ProgressLines

    class Island:
        def __init__(self, best, coverage):
            self.history = [{"best": best, "best_functional_coverage": coverage}]
            self.evaluations = 100

    said, now = [], [0.0]
    lines = ProgressLines(said.append, interval_s=5.0, clock=lambda: now[0])
    for t, done in ((0, 1), (1, 2), (4.9, 3), (5.0, 4), (7, 5), (8, 10)):
        now[0] = t
        lines.update(done, 10, [Island(1200.0, 0.9), Island(1234.4, 0.5)], elapsed_s=t + 1.0)
    assert [line.split()[1] for line in said] == ["1/10", "4/10", "10/10"]
    # The best island's score and its network's coverage (not the best coverage of any island).
    assert "best score 1,234 (functional coverage 50.0%), 33 eval/s" in said[1]
    assert said[1].endswith("6 s elapsed, up to 9 s left") and "left" not in said[2]


def _sections(text: str) -> list[str]:
    return re.findall(r'<section id="([a-z0-9]+)"', text)


def test_every_plan_writes_a_report_that_needs_nothing_else(planned):
    _, _, run_dir, _ = planned
    page = run_dir / "report.html"
    text = page.read_text(encoding="utf-8")
    assert _sections(text) == EXPECTED
    assert page.stat().st_size < 15e6
    # Nothing is fetched: no script, picture, style or frame from anywhere but the page (the
    # browser test below refuses every request; plotly.js itself holds map-tile addresses).
    markup = re.sub(r"<script>.*?</script>", "", text, flags=re.S)
    assert not re.search(r'(?:src|href)\s*=\s*["\'](?:https?:)?//', markup)
    assert "<script src" not in text and "cdn.plot.ly" not in markup
    # One copy of plotly.js, and the pictures inside the page.
    assert text.count("<script>") >= 1 and text.count("data:image/png;base64,") >= 4
    # The page is the user's to send: readable as any file they would make.
    assert page.stat().st_mode & stat.S_IRGRP
    summary = json.loads((run_dir / "summary.json").read_text())
    assert "report" in summary["timings_s"]
    # The summary names the aircraft the route was timed for and the photos taken on the move.
    route = summary["route"]
    assert f"{route['photos_on_the_move']} of {summary['metrics']['photos']}" in text
    assert f"{route['aircraft']}, {route['speed_mps']:g} m/s" in text


def test_voar_report_rewrites_the_page_and_refuses_bad_input(planned, tmp_path, cli):
    store, run_id, run_dir, _ = planned
    before = sorted(p.name for p in store.iterdir())
    out = tmp_path / "sent" / "survey.html"
    code, stdout, err = cli("report", run_id, "--store", store, "--out", out)
    assert code == 0, err
    assert str(out) in stdout and _sections(out.read_text(encoding="utf-8")) == EXPECTED
    code, _, err = cli("report", "20990101T000000Z-nothing-000000", "--store", store)
    assert code == 2 and err.startswith("voar: error: ") and err.count("\n") == 1
    code, _, err = cli("report", run_id, "--store", store, "--out", tmp_path)
    assert code == 2 and "directory" in err
    assert sorted(p.name for p in store.iterdir()) == before
    assert not list(tmp_path.glob(".*.tmp")) and not list((tmp_path / "sent").glob(".*"))


def _browser_or_skip():
    missing = []
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        missing.append("the Python package playwright (pip install playwright)")
    if CHROMIUM is None:
        missing.append("Chromium (apt-get install chromium)")
    if missing:
        reason = f"the report's browser test needs {' and '.join(missing)}"
        if os.environ.get("VOAR_REQUIRE_BROWSER") == "1":
            pytest.fail(reason + ", and VOAR_REQUIRE_BROWSER=1 says it must run")
        pytest.skip(reason)


def test_the_report_works_in_a_real_browser_with_the_network_blocked(planned, tmp_path):
    _browser_or_skip()
    from playwright.sync_api import sync_playwright

    _, _, run_dir, _ = planned
    page_path = (run_dir / "report.html").resolve()
    photos = json.loads((run_dir / "summary.json").read_text())["metrics"]["photos"]
    errors, failed, refused = [], [], []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=BROWSER_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("requestfailed", lambda r: failed.append(r.url))

            def only_the_file(route):
                if route.request.url == page_path.as_uri():
                    route.continue_()
                else:
                    refused.append(route.request.url)
                    route.abort()

            page.route("**/*", only_the_file)
            page.goto(page_path.as_uri(), wait_until="load")
            page.wait_for_function("document.body.dataset.figures === 'drawn'", timeout=60_000)
            ids = page.evaluate("[...document.querySelectorAll('section')].map(s => s.id)")
            cameras = page.evaluate("document.getElementById('plan3d-figure')._fullData.find(t => t.name === 'cameras')._length")
            traces = page.evaluate("document.getElementById('plan3d-figure')._fullData.map(t => t.type)")
            spots = page.locator("#qa table tbody tr").count()
            pictures = page.evaluate("[...document.images].filter(i => i.complete && i.naturalWidth > 0).length")
            page.screenshot(path=str(tmp_path / "report.png"), full_page=True)
            page.locator("#plan3d").screenshot(path=str(tmp_path / "plan3d.png"))
        finally:
            browser.close()
    assert errors == [] and failed == [] and refused == []
    assert ids == EXPECTED
    assert cameras == photos
    assert {"surface", "scatter3d"} <= set(traces)
    assert spots >= 1 and pictures >= 4
    assert (tmp_path / "report.png").stat().st_size > 50_000 and (tmp_path / "plan3d.png").stat().st_size > 20_000


#: Headless Chromium as root with no network: no sandbox, no background traffic, and WebGL in
#: software (SwiftShader) for the 3D view.
BROWSER_ARGS = [
    "--no-sandbox",
    "--disable-gpu-sandbox",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]
