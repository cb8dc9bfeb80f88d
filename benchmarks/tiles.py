"""Tiled against untiled planning of a 25 ha site: evaluations per second, wall time, peak memory.

The vendored Minnesota LiDAR DEM (400 m square, 1 m) is mirrored into an 800 m square GeoTIFF
in a temporary folder and a 500 m x 500 m AOI (25 ha) centred on it; the same job (250 photos,
2 m cells, one island of 8, a few generations, threads) is planned whole (``tiles.mode =
"off"``) and in 2 x 2 tiles of 250 m.  Each plan runs in its own process so its peak RSS is
its own.  Prints ratios first (tiled / untiled), then each run's figures.

    .venv/bin/python benchmarks/tiles.py [--generations 10] [--photos 250] [--side 250]

GA evaluations per second: untiled, ``optimizer.evaluations`` over the islands' wall time
(``timings_s.optimise``, the greedy seed apart); tiled, the tiles' evaluations over the sum of
their islands' ``search_s``.  The search wall time is the greedy seed and the islands (tiled:
the tiles' seeds, islands and the seam pass).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import rasterio
from pyproj import Transformer

DEM = Path(__file__).parents[1] / "voar" / "site" / "data" / "dem_minnesota_lidar_1m_epsg26915.tif"

JOB = """
name = "minnesota-25ha"
[site]
aoi = "aoi.geojson"
dem = "dem.tif"
cell_m = 2.0
margin_m = 45.0
[camera]
far_m = 45.0
[network]
photos = {photos}
[optimizer]
seed = 1
population = 8
generations = {generations}
islands = 1
backend = "threads"
[tiles]
side_m = {side}
"""


def make_site(folder: Path) -> None:
    """The mirrored DEM and the 25 ha AOI in ``folder``."""
    with rasterio.open(DEM) as src:
        a, profile, t = src.read(1), src.profile, src.transform
    big = np.block([[a, a[:, ::-1]], [a[::-1], a[::-1, ::-1]]])
    profile.update(width=big.shape[1], height=big.shape[0])
    with rasterio.open(folder / "dem.tif", "w", **profile) as dst:
        dst.write(big.astype(profile["dtype"]), 1)
    cx, cy = t.c + 400.0, t.f - 400.0
    to_lonlat = Transformer.from_crs("EPSG:26915", "EPSG:4326", always_xy=True)
    ring = [list(to_lonlat.transform(cx + dx, cy + dy)) for dx, dy in [(-250, -250), (250, -250), (250, 250), (-250, 250), (-250, -250)]]
    feature = {"type": "Feature", "properties": {"name": "minnesota-25ha"}, "geometry": {"type": "Polygon", "coordinates": [ring]}}
    (folder / "aoi.geojson").write_text(json.dumps(feature))


#: The child plans, then reports its own peak RSS (kB) on its last stderr line.
CHILD = (
    "import resource, runpy, sys\n"
    "try:\n"
    "    runpy.run_module('voar.cli', run_name='__main__')\n"
    "finally:\n"
    "    print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)\n"
)


def plan(folder: Path, mode: str) -> dict:
    """Plan the job in a child process; its summary, with the child's peak RSS."""
    args = ["plan", str(folder / "job.toml"), "--json", "--set", f'tiles.mode="{mode}"', "--set", f'store.path="{folder / "runs"}"']
    done = subprocess.run([sys.executable, "-c", CHILD, *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(done.stderr)
    summary = json.loads(done.stdout)
    summary["peak_rss_mb"] = int(done.stderr.strip().splitlines()[-1]) / 1024
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generations", type=int, default=10)
    parser.add_argument("--photos", type=int, default=250)
    parser.add_argument("--side", type=float, default=250.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        make_site(folder)
        (folder / "job.toml").write_text(JOB.format(photos=args.photos, generations=args.generations, side=args.side))
        untiled = plan(folder, "off")
        tiled = plan(folder, "auto")
    rows = {}
    for name, s in (("untiled", untiled), ("tiled", tiled)):
        t, o, m = s["timings_s"], s["optimizer"], s["metrics"]
        search = t.get("seed", 0.0) + t["optimise"]
        row = {
            "search_s": search,
            "evaluations": o["evaluations"],
            "ga_eval_per_s": o["evaluations"] / t["optimise"],
            "peak_rss_mb": s["peak_rss_mb"],
            "functional_coverage": m["functional_coverage"],
            "score": m["score"],
        }
        if "tiles" in s:
            tiles = s["tiles"]["tiles"]
            row["ga_eval_per_s"] = sum(r["evaluations"] for r in tiles) / max(sum(r["search_s"] for r in tiles), 1e-9)
        rows[name] = row
    print(
        f"tiled / untiled: search wall {rows['tiled']['search_s'] / rows['untiled']['search_s']:.2f}x, "
        f"peak RSS {rows['tiled']['peak_rss_mb'] / rows['untiled']['peak_rss_mb']:.2f}x, "
        f"score {rows['tiled']['score'] / rows['untiled']['score']:.3f}x"
    )
    print(f"GA evaluations/s: tiled {rows['tiled']['ga_eval_per_s'] / rows['untiled']['ga_eval_per_s']:.2f}x")
    for name, row in rows.items():
        print(name, " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()))


if __name__ == "__main__":
    main()
