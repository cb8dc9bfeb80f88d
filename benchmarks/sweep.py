"""Sweep benchmark: runs per minute on a local Ray head against one process, and island scaling.

    .venv/bin/python benchmarks/sweep.py [--runs 8] [--generations 200] [--cpus 2]

1. One small sweep (tintic-mill at 3 m cells, 30 photos, ``--runs`` seeds, ``--generations``
   generations) twice into fresh stores: one run after another in this process
   (``run_sweep(on_ray=False)``), then as a sweep job on a local Ray head with ``--cpus`` CPUs
   (cluster/start-local.sh; timed from submission to the job's end, so job start-up counts).
2. The archipelago as Ray actors on that head (``voar submit`` plan jobs), 1 and 2 islands of
   the same population: steady generations per second, read from the jobs' progress lines
   (epochs after the first, so actor start-up is left out).  On 2 CPUs the ideal is that two
   islands do twice the work of one in the same time.
3. What a 100-node sweep would move: the size of an island's state (sent to its actor and back
   every epoch), how it grows with the history it carries, and what one run writes to the store.

Prints ratios measured in this run first, absolute figures second.
"""

from __future__ import annotations

import argparse
import os
import pickle
import re
import shutil
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).parents[1]
DEMO = ROOT / "jobs" / "demo-mill.toml"
SMALL = ["site.cell_m=3", "network.photos=30"]


def write_sweep(path: Path, store: Path, runs: int, generations: int) -> Path:
    seeds = ", ".join(str(i) for i in range(1, runs + 1))
    sets = ", ".join(f'"{s}"' for s in [*SMALL, f"optimizer.generations={generations}"]) + f", 'store.path=\"{store}\"'"
    path.write_text(f'[sweep]\nname = "bench"\njob = "{DEMO}"\nset = [{sets}]\n\n[vary]\noptimizer.seed = [{seeds}]\n')
    return path


def store_bytes(store: Path, run_id: str) -> tuple[int, int]:
    """(bytes of the run's Parquet rows in tables/, bytes of its run folder)."""
    tables = sum(p.stat().st_size for p in (store / "tables").glob(f"*/{run_id}.parquet"))
    folder = sum(p.stat().st_size for p in (store / run_id).rglob("*") if p.is_file())
    return tables, folder


def state_sizes(generations: int) -> dict:
    """Pickled island-state bytes at generation 0 and after ``generations`` (80 photos, the demo's)."""
    from voar.config import load_job
    from voar.inputs import camera_for, site_for
    from voar.kernels.scene import scene_for
    from voar.optimize.archipelago import ArchipelagoSettings, run_archipelago
    from voar.optimize.backends import InProcessBackend
    from voar.optimize.island import GASettings
    from voar.optimize.problem import problem_for

    job = load_job(DEMO, ["site.cell_m=3", f"optimizer.generations={generations}", f"optimizer.migration_interval={generations}"])
    site, camera = site_for(job), camera_for(job)
    scene = scene_for(site, camera, job.spec.camera, job.spec.fitness)
    problem = problem_for(site, camera, job.spec.network, job.spec.fitness.objective)
    settings = GASettings.from_spec(job.spec.optimizer)
    backend = InProcessBackend(scene, problem, settings)
    try:
        result = run_archipelago(problem, settings, ArchipelagoSettings.from_spec(job.spec.optimizer), backend)
    finally:
        backend.close()
    size = lambda island: len(pickle.dumps(island, protocol=pickle.HIGHEST_PROTOCOL))  # noqa: E731
    first, last = size(result.first[0]), size(result.islands[0])
    return {
        "photos": job.spec.network.photos,
        "population": settings.population,
        "first": first,
        "last": last,
        "per_generation": (last - first) / generations,
        "scene": len(pickle.dumps(scene, protocol=pickle.HIGHEST_PROTOCOL)),
    }


def island_rate(client, queue, store: Path, islands: int, generations: int) -> dict:
    """Steady generations/s of one plan job on the head, from its progress lines."""
    overrides = [
        *SMALL,
        f"optimizer.generations={generations}",
        "optimizer.migration_interval=50",
        f"optimizer.islands={islands}",
        f'store.path="{store}"',
    ]
    job_id = queue.submit(client, queue.plan_request(DEMO, overrides))
    row = queue.wait(client, job_id)
    logs = queue.job_logs(client, job_id)
    if row["status"] != "SUCCEEDED":
        raise SystemExit(f"plan job {job_id} {row['status']}:\n{logs[-2000:]}")
    points = [(int(g), float(t)) for g, t in re.findall(r"voar-progress: (\d+)/\d+ generations.*?, ([\d.]+) s$", logs, re.M)]
    (g0, t0), (g1, t1) = points[1], points[-1]  # from the end of the first epoch: actors are warm
    result = queue.result_of(logs)
    # Generation 0 is reported once the actors exist and have scored their first population.
    return {"islands": islands, "gen_per_s": (g1 - g0) / (t1 - t0), "wall_s": result["optimizer"]["wall_s"], "startup_s": points[0][1]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--generations", type=int, default=200)
    ap.add_argument("--cpus", type=int, default=2)
    ap.add_argument("--island-generations", type=int, default=1500)
    args = ap.parse_args()

    from voar.jobs import queue
    from voar.jobs.local_head import local_head
    from voar.jobs.sweep import load_sweep, run_sweep

    load_before = os.getloadavg()[0]
    work = Path(tempfile.mkdtemp(prefix="voar-bench-"))
    try:
        seq_store, ray_store = work / "sequential", work / "ray"
        # Warm the numba cache and the imports first, so neither side pays for compiling.
        run_sweep(load_sweep(write_sweep(work / "warm.toml", work / "warm", 1, 5)), on_ray=False)

        t0 = time.perf_counter()
        seq = run_sweep(load_sweep(write_sweep(work / "seq.toml", seq_store, args.runs, args.generations)), on_ray=False)
        seq_s = time.perf_counter() - t0
        per_run = [r["wall_s"] for r in seq["runs"]]

        with local_head(args.cpus) as head:
            client = queue.connect(head.address)
            sweep = load_sweep(write_sweep(work / "ray.toml", ray_store, args.runs, args.generations))
            t0 = time.perf_counter()
            job_id = queue.submit(client, queue.sweep_request(sweep))
            row = queue.wait(client, job_id)
            ray_s = time.perf_counter() - t0
            report = queue.result_of(queue.job_logs(client, job_id))
            if row["status"] != "SUCCEEDED" or report is None or report["ok"] != args.runs:
                raise SystemExit(f"sweep job {job_id} {row['status']}:\n{queue.job_logs(client, job_id)[-2000:]}")
            one = island_rate(client, queue, work / "islands", 1, args.island_generations)
            two = island_rate(client, queue, work / "islands", 2, args.island_generations)

        states = state_sizes(200)
        tables_b, folder_b = store_bytes(seq_store, seq["runs"][0]["run_id"])
    finally:
        shutil.rmtree(work, ignore_errors=True)

    seq_rate, ray_rate = 60 * args.runs / seq_s, 60 * args.runs / ray_s
    print(f"tintic-mill, 3 m cells, 30 photos, {args.generations} generations, {args.runs} runs (seeds), {args.cpus} CPUs")
    # Other work on the machine takes CPUs from both sides unevenly: the load says how much.
    print(f"load average {load_before:.1f} before, {os.getloadavg()[0]:.1f} after ({os.cpu_count()} cores)\n")
    print("ratios (same run)")
    print(f"  sweep on the Ray head / sequential in one process (runs/min):            {ray_rate / seq_rate:.2f}x")
    print(
        f"  archipelago on Ray, work of 2 islands / 1 island in equal time:          {2 * two['gen_per_s'] / one['gen_per_s']:.2f}x (ideal {min(2, args.cpus)}.00x)"
    )
    print(
        f"  island state after 4000 generations / at generation 0 (history it carries): "
        f"{(states['first'] + 4000 * states['per_generation']) / states['first']:.1f}x"
    )
    print("\nabsolute")
    print(f"  sequential, one process      {seq_s:7.1f} s  {seq_rate:6.1f} runs/min  (per run {min(per_run):.1f}-{max(per_run):.1f} s)")
    print(f"  Ray head, sweep job          {ray_s:7.1f} s  {ray_rate:6.1f} runs/min  (head start {head.start_s:.1f} s, not counted)")
    for r in (one, two):
        print(
            f"  Ray archipelago, {r['islands']} island(s)  {r['gen_per_s']:7.1f} generations/s per island, optimiser {r['wall_s']:.1f} s, actors up and scored {r['startup_s']:.1f} s"
        )
    print(
        f"  island state ({states['photos']} photos x {states['population']}): {states['first'] / 1e3:.1f} kB at generation 0, "
        f"+{states['per_generation']:.0f} B per generation of history ({states['last'] / 1e3:.1f} kB after 200); scene {states['scene'] / 1e6:.2f} MB, put once"
    )
    print(f"  one run in the store: {tables_b / 1e3:.0f} kB of Parquet rows, {folder_b / 1e6:.2f} MB run folder (plots, missions, network)")


if __name__ == "__main__":
    main()
