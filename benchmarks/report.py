"""Report benchmark: the demo's report.html, its size and how fast headless Chromium opens it.

    .venv/bin/python benchmarks/report.py [--run RUN_DIR] [--repeats 5]

With ``--run`` the report of an existing run directory is opened; otherwise the demo job
(``jobs/demo-mill.toml``, as ``voar plan`` runs it) is planned first into a temporary store.
Goals (issue 14): under 15 MB, and open in under 3 s.  Each repeat opens the page in a new tab
of one browser, the network refused, and times the load event (text, tables and pictures shown;
figures are drawn after it) and the moment every figure is drawn, the 3D view last; "blank" is
an empty page opened the same way.  Headless Chromium has no GPU here, so its WebGL (the 3D
view) runs in software: a 3D scene takes about 2 s to start that a GPU starts at once.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import tempfile
import time
from pathlib import Path

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"
ARGS = [
    "--no-sandbox",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]
DRAWN = "document.body.dataset.figures === 'drawn'"


def plan_demo(store: Path) -> Path:
    from voar.config import load_job
    from voar.pipeline import run_job

    job = load_job(DEMO, [f'store.path="{store}"'])
    return run_job(job).run_dir


def only(uri: str):
    """A route handler letting through ``uri`` and refusing everything else."""

    def handle(route):
        route.continue_() if route.request.url == uri else route.abort()

    return handle


def open_times(page_path: Path, repeats: int) -> dict[str, list[float]]:
    """Seconds until the load event and until every figure is drawn, of the page and of a blank one."""
    from playwright.sync_api import sync_playwright

    blank = page_path.parent / ".blank.html"
    blank.write_text("<!DOCTYPE html><html><body><p>blank</p></body></html>", encoding="utf-8")
    times = {"blank": [], "loaded": [], "drawn": []}
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=shutil.which("chromium"), headless=True, args=ARGS)
            for _ in range(repeats):
                for path, drawn in ((blank, None), (page_path, DRAWN)):
                    tab = browser.new_page(viewport={"width": 1400, "height": 1000})
                    tab.route("**/*", only(path.resolve().as_uri()))
                    t = time.perf_counter()
                    tab.goto(path.resolve().as_uri(), wait_until="load")
                    times["blank" if drawn is None else "loaded"].append(time.perf_counter() - t)
                    if drawn is not None:
                        tab.wait_for_function(drawn, timeout=120_000)
                        times["drawn"].append(time.perf_counter() - t)
                    tab.close()
            browser.close()
    finally:
        blank.unlink(missing_ok=True)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    tmp = None
    if args.run is None:
        tmp = Path(tempfile.mkdtemp(prefix="voar-report-bench-"))
        t = time.perf_counter()
        run_dir = plan_demo(tmp / "store")
        print(f"planned the demo in {time.perf_counter() - t:.0f} s: {run_dir}")
    else:
        run_dir = args.run
    try:
        page = run_dir / "report.html"
        summary = json.loads((run_dir / "summary.json").read_text())
        times = open_times(page, args.repeats)
        med = {k: statistics.median(v) for k, v in times.items()}
        size_mb = page.stat().st_size / 1e6
        print(f"\n| measure ({summary['metrics']['photos']} photos, median of {args.repeats} opens) | value | goal |")
        print("|---|---|---|")
        print(f"| page shown (load event) / blank page's | {med['loaded'] / med['blank']:.1f}x | |")
        print(f"| every figure drawn / page shown | {med['drawn'] / med['loaded']:.1f}x | |")
        print(f"| page size | {size_mb:.1f} MB | < 15 MB {'ok' if size_mb < 15 else 'MISSED'} |")
        print(
            f"| page shown: text, tables, pictures (load event) | {med['loaded']:.2f} s | < 3 s {'ok' if med['loaded'] < 3 else 'MISSED'} |"
        )
        print(
            f"| every figure drawn, the 3D view last (WebGL in software) | {med['drawn']:.2f} s "
            f"({min(times['drawn']):.2f}-{max(times['drawn']):.2f}) | {'< 3 s ok' if med['drawn'] < 3 else 'over 3 s'} |"
        )
        print(f"| blank page | {med['blank']:.3f} s | |")
        print(f"| writing the page (in voar plan) | {summary['timings_s'].get('report', float('nan')):.2f} s | |")
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
