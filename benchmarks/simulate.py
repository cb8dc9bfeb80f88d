"""Simulation benchmark: plan the demo (or take a recorded run), run `voar simulate` on it, and
print the model each network gives (the judge's verdict) and where the time goes.

Targets (issue 13): the quick profile within 60 s for a small AOI, the full profile within
8 minutes for the demo's 80 photos on 2 cores.

    .venv/bin/python benchmarks/simulate.py [--profile quick|full] [--run RUN_ID --store DIR]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from voar.config import load_job
from voar.pipeline import run_job
from voar.simulate.profiles import get_profile
from voar.simulate.run import simulate_run
from voar.store import RunStore

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"
STAGES = ("visibility", "render", "sfm", "dense", "measure")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="quick", choices=["quick", "full"])
    ap.add_argument("--run", help="A recorded run to simulate (default: plan the demo first).")
    ap.add_argument("--store", type=Path, help="The store holding --run.")
    args = ap.parse_args()
    if args.run:
        store, run_id = RunStore(args.store or "runs"), args.run
    else:
        root = Path(tempfile.mkdtemp(prefix="voar-bench-sim-"))
        result = run_job(load_job(DEMO), store_root=root)
        store, run_id = RunStore(root), result.run_id
    t = time.perf_counter()
    report, folder = simulate_run(store, run_id, get_profile(args.profile))
    wall = time.perf_counter() - t
    nets = report["networks"]

    def pct(v):
        return "-" if v is None else f"{100 * v:.1f}%"

    print(f"\nsimulate {run_id} ({report['site']}, profile {args.profile}): {wall:.0f} s in all\n")
    print(f"| measure | {' | '.join('optimised' if k == 'plan' else 'standard grid' for k in nets)} |")
    print("|---|" + "---|" * len(nets))
    rows = [
        ("registered", lambda r: f"{r['registered']}/{r['photos']}"),
        ("model points", lambda r: f"{r['accuracy']['n_points']:,}"),
        ("mean error", lambda r: f"{100 * r['accuracy']['mean_m']:.1f} cm"),
        ("p95 error", lambda r: f"{100 * r['accuracy']['p95_m']:.1f} cm"),
        (
            "complete 10 cm ground / roof / wall",
            lambda r: " / ".join(pct((r["completeness"]["by_class"].get(c) or {}).get("10cm")) for c in ("ground", "roof", "wall")),
        ),
        ("complete 5 / 10 / 20 cm", lambda r: " / ".join(pct(r["completeness"][k]) for k in ("5cm", "10cm", "20cm"))),
    ]
    for name, fn in rows:
        print(f"| {name} | {' | '.join(fn(r) for r in nets.values())} |")
    print("\n| stage (s) | " + " | ".join(nets) + " |")
    print("|---|" + "---|" * len(nets))
    for stage in STAGES:
        cells = " | ".join(f"{r['timings_s'].get(stage, 0.0):.1f}" for r in nets.values())
        print(f"| {stage} | {cells} |")
    print(f"\nfiles in {folder}")


if __name__ == "__main__":
    main()
