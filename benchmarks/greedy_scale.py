"""The greedy seed's cost against the site's size, on the tiled Minnesota LiDAR terrain.

The vendored DEM tiled 3 x 3 mirrored (``benchmarks/terrain.py``), square AOIs of 250 m,
500 m and 1 km centred on it, 2 m cells, the DJI Phantom 4 RTK at 60-90 m above ground,
nadir, the reconstruction objective, one photo per 977 m2 (64, 256 and 1,024 photos; the
photo count grows with the area, as a survey's does).  Each size runs in its own process
(peak RSS is that process's): the site, the lattice's visibility, then the lazy greedy alone,
timed by wall clock and by the process's CPU time (on a shared host the second is the one to
compare).  Prints the growth from the smallest size first, then the table.

    .venv/bin/python benchmarks/greedy_scale.py [--sides 250 500 1000] [--threads 1] [--work DIR]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.terrain import MINNESOTA, square_aoi, survey_job, tiled_dem  # noqa: E402

M2_PER_PHOTO = 250.0 * 250.0 / 64.0

#: The job each size plans, its seed given as the greedy runs read it.
EXTRA = "\n[optimizer]\nseed = 1\n"

ONE = """
import hashlib, json, resource, sys, time
from pathlib import Path
from voar.config import job_from_text
from voar.inputs import camera_for, site_for
from voar.kernels.scene import scene_for
from voar.optimize.greedy import candidate_lattice, candidate_views, greedy
from voar.optimize.problem import problem_for

path, threads = Path(sys.argv[1]), int(sys.argv[2])
job = job_from_text(path.read_text(), path=path)
site, camera = site_for(job), camera_for(job)
scene = scene_for(site, camera, job.spec.camera, job.spec.fitness)
problem = problem_for(site, camera, job.spec.network, job.spec.fitness.objective)
t, c = time.perf_counter(), time.process_time()
cands = candidate_views(scene, problem, candidate_lattice(site, camera, problem), threads)
views_s, views_cpu = time.perf_counter() - t, time.process_time() - c
t, c = time.perf_counter(), time.process_time()
res = greedy(scene, problem, site, camera, threads=threads, candidates=cands)
select_s, select_cpu = time.perf_counter() - t, time.process_time() - c
print(json.dumps(dict(
    photos=len(res.chosen), samples=scene.n, candidates=cands.m, table_mb=cands.nbytes / 1e6,
    views_s=views_s, views_cpu_s=views_cpu, select_s=select_s, select_cpu_s=select_cpu,
    gains=res.gain_evaluations, score=res.score, network=hashlib.md5(res.chosen.tobytes()).hexdigest()[:12],
    peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
)))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sides", type=float, nargs="+", default=[250.0, 500.0, 1000.0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--work", type=Path, default=None, help="where the terrain and jobs go (default: a temporary directory)")
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="voar-greedy-scale-"))
    dem = tiled_dem(MINNESOTA, work / "minnesota_tiled_3x3.tif", 3)
    # One process compiles (or loads) the kernels first, so that no size pays for it.
    warm = work / "warm.toml"
    warm.write_text(survey_job("minnesota-tiled-100", square_aoi(work / "aoi_100m.geojson", dem, 100.0), dem, 8, EXTRA))
    subprocess.run([sys.executable, "-c", ONE, str(warm), str(args.threads)], check=True, cwd=ROOT, capture_output=True)
    rows = []
    for side in args.sides:
        aoi = square_aoi(work / f"aoi_{side:g}m.geojson", dem, side)
        job = work / f"scale-{side:g}.toml"
        job.write_text(survey_job(f"minnesota-tiled-{side:g}", aoi, dem, round(side * side / M2_PER_PHOTO), EXTRA))
        out = subprocess.run([sys.executable, "-c", ONE, str(job), str(args.threads)], check=True, cwd=ROOT, capture_output=True, text=True)
        rows.append({"side_m": side, **json.loads(out.stdout.strip().splitlines()[-1])})
    first = rows[0]
    print(f"growth from {first['side_m']:g} m ({first['photos']} photos), {args.threads} thread(s):")
    for r in rows[1:]:
        photos = r["photos"] / first["photos"]
        print(
            f"  {r['side_m']:g} m: photos x{photos:.1f}, candidates x{r['candidates'] / first['candidates']:.1f}, "
            f"greedy CPU x{r['select_cpu_s'] / first['select_cpu_s']:.1f} "
            f"(per photo x{r['select_cpu_s'] / first['select_cpu_s'] / photos:.2f}), gains per photo "
            f"x{r['gains'] / r['photos'] / (first['gains'] / first['photos']):.2f}"
        )
    print()
    head = "side_m photos samples candidates table_MB views_s greedy_s greedy_cpu_s gains score peak_rss_MB network"
    print(head)
    for r in rows:
        print(
            f"{r['side_m']:6g} {r['photos']:6d} {r['samples']:7d} {r['candidates']:10d} {r['table_mb']:8.1f} {r['views_s']:7.1f} "
            f"{r['select_s']:8.1f} {r['select_cpu_s']:12.1f} {r['gains']:6d} {r['score']:.6f} {r['peak_rss_mb']:11.0f} {r['network']}"
        )


if __name__ == "__main__":
    main()
