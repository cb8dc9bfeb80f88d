"""The optimiser issue's table: greedy, memetic islands and the thesis GA on the built-in sites,
island scaling on 2 cores, and the fewest photos for a target, in one run.

- For tintic-mill (80 photos), minnesota-lidar (80) and amsterdam-ahn3 (40), free pitch and
  nadir, coverage objective, the demo job's camera and settings: the lazy greedy alone
  (``voar plan --method greedy``), the islands started from it with the local-search move
  (``optimizer.init = "greedy"``), and the GA from random networks (``init = "random"``), each
  for the same generations.
- Island scaling: steady evaluations per second of two islands on threads and on Ray against
  one island alone on one core, beside two independent one-island processes at once (what the
  machine itself gives two workers that share nothing); for the thesis GA from random
  networks and for the memetic islands as ``voar plan`` runs them. Each row also gives the
  share of CPU time the host took from this VM meanwhile (steal): on a shared host the
  ratios fall with it, and no measurement here can tell that from the code.
- The demo job as ``voar plan`` runs it (its own pitch and generations): greedy, then islands.
- Islands at equal evaluations on the demo: two islands of 20, two of different mutation rates,
  one of 40 (seeds 1-3).
- ``network.target_fc = 0.9`` on the demo against the standard grid's photo count.

Prints the ratios measured in the same run first, then functional coverage and wall times.

    .venv/bin/python benchmarks/optimize.py [--generations N] [--local-search 0.2] [--sites ...] [--pitches ...]
        [--skip demo islands sites scaling target]
    .venv/bin/python benchmarks/optimize.py --greedy-only --sites jacksboro-srtm --pitches free

Targets (the optimiser issue): the demo <= 20 s and >= 98 %; memetic >= greedy + 3 pp (or
>= 99 %) everywhere, each run <= 60 s, greedy alone <= 10 s; free pitch >= nadir where there
are walls; scaling >= 1.8x on threads and Ray; the target run <= 0.6x the grid's photos.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

from voar.config import load_job
from voar.evaluate import evaluate
from voar.grid import standard_grid
from voar.inputs import camera_for, grid_spec_for, site_for
from voar.kernels.scene import scene_for
from voar.optimize.archipelago import ArchipelagoSettings, run_archipelago
from voar.optimize.backends import make_backend
from voar.optimize.greedy import greedy
from voar.optimize.island import GASettings
from voar.optimize.problem import problem_for

ROOT = Path(__file__).parents[1]
DEMO = ROOT / "jobs" / "demo-mill.toml"
#: Photos and generations per site: the generations that fit the issue's 60 s per run on 2
#: cores.  Amsterdam's 0.5 m buildings cost ten times the demo's visibility per camera (3.8 ms
#: against 0.31 ms: lines of sight walked under the roofs of a finer, taller surface), and a
#: generation's dozen new cameras dominate its time there.
SITES = {"tintic-mill": (80, 1200), "minnesota-lidar": (80, 1200), "amsterdam-ahn3": (40, 600), "jacksboro-srtm": (80, 600)}
DEFAULT_SITES = ["tintic-mill", "minnesota-lidar", "amsterdam-ahn3"]


def setup(overrides):
    job = load_job(DEMO, overrides)
    site, camera = site_for(job), camera_for(job)
    scene = scene_for(site, camera, job.spec.camera, job.spec.fitness)
    problem = problem_for(site, camera, job.spec.network, job.spec.fitness.objective)
    return job, site, camera, scene, problem


def islands(job, scene, problem, backend="threads", seeds=None, lattice=None):
    """(result, wall_s, evaluations) of the job's archipelago, started from ``seeds`` if given
    (the local search drawing on the greedy's ``lattice``, if given)."""
    settings = GASettings.from_spec(job.spec.optimizer)
    b = make_backend(backend, scene, problem, settings, lattice)  # Ray's start is not the islands' work
    t = time.perf_counter()
    try:
        result = run_archipelago(
            problem, settings, ArchipelagoSettings.from_spec(job.spec.optimizer), b, seed_genomes=seeds, perturb_seeds=seeds is not None
        )
    finally:
        b.close()
    return result, time.perf_counter() - t, sum(i.evaluations for i in result.islands)


def functional(site, camera, job, scene, poses) -> float:
    return evaluate(site, camera, poses, job.spec.fitness, job.spec.camera, scene=scene).metrics["functional_coverage"]


def site_rows(args) -> list[dict]:
    rows = []
    for name in args.sites:
        for pitch in args.pitches:
            photos, generations = SITES[name]
            overrides = [
                f'site.demo="{name}"',
                f"network.photos={photos}",
                f'network.pitch="{pitch}"',
                'fitness.objective="coverage"',
                f"optimizer.generations={args.generations or generations}",
                'optimizer.init="random"',
                "optimizer.local_search=0",
            ]
            job, site, camera, scene, problem = setup(overrides)
            grid = standard_grid(site, camera, grid_spec_for(job), job.spec.network)
            row = {
                "site": name,
                "pitch": pitch,
                "photos": problem.n_cam,
                "generations": job.spec.optimizer.generations,
                "grid_photos": grid.n,
                "grid": functional(site, camera, job, scene, grid.poses),
            }
            t = time.perf_counter()
            g = greedy(scene, problem, site, camera, threads=2)
            row["greedy_s"] = time.perf_counter() - t
            row["greedy"] = functional(site, camera, job, scene, g.poses)
            row["candidates"], row["candidate_mb"] = g.candidates, g.candidate_bytes / 1e6
            if args.greedy_only:
                peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
                print(
                    f"{name} {pitch}: greedy {100 * row['greedy']:.1f} % in {row['greedy_s']:.1f} s (candidates' visibility "
                    f"{g.timings['views_s']:.1f} s), {g.candidates:,} candidates, "
                    f"visibility {row['candidate_mb']:.0f} MB, peak memory of this process so far {peak:,.0f} MB",
                    flush=True,
                )
                continue
            memetic_job = load_job(DEMO, overrides + ['optimizer.init="greedy"', f"optimizer.local_search={args.local_search}"])
            result, wall, _ = islands(memetic_job, scene, problem, seeds=[g.genomes], lattice=g.lattice)
            row["memetic_s"] = row["greedy_s"] + wall
            row["memetic"] = functional(site, camera, job, scene, problem.decode(result.champion))
            result, row["ga_s"], _ = islands(job, scene, problem)
            row["ga"] = functional(site, camera, job, scene, problem.decode(result.champion))
            rows.append(row)
            print(
                f"{name} {pitch}: greedy {100 * row['greedy']:.1f} % in {row['greedy_s']:.1f} s, memetic {100 * row['memetic']:.1f} % "
                f"in {row['memetic_s']:.1f} s, GA {100 * row['ga']:.1f} % in {row['ga_s']:.1f} s",
                flush=True,
            )
    return rows


def steady_rate(result) -> float:
    """Evaluations per second of the islands at work, summed over islands that ran at once:
    from the end of the first epoch (start-up, numba's cache loaded in a fresh worker) to the
    end, on each island's own clock (``wall_s`` counts its time inside ``evolve`` only)."""
    total = 0.0
    for island in {r["island"] for r in result.history}:
        rows = [r for r in result.history if r["island"] == island]
        first = rows[len(rows) // 4]
        total += (rows[-1]["evaluations"] - first["evaluations"]) / (rows[-1]["wall_s"] - first["wall_s"])
    return total


SCALING_JOBS = {
    "thesis GA": ['fitness.objective="coverage"', 'optimizer.init="random"', "optimizer.local_search=0"],
    "memetic": ['fitness.objective="coverage"'],
}


def _scaling_islands(config: str, generations: int, n: int, backend: str) -> float:
    """Steady evaluations per second of ``n`` islands of a scaling job (the memetic one from
    the greedy's network and lattice, as ``voar plan`` runs it)."""
    job, site, camera, scene, problem = setup(SCALING_JOBS[config] + [f"optimizer.generations={generations}", f"optimizer.islands={n}"])
    seeds = lattice = None
    if job.spec.optimizer.init == "greedy":
        g = greedy(scene, problem, site, camera, threads=2)
        seeds, lattice = [g.genomes], g.lattice
    return steady_rate(islands(job, scene, problem, backend, seeds=seeds, lattice=lattice)[0])


def _one_island_process(config: str, generations: int) -> subprocess.Popen:
    """One island in a fresh process (``--one-island``); its steady rate is its last line."""
    return subprocess.Popen(
        [sys.executable, __file__, "--one-island", str(generations), "--scaling-job", config], stdout=subprocess.PIPE, text=True
    )


def _process_rate(proc: subprocess.Popen) -> float:
    out, _ = proc.communicate()
    if proc.returncode:
        raise RuntimeError(f"the one-island process failed ({proc.returncode})")
    return json.loads(out.splitlines()[-1])["evals_per_s"]


def cpu_ticks() -> tuple[int, int] | None:
    """(steal, total) clock ticks of this machine so far (``/proc/stat``): the time the host
    took from this VM's CPUs, which no measurement here can tell from the code's own.  None
    where the system does not say (no /proc/stat: not Linux)."""
    stat = Path("/proc/stat")
    if not stat.exists():
        return None
    fields = [int(v) for v in stat.read_text().splitlines()[0].split()[1:]]
    return fields[7], sum(fields[:8])


def steal_share(before: tuple[int, int] | None, after: tuple[int, int] | None) -> float | None:
    """Share of the CPU time between two ``cpu_ticks`` that the host took (steal), or None."""
    if before is None or after is None:
        return None
    return (after[0] - before[0]) / max(after[1] - before[1], 1)


def _steal_text(share: float | None) -> str:
    return "steal not measured (no /proc/stat)" if share is None else f"the host took {100 * share:.1f} % of the CPU time (steal)"


def scaling_row(config: str, generations: int) -> dict:
    """One scaling job's ratios: the steady evaluations per second of two islands on threads
    and on Ray against one island alone on one core (best of three rounds of the three: this
    machine's speed drifts by a tenth or more within minutes), and of two one-island processes
    at once against one alone (what the machine itself gives two workers that share nothing)."""
    # Rounds of all three, so that a drift in the machine's speed falls on each alike.
    best = {"inprocess": 0.0, "threads": 0.0, "ray": 0.0}
    ticks = cpu_ticks()
    for _ in range(3):
        for backend in best:
            best[backend] = max(best[backend], _scaling_islands(config, generations, 1 if backend == "inprocess" else 2, backend))
    alone = best["inprocess"]
    row = {"alone": alone, "threads": best["threads"] / alone, "ray": best["ray"] / alone}
    single = _process_rate(_one_island_process(config, generations))
    together = sum(_process_rate(p) for p in [_one_island_process(config, generations) for _ in range(2)])
    row["processes"] = together / single
    row["steal"] = steal_share(ticks, cpu_ticks())
    return row


def scaling(generations: int) -> dict:
    """``scaling_row`` of each scaling job, each in a fresh process (``--scaling-row``): measured
    after other work in one long process, two islands on threads came out a tenth slower (the
    memetic job 1.71x after the thesis GA's runs, 2.00x on its own)."""
    out = {}
    for config in SCALING_JOBS:
        proc = subprocess.run(
            [sys.executable, __file__, "--scaling-row", str(generations), "--scaling-job", config],
            stdout=subprocess.PIPE,
            text=True,
            check=True,
        )
        out[config] = json.loads(proc.stdout.splitlines()[-1])
    return out


def demo_row() -> dict:
    """The demo job as ``voar plan`` optimises it: the greedy, then the islands from it."""
    job, site, camera, scene, problem = setup([])
    t = time.perf_counter()
    g = greedy(scene, problem, site, camera, threads=2)
    greedy_s = time.perf_counter() - t
    result, wall, _ = islands(job, scene, problem, seeds=[g.genomes], lattice=g.lattice)
    return {
        "pitch": job.spec.network.pitch,
        "generations": job.spec.optimizer.generations,
        "greedy_s": greedy_s,
        "islands_s": wall,
        "greedy": functional(site, camera, job, scene, g.poses),
        "fc": functional(site, camera, job, scene, problem.decode(result.champion)),
    }


ISLAND_CONFIGS = {
    "2 x 20": ["optimizer.islands=2", "optimizer.population=20", 'optimizer.island_variety="none"'],
    "2 x 20, rates": ["optimizer.islands=2", "optimizer.population=20", 'optimizer.island_variety="rates"'],
    "1 x 40": ["optimizer.islands=1", "optimizer.population=40"],
}


def island_rows(seeds=(1, 2, 3)) -> list[dict]:
    """The demo job at equal evaluations (the same generations and total population): two
    islands, two islands of different rates, one island of both populations; per seed."""
    out = []
    base, site, camera, scene, problem = setup([])
    g = greedy(scene, problem, site, camera, threads=2)
    for name, config in ISLAND_CONFIGS.items():
        fcs, walls, evals = [], [], []
        for seed in seeds:
            job, *_ = setup(config + [f"optimizer.seed={seed}"])
            result, wall, n = islands(job, scene, problem, seeds=[g.genomes], lattice=g.lattice)
            fcs.append(functional(site, camera, job, scene, problem.decode(result.champion)))
            walls.append(wall)
            evals.append(n)
        out.append({"config": name, "fc": fcs, "wall_s": walls, "evaluations": evals})
    return out


def target_row() -> dict:
    """``network.target_fc = 0.9`` on the demo job, its own settings otherwise."""
    from voar.optimize.fewest import fewest_photos, grid_curve, step_generations

    job, site, camera, scene, problem = setup(["network.target_fc=0.9"])
    generations = job.spec.optimizer.generations
    settings, arch = GASettings.from_spec(job.spec.optimizer), ArchipelagoSettings.from_spec(job.spec.optimizer)
    t = time.perf_counter()
    found = fewest_photos(
        scene,
        problem,
        site,
        camera,
        settings,
        arch,
        lambda p, s, lattice: make_backend("threads", scene, p, s, lattice),
        0.9,
        step_generations(generations, None),
        threads=2,
    )
    wall = time.perf_counter() - t
    grid_photos, _ = grid_curve(site, camera, grid_spec_for(job), job.spec.network, scene, 0.9, problem.n_cam)
    greedy_photos = max(r["photos"] for r in found.curve if r["source"] == "greedy")
    return {"photos": found.photos, "greedy_photos": greedy_photos, "grid_photos": grid_photos, "reached": found.reached, "wall_s": wall}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generations", type=int, help="generations of every site's runs (default: each site's own, SITES)")
    ap.add_argument("--local-search", type=float, default=0.2)
    ap.add_argument("--sites", nargs="+", default=DEFAULT_SITES, choices=list(SITES))
    ap.add_argument("--pitches", nargs="+", default=["free", "nadir"], choices=["free", "nadir"])
    ap.add_argument(
        "--greedy-only",
        action="store_true",
        help="only the greedy, with its lattice's size and the peak memory (e.g. for jacksboro-srtm, the largest site)",
    )
    ap.add_argument("--skip", nargs="*", default=[], choices=["demo", "islands", "sites", "scaling", "target"])
    ap.add_argument("--one-island", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--scaling-row", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--scaling-job", default="memetic", choices=list(SCALING_JOBS), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one_island:
        print(json.dumps({"evals_per_s": _scaling_islands(args.scaling_job, args.one_island, 1, "inprocess")}))
        return
    if args.scaling_row:
        print(json.dumps(scaling_row(args.scaling_job, args.scaling_row)))
        return
    rows = site_rows(args) if "sites" not in args.skip else []
    if args.greedy_only:
        return
    demo = demo_row() if "demo" not in args.skip else None
    archipelagos = island_rows() if "islands" not in args.skip else None
    scale = scaling(600) if "scaling" not in args.skip else None
    target = target_row() if "target" not in args.skip else None

    o = load_job(DEMO).spec.optimizer
    print(
        f"\ncoverage objective, {o.islands} island(s) x {o.population} on threads, "
        f"local search {args.local_search}, {os.cpu_count()} cores\n"
    )
    print("ratios (same run)")
    if demo:
        print(
            f"  demo ({demo['pitch']} pitch, {demo['generations']} generations): {100 * demo['fc']:.1f} % functional coverage "
            f"(greedy {100 * demo['greedy']:.1f} %) in {demo['greedy_s'] + demo['islands_s']:.1f} s "
            f"(greedy {demo['greedy_s']:.1f} s + islands {demo['islands_s']:.1f} s)"
        )
    if archipelagos:
        print("  islands at equal evaluations on the demo (seeds 1-3): functional coverage, mean wall time")
        for r in archipelagos:
            print(
                f"    {r['config']:<14} "
                + " ".join(f"{100 * f:.2f} %" for f in r["fc"])
                + f"  mean {100 * sum(r['fc']) / len(r['fc']):.2f} %, {sum(r['wall_s']) / len(r['wall_s']):.1f} s, "
                f"{sum(r['evaluations']) // len(r['evaluations']):,} evaluations"
            )
    if scale:
        print("  island scaling, two islands / one alone on one core (steady evaluations/s):")
        for config, r in scale.items():
            print(
                f"    {config:<10} threads {r['threads']:.2f}x, Ray {r['ray']:.2f}x; two one-island processes at once {r['processes']:.2f}x "
                f"(the machine's own); one island {r['alone']:,.0f}/s; {_steal_text(r['steal'])}"
            )
    if target:
        print(
            f"  target 90 % on the demo: {target['photos']} photos / the grid's {target['grid_photos']} = "
            f"{target['photos'] / target['grid_photos']:.2f}x (greedy {target['greedy_photos']}; {target['wall_s']:.0f} s)"
        )
    if rows:
        print(f"  {'site':<16} {'pitch':<6} {'memetic - greedy':>17} {'memetic - GA':>13} {'free - nadir':>13}")
        for r in rows:
            other = next((o for o in rows if o["site"] == r["site"] and o["pitch"] != r["pitch"]), None)
            free_gap = f"{100 * (r['memetic'] - other['memetic']):>+11.1f}pp" if other and r["pitch"] == "free" else f"{'':>13}"
            print(
                f"  {r['site']:<16} {r['pitch']:<6} {100 * (r['memetic'] - r['greedy']):>+15.1f}pp {100 * (r['memetic'] - r['ga']):>+11.1f}pp {free_gap}"
            )
        print("\nabsolute: functional coverage and wall time")
        print(
            f"{'site':<16} {'pitch':<6} {'photos':>6} {'gens':>5} {'grid':>13} {'candidates':>16} {'greedy':>14} {'memetic':>14} {'GA (random)':>14}"
        )
        for r in rows:
            print(
                f"{r['site']:<16} {r['pitch']:<6} {r['photos']:>6} {r['generations']:>5} {100 * r['grid']:>5.1f}% ({r['grid_photos']:>3}) "
                f"{r['candidates']:>7,} {r['candidate_mb']:>5.0f} MB {100 * r['greedy']:>5.1f}% {r['greedy_s']:>5.1f}s "
                f"{100 * r['memetic']:>5.1f}% {r['memetic_s']:>5.1f}s {100 * r['ga']:>5.1f}% {r['ga_s']:>5.1f}s"
            )


if __name__ == "__main__":
    main()
