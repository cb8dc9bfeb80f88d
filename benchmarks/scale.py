"""Survey scale: the whole ``voar plan`` on square AOIs of 6.25, 25 and 100 ha.

    .venv/bin/python benchmarks/scale.py [--sizes 6.25,25,100] [--generations 20] [--pitch nadir,free]
        [--backends threads,ray] [--workers 1,2] [--islands N] [--photos 64,250,1000] [--out DIR]
        [--configs threads:1,ray:2] [--set KEY=VALUE ...] [--markdown] [--from RESULTS.json]

The terrain is the vendored Minnesota LiDAR DEM (400 m square) tiled 3 x 3, every other copy
mirrored, into a 1.2 x 1.2 km GeoTIFF (EPSG:26915 kept; ``benchmarks/terrain.py``), or more
copies when the largest AOI needs them (6 x 6 for 400 ha), and each AOI a square
(GeoJSON, WGS84) centred on it.  One job per size (written into ``--out``): the DJI Phantom 4
RTK, 60-90 m above ground, 2 m cells, the default (reconstruction) objective, 64 / 250 / 1,000
photos (10 per hectare for other sizes).  Pitch, backend, workers (``optimizer.workers``: the
cores the run may use), islands and generations are ``--set`` on top; without
``--generations`` the job's own generation count and stop rules hold.

Each configuration is one ``voar plan --json`` in a child process, so that its peak memory is
its own: the largest process's peak resident set (``wait4``) and, sampled each second, the
peak of the proportional set size summed over the run's whole process tree (a Ray run's
actors and raylet included; shared pages counted once).  The run's own stage timings, search
counts, stop reason and metrics come from its summary; a figure a run does not report prints
as "—".  Beside each plan, the standard grid the run evaluates as its baseline.

Prints ratios measured in this run first (against the first configuration of each size and
pitch, against the smallest size, against the grid), absolute figures second.  Raw rows are
kept in ``--out``/results.json.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from terrain import MINNESOTA, square_aoi, survey_job, tiled_dem  # benchmarks/terrain.py, beside this script

ROOT = Path(__file__).parents[1]
#: Photos of the survey-scale measurements; other sizes take 10 per hectare.
DEFAULT_PHOTOS = {6.25: 64, 25.0: 250, 100.0: 1000}
DASH = "—"


def size_tag(ha: float) -> str:
    return f"{ha:g}".replace(".", "p") + "ha"


def terrain_copies(ha: float) -> int:
    """Copies of the 400 m DEM a side: the AOI and 100 m around it, at least 3 x 3."""
    return max(3, math.ceil((math.sqrt(ha * 1e4) + 200.0) / 400.0))


def photos_for(ha: float) -> int:
    return DEFAULT_PHOTOS.get(ha, max(1, round(10 * ha)))


def write_job(out: Path, dem: Path, ha: float, photos: int) -> Path:
    side = math.sqrt(ha * 1e4)
    tag = size_tag(ha)
    aoi = square_aoi(out / f"aoi_{tag}.geojson", dem, side, name=f"square {side:g} m")
    job = out / f"scale-{tag}.toml"
    job.write_text(
        survey_job(f"scale-{tag}", aoi.name, dem.name, photos, f'\n[store]\npath = "{(out / "runs").as_posix()}"\n'), encoding="utf-8"
    )
    return job


# -- memory of a process tree ---------------------------------------------------------------


def _children() -> dict[int, list[int]]:
    kids: dict[int, list[int]] = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/stat", encoding="ascii", errors="replace") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        kids.setdefault(ppid, []).append(int(entry.name))
    return kids


def tree_pss_kb(pid: int) -> int | None:
    """Proportional set size of ``pid`` and all its descendants, kB (None without /proc)."""
    if not os.path.isdir("/proc"):
        return None
    kids, todo, total = _children(), [pid], 0
    while todo:
        p = todo.pop()
        todo.extend(kids.get(p, ()))
        try:
            with open(f"/proc/{p}/smaps_rollup", encoding="ascii") as f:
                total += next((int(line.split()[1]) for line in f if line.startswith("Pss:")), 0)
        except (OSError, ValueError):
            continue  # the process ended between the scan and the read
    return total


class TreeSampler(threading.Thread):
    """Samples ``tree_pss_kb(pid)`` every ``interval_s`` until stopped; keeps the peak, and the
    host's mean 1-minute load average meanwhile (on a shared host the times are only as good
    as the cores the run really had)."""

    def __init__(self, pid: int, interval_s: float = 1.0):
        super().__init__(daemon=True)
        self.pid, self.interval_s, self.peak_kb = pid, interval_s, None
        self.loads: list[float] = []
        self._stop_event = threading.Event()

    def run(self):
        while not self._stop_event.is_set():
            kb = tree_pss_kb(self.pid)
            if kb is not None:
                self.peak_kb = max(self.peak_kb or 0, kb)
            if hasattr(os, "getloadavg"):
                self.loads.append(os.getloadavg()[0])
            self._stop_event.wait(self.interval_s)

    def stop(self):
        self._stop_event.set()
        self.join()


# -- one run --------------------------------------------------------------------------------


def plan(job: Path, sets: list[str], log: Path) -> dict:
    """One ``voar plan --json`` in a child process: its summary, wall time and peak memory."""
    cmd = [sys.executable, "-m", "voar.cli", "plan", str(job), "--quiet", "--json"]
    for s in sets:
        cmd += ["--set", s]
    out_path = log.with_suffix(".json")
    t0 = time.perf_counter()
    with open(out_path, "w", encoding="utf-8") as out, open(log, "w", encoding="utf-8") as err:
        # This checkout's voar, whatever is installed: the benchmark measures the code beside it.
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
        child = subprocess.Popen(cmd, stdout=out, stderr=err, cwd=job.parent, env=env)
        sampler = TreeSampler(child.pid)
        sampler.start()
        # wait4, not RUSAGE_CHILDREN: that keeps the largest child of this whole script.
        _, status, usage = os.wait4(child.pid, 0)
        child.returncode = os.waitstatus_to_exitcode(status)
        sampler.stop()
    row = {
        "command": cmd,
        "wall_s": time.perf_counter() - t0,
        "rc": child.returncode,
        "max_rss_mb": usage.ru_maxrss / 1024,  # kB on Linux
        "tree_pss_mb": None if sampler.peak_kb is None else sampler.peak_kb / 1024,
        "load": sum(sampler.loads) / len(sampler.loads) if sampler.loads else None,
        "log": str(log),
    }
    if child.returncode == 0:
        row["summary"] = json.loads(out_path.read_text(encoding="utf-8"))
    else:
        lines = [ln for ln in log.read_text(encoding="utf-8", errors="replace").splitlines() if ln.strip()]
        row["error"] = lines[-1] if lines else f"exit {child.returncode}"
    return row


def get(d: dict | None, path: str):
    """``d["a"]["b"]`` for ``path`` "a.b", or None wherever a key is missing."""
    for key in path.split("."):
        if not isinstance(d, dict) or key not in d:
            return None
        d = d[key]
    return d


def run_file(row: dict, name: str) -> Path | None:
    """A file of the row's run directory, None when the run left none."""
    run_dir = get(row.get("summary"), "run_dir")
    path = Path(run_dir) / name if run_dir else None
    return path if path is not None and path.is_file() else None


def network(row: dict):
    """The run's network (``network.parquet``) as an (n, 5) array, None without one."""
    path = run_file(row, "network.parquet")
    if path is None:
        return None
    import numpy as np
    import pyarrow.parquet as pq

    t = pq.read_table(path, columns=["x", "y", "z", "yaw_deg", "pitch_deg"])
    return np.column_stack([t[c].to_numpy() for c in t.column_names])


def generation_times(row: dict) -> tuple[float | None, float | None]:
    """(seconds to the end of the first generation, seconds per generation after it), from the
    run's per-generation history: start-up apart from the steady pace."""
    path = run_file(row, "history.parquet")
    if path is None:
        return None, None
    import pyarrow.parquet as pq

    h = pq.read_table(path).to_pydict()
    if "wall_s" not in h or "generation" not in h:
        return None, None
    end: dict[int, float] = {}
    for g, w in zip(h["generation"], h["wall_s"]):
        end[g] = max(end.get(g, 0.0), w)
    if not end:
        return None, None
    gens = sorted(end)
    # The median step, so that a slow second generation (a worker still warming up) is not
    # counted as the pace.
    steps = sorted(end[b] - end[a] for a, b in zip(gens, gens[1:]))
    return end[gens[0]], (steps[len(steps) // 2] if steps else None)


# -- printing -------------------------------------------------------------------------------


def fmt(value, spec: str = "", scale: float = 1.0, suffix: str = "") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return DASH
    if isinstance(value, str):
        return value
    return f"{value * scale if scale != 1 else value:{spec}}{suffix}"


def ratio(a, b, spec: str = ".2f", suffix: str = "x") -> str:
    if a is None or b is None or b == 0:
        return DASH
    return f"{a / b:{spec}}{suffix}"


def table(title: str, headers: list[str], rows: list[list[str]], markdown: bool) -> None:
    print(f"\n{'**' + title + '**' if markdown else title}\n")
    if markdown:
        print("| " + " | ".join(headers) + " |")
        print("|" + "|".join("---" if i < 1 else "---:" for i in range(len(headers))) + "|")
        for r in rows:
            print("| " + " | ".join(r) + " |")
        return
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]
    print("  ".join(h.rjust(w) if i else h.ljust(w) for i, (h, w) in enumerate(zip(headers, widths))))
    for r in rows:
        print("  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths))))


def label(r: dict) -> str:
    islands = f", {r['islands']} isl." if r.get("islands") else ""
    return f"{r['ha']:g} ha {r['pitch']} {r['backend']} {r['workers']}w{islands}"


def figures(r: dict) -> dict:
    """The figures a row prints, each None when the run did not report it."""
    s = r.get("summary")
    optimise = get(s, "timings_s.optimise")
    evaluations = get(s, "optimizer.evaluations")
    search_s = get(s, "optimizer.wall_s") or optimise
    first_gen_s, per_gen_s = generation_times(r)
    return {
        "photos": get(s, "metrics.photos"),
        "samples": get(s, "site.samples"),
        "seed_s": get(s, "timings_s.seed"),
        "optimise_s": optimise,
        "generations": get(s, "optimizer.generations"),
        "stopped": get(s, "optimizer.stopped"),
        "evals": evaluations,
        "evals_per_s": evaluations / search_s if evaluations is not None and search_s else None,
        "first_gen_s": first_gen_s,
        "per_gen_s": per_gen_s,
        "route_s": get(s, "timings_s.route"),
        "wall_s": r["wall_s"],
        "max_rss_mb": r["max_rss_mb"],
        "tree_pss_mb": r["tree_pss_mb"],
        "load": r.get("load"),
        "fc": get(s, "metrics.functional_coverage"),
        "recon": get(s, "metrics.reconstructability"),
        "sorties": get(s, "route.sorties"),
        "flight_s": get(s, "route.flight_time_s"),
        "grid_photos": get(s, "grid.metrics.photos"),
        "grid_fc": get(s, "grid.metrics.functional_coverage"),
        "grid_recon": get(s, "grid.metrics.reconstructability"),
        "grid_sorties": get(s, "grid.route.sorties"),
        "grid_flight_s": get(s, "grid.route.flight_time_s"),
    }


def report(rows: list[dict], markdown: bool) -> None:
    f = [figures(r) for r in rows]
    failed = [(label(r), r["error"]) for r in rows if "error" in r]

    print("### Ratios (same run)" if markdown else "ratios (same run)")
    base: dict[tuple, int] = {}
    speed = []
    nets = [network(r) for r in rows]
    for i, r in enumerate(rows):
        b = base.setdefault((r["ha"], r["pitch"]), i)
        same = (
            DASH
            if nets[i] is None or nets[b] is None
            else ("yes" if nets[i].shape == nets[b].shape and (nets[i] == nets[b]).all() else "NO")
        )
        speed.append(
            [
                label(r),
                label(rows[b]),
                ratio(f[b]["wall_s"], f[i]["wall_s"]),
                ratio(f[b]["optimise_s"], f[i]["optimise_s"]),
                ratio(f[i]["evals_per_s"], f[b]["evals_per_s"]),
                ratio(f[b]["per_gen_s"], f[i]["per_gen_s"]),
                ratio(f[i]["tree_pss_mb"], f[b]["tree_pss_mb"]),
                same,
            ]
        )
    if len(base) < len(rows):  # else every run is its own reference
        table(
            "speed-up over the first configuration of the same size and pitch",
            ["run", "against", "whole plan", "search", "evaluations/s", "steady generations", "memory (tree)", "same network"],
            speed,
            markdown,
        )
    smallest: dict[tuple, int] = {}
    for i, r in enumerate(rows):
        key = (r["pitch"], r["backend"], r["workers"], r.get("islands"))
        j = smallest.get(key)
        if j is None or r["ha"] < rows[j]["ha"]:
            smallest[key] = i
    growth = []
    for i, r in enumerate(rows):
        j = smallest[(r["pitch"], r["backend"], r["workers"], r.get("islands"))]
        if j == i:
            continue
        growth.append(
            [
                label(r),
                label(rows[j]),
                ratio(r["ha"], rows[j]["ha"], ".0f"),
                ratio(f[i]["photos"], f[j]["photos"], ".1f"),
                ratio(f[i]["samples"], f[j]["samples"], ".1f"),
                ratio(f[i]["seed_s"], f[j]["seed_s"], ".1f"),
                ratio(f[i]["optimise_s"], f[j]["optimise_s"], ".1f"),
                ratio(f[i]["route_s"], f[j]["route_s"], ".1f"),
                ratio(f[i]["wall_s"], f[j]["wall_s"], ".1f"),
                ratio(f[i]["max_rss_mb"], f[j]["max_rss_mb"], ".1f"),
            ]
        )
    if growth:
        table(
            "growth with the area, against the smallest size of the same configuration",
            ["run", "against", "area", "photos", "samples", "greedy seed", "search", "route", "whole plan", "peak RSS"],
            growth,
            markdown,
        )
    against_grid = []
    for i, r in enumerate(rows):
        x = f[i]
        pp = lambda a, b: DASH if a is None or b is None else f"{100 * (a - b):+.1f} pp"  # noqa: E731
        against_grid.append(
            [
                label(r),
                ratio(x["photos"], x["grid_photos"]),
                pp(x["fc"], x["grid_fc"]),
                pp(x["recon"], x["grid_recon"]),
                ratio(x["flight_s"], x["grid_flight_s"]),
            ]
        )
    table(
        "the plan against the standard grid the run evaluates beside it",
        ["run", "photos", "FC", "reconstructability", "flight time"],
        against_grid,
        markdown,
    )

    print("\n### Absolute figures" if markdown else "\nabsolute figures")
    table(
        "time and memory",
        [
            "run",
            "photos (asked)",
            "samples",
            "greedy seed",
            "search",
            "generations",
            "stopped",
            "evaluations/s",
            "1st generation",
            "s/generation",
            "route",
            "whole plan",
            "peak RSS",
            "tree PSS",
            "host load",
        ],
        [
            [
                label(r),
                fmt(x["photos"], ",") + (f" ({r['photos_asked']:,})" if r.get("photos_asked") else ""),
                fmt(x["samples"], ",.0f"),
                fmt(x["seed_s"], ".1f", suffix=" s"),
                fmt(x["optimise_s"], ".1f", suffix=" s"),
                fmt(x["generations"], "d"),
                fmt(x["stopped"]),
                fmt(x["evals_per_s"], ".1f"),
                fmt(x["first_gen_s"], ".1f", suffix=" s"),
                fmt(x["per_gen_s"], ".2f", suffix=" s"),
                fmt(x["route_s"], ".1f", suffix=" s"),
                fmt(x["wall_s"], ".0f", suffix=" s"),
                fmt(x["max_rss_mb"], ".2f", 1 / 1024, " GB"),
                fmt(x["tree_pss_mb"], ".2f", 1 / 1024, " GB"),
                fmt(x["load"], ".1f"),
            ]
            for r, x in zip(rows, f)
        ],
        markdown,
    )
    table(
        "the plan and the grid",
        [
            "run",
            "photos",
            "FC",
            "reconstructability",
            "sorties",
            "flight",
            "grid photos",
            "grid FC",
            "grid recon.",
            "grid sorties",
            "grid flight",
        ],
        [
            [
                label(r),
                fmt(x["photos"], ","),
                fmt(x["fc"], ".1f", 100, " %"),
                fmt(x["recon"], ".1f", 100, " %"),
                fmt(x["sorties"], "d"),
                fmt(x["flight_s"], ".1f", 1 / 60, " min"),
                fmt(x["grid_photos"], ","),
                fmt(x["grid_fc"], ".1f", 100, " %"),
                fmt(x["grid_recon"], ".1f", 100, " %"),
                fmt(x["grid_sorties"], "d"),
                fmt(x["grid_flight_s"], ".1f", 1 / 60, " min"),
            ]
            for r, x in zip(rows, f)
        ],
        markdown,
    )
    stages = []
    for r in rows:
        for k in get(r.get("summary"), "timings_s") or {}:
            if k not in stages:
                stages.append(k)
    if stages:
        table(
            "every stage the runs timed, seconds",
            ["run", *stages],
            [[label(r), *(fmt(get(r.get("summary"), f"timings_s.{k}"), ".1f") for k in stages)] for r in rows],
            markdown,
        )
    for name, error in failed:
        print(f"\nfailed: {name}: {error}")


def csv_list(kind):
    return lambda text: [kind(v) for v in text.split(",") if v.strip()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=csv_list(float), default=[6.25, 25.0, 100.0], help="AOI areas, hectares (default 6.25,25,100)")
    ap.add_argument("--photos", type=csv_list(int), help="photos per size, in the order of --sizes (default 64,250,1000)")
    ap.add_argument("--generations", type=int, help="optimizer.generations (default: the job's own)")
    ap.add_argument("--pitch", type=csv_list(str), default=["nadir", "free"], help="nadir,free (default both)")
    ap.add_argument("--backends", type=csv_list(str), default=["threads", "ray"], help="threads,ray (default both)")
    ap.add_argument("--workers", type=csv_list(int), default=[1, 2], help="optimizer.workers (default 1,2)")
    ap.add_argument(
        "--configs", type=csv_list(str), help="backend:workers pairs instead of every --backends x --workers, e.g. threads:1,ray:2"
    )
    ap.add_argument("--islands", type=int, help="optimizer.islands (default: the job's own, 1)")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE", help="more overrides for every run")
    ap.add_argument("--out", type=Path, help="work folder: terrain, jobs, run store, logs (default: a new temporary folder)")
    ap.add_argument("--from", dest="from_json", type=Path, metavar="RESULTS.json", help="print the tables of an earlier run's results.json")
    ap.add_argument("--markdown", action="store_true", help="print the tables as Markdown")
    args = ap.parse_args()
    if args.photos is not None and len(args.photos) != len(args.sizes):
        ap.error(f"--photos gives {len(args.photos)} counts for {len(args.sizes)} sizes: give one per size")
    for p in args.pitch:
        if p not in ("nadir", "free"):
            ap.error(f"--pitch {p!r}: give nadir, free or both")
    if args.configs is not None:
        try:
            configs = [(b, int(w)) for b, w in (c.split(":") for c in args.configs)]
        except ValueError:
            ap.error(f"--configs {','.join(args.configs)}: give backend:workers pairs, e.g. threads:1,ray:2")
    else:
        configs = [(b, w) for b in args.backends for w in args.workers]
    for b, w in configs:
        if b not in ("threads", "ray", "inprocess") or w < 1:
            ap.error(f"backend {b!r} with {w} workers: give threads or ray, and at least 1 worker")

    if args.from_json is not None:
        report(json.loads(args.from_json.read_text(encoding="utf-8")), args.markdown)
        return
    out = (args.out or Path(tempfile.mkdtemp(prefix="voar-scale-"))).resolve()
    out.mkdir(parents=True, exist_ok=True)
    (out / "logs").mkdir(exist_ok=True)
    copies = terrain_copies(max(args.sizes))
    dem = out / f"dem_minnesota_{copies}x{copies}.tif"
    if not dem.exists():
        tiled_dem(MINNESOTA, dem, tiles=copies)
    photos = args.photos or [photos_for(ha) for ha in args.sizes]
    n_photos = dict(zip(args.sizes, photos))
    jobs = {ha: write_job(out, dem, ha, n) for ha, n in n_photos.items()}
    print(f"work folder {out}", file=sys.stderr)

    rows = []
    for ha in args.sizes:
        for pitch in args.pitch:
            for backend, workers in configs:
                sets = [f'network.pitch="{pitch}"', f'optimizer.backend="{backend}"', f"optimizer.workers={workers}"]
                if args.generations is not None:
                    sets.append(f"optimizer.generations={args.generations}")
                if args.islands is not None:
                    sets.append(f"optimizer.islands={args.islands}")
                sets += args.sets
                name = f"{size_tag(ha)}-{pitch}-{backend}-{workers}w"
                print(f"{name}: voar plan {jobs[ha].name} " + " ".join(f"--set {s}" for s in sets), file=sys.stderr)
                row = plan(jobs[ha], sets, out / "logs" / f"{name}.log")
                row.update(photos_asked=n_photos[ha], ha=ha, pitch=pitch, backend=backend, workers=workers, islands=args.islands)
                print(f"  {row['wall_s']:.0f} s" + (f", failed: {row['error']}" if "error" in row else ""), file=sys.stderr)
                rows.append(row)
                (out / "results.json").write_text(json.dumps(rows, indent=1, default=str), encoding="utf-8")

    gens = f"{args.generations} generations" if args.generations is not None else "the job's generations"
    print(
        f"Minnesota LiDAR DEM tiled 3 x 3 (1.2 x 1.2 km), DJI Phantom 4 RTK, 60-90 m AGL, 2 m cells, "
        f"reconstruction objective, {gens}, {os.cpu_count()} cores\n"
    )
    report(rows, args.markdown)


if __name__ == "__main__":
    main()
