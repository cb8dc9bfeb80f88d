"""Privacy benchmark (thesis ch. 6, issue 17): what forbid mode costs in coverage and flight time
against audit mode, on three built-in sites, with every surface point of the zone checked.

Zones:
- tintic-mill: a strip 5 m east of the AOI's bounding box, 20 m in from its south and north
  edges, out to 3 m before the terrain's edge (about 38 m x 170 m, outside the AOI);
- amsterdam-ahn3: the terrain east of the AOI as far as the raster reaches (about 4 m x 50 m,
  the issue's strip);
- minnesota-lidar: a 40 m x 40 m yard in the middle of the AOI.

"audit" is ``privacy.mode = "audit"``: the optimiser ignores the zone and the audit counts what it
sees.  Targets: 0 private points seen and nothing flown over in forbid mode; the coverage it
costs is reported, not bounded.

    .venv/bin/python benchmarks/privacy.py [--generations 1000] [--sites tintic-mill ...] [--modes audit forbid]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from voar.config import load_job
from voar.inputs import site_for
from voar.pipeline import run_job

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"
MODES = ("audit", "penalty", "forbid")


def polygon_toml(site, xs, ys) -> str:
    lon, lat = site.frame.to_lonlat(np.array(xs, float), np.array(ys, float))
    return "[" + ", ".join(f"[{a:.8f}, {b:.8f}]" for a, b in zip(lon, lat)) + "]"


def mill_strip(site) -> str:
    xmin, ymin, xmax, ymax = site.aoi_local.bounds
    tx1 = site.terrain.bounds_m[2]
    return polygon_toml(site, [xmax + 5, tx1 - 3, tx1 - 3, xmax + 5], [ymin + 20, ymin + 20, ymax - 20, ymax - 20])


def amsterdam_strip(site) -> str:
    _, _, xmax, _ = site.aoi_local.bounds
    _, ty0, tx1, ty1 = site.terrain.bounds_m
    return polygon_toml(site, [xmax, tx1, tx1, xmax], [ty0, ty0, ty1, ty1])


def minnesota_yard(site) -> str:
    c = site.aoi_local.centroid
    return polygon_toml(site, [c.x - 20, c.x + 20, c.x + 20, c.x - 20], [c.y - 20, c.y - 20, c.y + 20, c.y + 20])


SITES = {
    "tintic-mill": (80, mill_strip),
    "amsterdam-ahn3": (30, amsterdam_strip),
    "minnesota-lidar": (80, minnesota_yard),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generations", type=int, default=1000)
    ap.add_argument("--sites", nargs="+", default=list(SITES), choices=list(SITES))
    ap.add_argument("--modes", nargs="+", default=list(MODES), choices=list(MODES))
    args = ap.parse_args()
    rows = {}
    with tempfile.TemporaryDirectory() as store:
        for name in args.sites:
            photos, zone_of = SITES[name]
            base = [f'site.demo="{name}"', f"optimizer.generations={args.generations}", f"network.photos={photos}"]
            zone = f'privacy.zones=[{{name = "neighbour", polygon = {zone_of(site_for(load_job(DEMO, base)))}}}]'
            for mode in args.modes:
                t0 = time.perf_counter()
                result = run_job(load_job(DEMO, [*base, zone, f'privacy.mode="{mode}"']), store_root=Path(store))
                s = result.summary
                rows[(name, mode)] = dict(
                    photos=photos,
                    wall=time.perf_counter() - t0,
                    fc=s["metrics"]["functional_coverage"],
                    cov=s["metrics"]["coverage"],
                    flight=s["route"]["flight_time_s"],
                    **{**s["privacy"], "repairs": len(s["privacy"]["repairs"])},
                )
                print(f"  ... {name} {mode} done", flush=True)
    print()
    print(f"Ratios and differences (same run; {args.generations} generations; against audit mode on the same site)")
    print(
        f"{'site':<16} {'mode':<8} {'points seen':>12} {'sectors':>8} {'over':>5} {'func. cov.':>11} {'loss (pp)':>10} {'flight/audit':>13}"
    )
    for (name, mode), r in rows.items():
        ref = rows.get((name, "audit"))
        loss = f"{100 * (ref['fc'] - r['fc']):>10.1f}" if ref else f"{'-':>10}"
        flight = f"{r['flight'] / ref['flight']:>13.3f}" if ref else f"{'-':>13}"
        over = r["photos_over_zones"] + r["legs_over_zones"]
        print(
            f"{name:<16} {mode:<8} {r['samples_seen']:>6d}/{r['samples']:<5d} {r['sectors_touched']:>3d}/{r['sectors']:<4d} {over:>5d} "
            f"{100 * r['fc']:>10.1f}% {loss} {flight}"
        )
    print()
    print("Absolute")
    print(
        f"{'site':<16} {'mode':<8} {'photos':>6} {'coverage':>9} {'flight min':>11} {'nearest m':>10} {'transit checks':>15} {'repairs':>8} {'wall s':>7}"
    )
    for (name, mode), r in rows.items():
        nearest = f"{r['nearest_view_m']:>10.1f}" if r["nearest_view_m"] is not None else f"{'-':>10}"
        print(
            f"{name:<16} {mode:<8} {r['photos']:>6d} {100 * r['cov']:>8.1f}% {r['flight'] / 60:>11.2f} {nearest} "
            f"{r['transit_checks']:>15d} {r['repairs']:>8d} {r['wall']:>7.1f}"
        )


if __name__ == "__main__":
    main()
