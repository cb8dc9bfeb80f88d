"""Privacy benchmark (thesis ch. 6): violations and functional coverage without privacy, with
the penalty and in forbid mode, on ``tintic-mill`` with a private strip beside the AOI.

The strip lies 5 m east of the AOI's bounding box, from 20 m inside its south edge to 20 m
inside its north edge, out to 3 m before the terrain's edge (about 38 m x 170 m).  "none" is
``privacy.mode = "audit"``: the optimiser ignores the zone and the audit counts what it sees.
Targets: 0 violations in forbid mode, with at most 5 percentage points of functional coverage
lost against the run without privacy.

    .venv/bin/python benchmarks/privacy.py [--generations 2000] [--photos 80] [--cell 1]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from voar.config import load_job
from voar.pipeline import run_job
from voar.inputs import site_for

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"
MODES = ("audit", "penalty", "forbid")


def strip_beside_the_aoi(overrides) -> str:
    """The private strip as a TOML inline polygon of [lon, lat] pairs."""
    site = site_for(load_job(DEMO, overrides))
    xmin, ymin, xmax, ymax = site.aoi_local.bounds
    tx1 = site.terrain.bounds_m[2]
    xs, ys = [xmax + 5, tx1 - 3, tx1 - 3, xmax + 5], [ymin + 20, ymin + 20, ymax - 20, ymax - 20]
    lon, lat = site.frame.to_lonlat(np.array(xs), np.array(ys))
    return "[" + ", ".join(f"[{a:.8f}, {b:.8f}]" for a, b in zip(lon, lat)) + "]"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generations", type=int, default=2000)
    ap.add_argument("--photos", type=int, default=80)
    ap.add_argument("--cell", type=float, default=1.0)
    args = ap.parse_args()
    base = [f"site.cell_m={args.cell}", f"optimizer.generations={args.generations}", f"network.photos={args.photos}"]
    zone = f"privacy.zones=[{{name = \"neighbour\", polygon = {strip_beside_the_aoi(base)}}}]"
    rows = {}
    with tempfile.TemporaryDirectory() as store:
        for mode in MODES:
            t0 = time.perf_counter()
            result = run_job(load_job(DEMO, [*base, zone, f'privacy.mode="{mode}"']), store_root=Path(store))
            s = result.summary
            rows[mode] = dict(
                wall=time.perf_counter() - t0, fc=s["metrics"]["functional_coverage"], cov=s["metrics"]["coverage"],
                flight=s["route"]["flight_time_s"], **{**s["privacy"], "repairs": len(s["privacy"]["repairs"])},
            )
            print(f"  ... {mode} done", flush=True)
    ref = rows["audit"]["fc"]
    print()
    print(f"Ratios and differences (same run; {args.photos} photos, {args.generations} generations, {args.cell:g} m cells)")
    print(f"{'mode':<9} {'violated':>9} {'by photos':>10} {'in transit':>11} {'func. cov.':>11} {'loss (pp)':>10} {'flight/none':>12}")
    for mode, r in rows.items():
        print(
            f"{mode if mode != 'audit' else 'none':<9} {r['violated']:>9d} {r['violated_by_photos']:>10d} {r['violated_in_transit']:>11d} "
            f"{100 * r['fc']:>10.1f}% {100 * (ref - r['fc']):>10.1f} {r['flight'] / rows['audit']['flight']:>12.3f}"
        )
    print()
    print("Absolute")
    print(f"{'mode':<9} {'sectors':>8} {'coverage':>9} {'flight min':>11} {'transit checks':>15} {'repairs':>8} {'wall s':>7}")
    for mode, r in rows.items():
        print(
            f"{mode if mode != 'audit' else 'none':<9} {r['sectors']:>8d} {100 * r['cov']:>8.1f}% {r['flight'] / 60:>11.2f} "
            f"{r['transit_checks']:>15d} {r['repairs']:>8d} {r['wall']:>7.1f}"
        )


if __name__ == "__main__":
    main()
