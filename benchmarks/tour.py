"""Tour benchmark: fast-tsp and OR-Tools (default budgets) vs the thesis GA vs long runs, and
OR-Tools vs the exact optimum on small asymmetric flight-time tours.

The usual yardsticks are TSPLIB's eil51, kroA100, kroA200 and pcb442, but TSPLIB files are not
available offline here, so the symmetric instances are random uniform points in a 1 km square
of the same sizes (n = 51, 100, 200, 442; the generator is seeded with n).  The reference for
each is the shortest tour any run found: a 5 s fast-tsp run, the long OR-Tools run
(``--long-factor`` x the default effort, started from two different nodes) or any other; its
optimality is unknown.  The thesis
ran its GA for ~100,000 generations; this benchmark gives it ``--ga-generations`` (20,000).
The asymmetric instances are flight times between random 3-D waypoints (4 m/s level, climbing
1.5 m/s, descending 3 m/s), n <= 12, against Held-Karp.

Prints ratios measured in the same run first, then absolute lengths and times.

    .venv/bin/python benchmarks/tour.py [--sizes 51 100 200 442] [--ga-generations 20000] [--long-factor 10]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from voar.route.tour import default_effort, held_karp, solve_tour


def euclidean(n: int, seed: int) -> np.ndarray:
    xy = np.random.default_rng(seed).uniform(0, 1000.0, (n, 2))
    return np.linalg.norm(xy[:, None] - xy[None], axis=2)


def flight_times(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xyz = np.column_stack([rng.uniform(0, 200, (n, 2)), rng.uniform(10, 60, n)])
    horizontal = np.linalg.norm(xyz[:, None, :2] - xyz[None, :, :2], axis=2)
    dz = xyz[None, :, 2] - xyz[:, None, 2]
    return horizontal / 4.0 + np.where(dz > 0, dz / 1.5, -dz / 3.0)


def timed(cost, **kwargs):
    t0 = time.perf_counter()
    order, total = solve_tour(cost, **kwargs)
    return total, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[51, 100, 200, 442])
    ap.add_argument("--ga-generations", type=int, default=20_000)
    ap.add_argument("--long-factor", type=int, default=10)
    ap.add_argument("--asym-sizes", type=int, nargs="+", default=[6, 8, 10, 12])
    ap.add_argument("--asym-instances", type=int, default=3)
    args = ap.parse_args()

    rows = []
    for n in args.sizes:
        cost = euclidean(n, seed=n)
        effort = default_effort(n)
        ort, ort_s = timed(cost, solver="ortools")
        ft, ft_s = timed(cost, solver="fast-tsp")
        ft_long, _ = timed(cost, solver="fast-tsp", effort=5000)
        ga, ga_s = timed(cost, solver="thesis-ga", seed=0, effort=args.ga_generations)
        long_effort = args.long_factor * effort
        t0 = time.perf_counter()
        long = min(solve_tour(cost, start=s, solver="ortools", effort=long_effort)[1] for s in (0, n // 2))
        long_s = (time.perf_counter() - t0) / 2
        ref = min(ort, ga, long, ft, ft_long)
        rows.append(
            dict(
                n=n,
                effort=effort,
                ort=ort,
                ort_s=ort_s,
                ft=ft,
                ft_s=ft_s,
                ga=ga,
                ga_s=ga_s,
                long=long,
                long_s=long_s,
                long_effort=long_effort,
                ref=ref,
            )
        )
        print(f"  ... n = {n} done", flush=True)

    asym = []
    for n in args.asym_sizes:
        gaps_ort, gaps_ga, t_ort, t_ga, t_hk = [], [], [], [], []
        for k in range(args.asym_instances):
            cost = flight_times(n, seed=1000 * n + k)
            t0 = time.perf_counter()
            best = held_karp(cost)[1]
            t_hk.append(time.perf_counter() - t0)
            ort, s = timed(cost, solver="ortools")
            gaps_ort.append(100 * (ort / best - 1))
            t_ort.append(s)
            ga, s = timed(cost, solver="thesis-ga", seed=0, effort=args.ga_generations)
            gaps_ga.append(100 * (ga / best - 1))
            t_ga.append(s)
        asym.append(dict(n=n, ort=gaps_ort, ga=gaps_ga, t_ort=np.mean(t_ort), t_ga=np.mean(t_ga), t_hk=np.mean(t_hk)))

    print()
    print("Ratios — random Euclidean tours (gap to the shortest tour any run found)")
    print(
        f"{'n':>5} {'fast-tsp gap %':>15} {'OR-Tools gap %':>15} {'thesis-GA gap %':>16} {'OR long gap %':>14} {'GA/OR len':>10} {'GA/OR time':>11}"
    )
    for r in rows:
        print(
            f"{r['n']:>5} {100 * (r['ft'] / r['ref'] - 1):>15.2f} {100 * (r['ort'] / r['ref'] - 1):>15.2f} {100 * (r['ga'] / r['ref'] - 1):>16.2f} "
            f"{100 * (r['long'] / r['ref'] - 1):>14.2f} {r['ga'] / r['ort']:>10.3f} {r['ga_s'] / r['ort_s']:>11.1f}"
        )
    print()
    print(f"Ratios — asymmetric flight times, gap to the Held-Karp optimum ({args.asym_instances} instances each)")
    print(f"{'n':>5} {'OR-Tools mean %':>16} {'OR-Tools max %':>15} {'GA mean %':>10} {'GA max %':>9}")
    for a in asym:
        print(f"{a['n']:>5} {np.mean(a['ort']):>16.3f} {np.max(a['ort']):>15.3f} {np.mean(a['ga']):>10.3f} {np.max(a['ga']):>9.3f}")
    print()
    print("Absolute — random Euclidean tours (lengths in m, times in s)")
    print(
        f"{'n':>5} {'reference':>10} {'fast-tsp':>10} {'time':>6} {'OR-Tools':>10} {'time':>6} {'effort':>9} {'thesis-GA':>10} {'time':>6} "
        f"{'gens':>7} {'long run':>10} {'time':>6} {'effort':>10}"
    )
    for r in rows:
        print(
            f"{r['n']:>5} {r['ref']:>10.1f} {r['ft']:>10.1f} {r['ft_s']:>6.2f} {r['ort']:>10.1f} {r['ort_s']:>6.2f} {r['effort']:>9d} {r['ga']:>10.1f} "
            f"{r['ga_s']:>6.2f} {args.ga_generations:>7d} {r['long']:>10.1f} {r['long_s']:>6.2f} {r['long_effort']:>10d}"
        )
    print()
    print("Absolute — asymmetric flight times (mean time per instance, s)")
    print(f"{'n':>5} {'Held-Karp':>10} {'OR-Tools':>9} {'thesis-GA':>10}")
    for a in asym:
        print(f"{a['n']:>5} {a['t_hk']:>10.3f} {a['t_ort']:>9.3f} {a['t_ga']:>10.2f}")


if __name__ == "__main__":
    main()
