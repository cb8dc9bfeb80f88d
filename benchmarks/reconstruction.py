"""Five networks of one site through the virtual survey: does the objective rank them as the model does?

Given ``voar plan`` runs of one job planned with different ``fitness.objective`` (e.g. coverage,
thesis, reconstruction), this adds the job's standard grid and the grid with oblique orbits at
the same photo count, simulates all of them (``voar simulate``'s pipeline: render, COLMAP,
dense stereo, error against the true surface) and prints, per network, VOAR's own scores
(functional coverage, the reconstruction objective's reconstructability, on walls too) beside
the simulated model: registered photos, mean and p95 error, completeness within 10 cm by
class and within 20 cm on walls.  Last, whether the reconstruction objective's wall score and
the simulated wall completeness rank the networks in the same order (Spearman's rho).

    .venv/bin/python benchmarks/reconstruction.py --store runs RUN_ID [RUN_ID ...] [--profile quick|full]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from scipy.stats import spearmanr

from voar.evaluate import evaluate
from voar.grid import standard_grid
from voar.inputs import grid_spec_for
from voar.kernels.scene import scene_for
from voar.obliques import grid_with_obliques
from voar.simulate.profiles import get_profile
from voar.simulate.render import RayCaster
from voar.simulate.run import load_run, simulate_network
from voar.simulate.truth import true_scene
from voar.store import RunStore


def networks_of(store, run_ids, baselines=True):
    """(job, site, camera, {label: poses}): the grid, the grid with obliques and each run's plan."""
    out = {}
    job = site = camera = None
    for run_id in run_ids:
        job_r, site_r, camera_r, nets = load_run(store, run_id)
        if job is None:
            job, site, camera = job_r, site_r, camera_r
        if baselines and "grid" not in out:
            spec = grid_spec_for(job)
            out["grid"] = standard_grid(site, camera, spec, job.spec.network).poses
            out["grid + obliques"] = grid_with_obliques(
                site, camera, spec, job.spec.network, far_m=scene_for(site, camera, job.spec.camera, job.spec.fitness).far_m
            ).poses
        label = f"VOAR {job_r.spec.fitness.objective}"
        if job_r.spec.optimizer.init == "grid":
            label += " (from the grid)"
        out[label] = nets["plan"]
    return job, site, camera, out


#: VOAR's own figures of a network, beside the simulated ones.
SCORES = ("functional_coverage", "wall_functional_coverage", "reconstructability", "wall_reconstructability", "photos_with_partner")


def slug(label: str) -> str:
    """A folder name for a network's label: "VOAR thesis (from the grid)" -> "voar-thesis-from-the-grid"."""
    return "-".join("".join(c if c.isalnum() else " " for c in label.lower()).split())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--store", default="runs")
    ap.add_argument("--profile", default="full", choices=["quick", "full"])
    ap.add_argument("--json", type=Path, help="also write every figure here (rows already there are kept and shown)")
    ap.add_argument("--keep", type=Path, help="keep each network's simulation (dense.ply, error map, COLMAP workspace) in this folder")
    ap.add_argument(
        "--rescore",
        action="store_true",
        help="networks already in --json keep their simulated figures and get only VOAR's scores again (after a change to the objective)",
    )
    ap.add_argument("--no-baselines", action="store_true", help="simulate only the runs' plans, not the grid and the grid with obliques")
    args = ap.parse_args()
    store = RunStore(args.store)
    job, site, camera, networks = networks_of(store, args.runs, baselines=not args.no_baselines)
    profile = get_profile(args.profile)
    truth = true_scene(site)
    caster = RayCaster(truth)
    kernel_scene = scene_for(site, camera, job.spec.camera, job.spec.fitness)
    rows = json.loads(args.json.read_text()) if args.json and args.json.is_file() else {}
    for label, poses in networks.items():
        t = time.perf_counter()
        m = evaluate(site, camera, poses, job.spec.fitness, job.spec.camera, scene=kernel_scene).metrics
        if args.rescore and label in rows:
            rows[label].update({key: m.get(key, float("nan")) for key in SCORES})
            print(f"{label}: scored again, simulated figures kept", flush=True)
            continue
        with tempfile.TemporaryDirectory() as tmp:
            out_dir = args.keep / slug(label) if args.keep else Path(tmp) / "net"
            sim = simulate_network(
                label,
                poses,
                site=site,
                camera=camera,
                truth=truth,
                caster=caster,
                kernel_scene=kernel_scene,
                profile=profile,
                out_dir=out_dir,
                seed=int(job.spec.optimizer.seed),
            )
        comp = sim["completeness"]["by_class"]
        rows[label] = {
            "photos": len(poses),
            **{key: m.get(key, float("nan")) for key in SCORES},
            "registered": sim["registered"],
            "mean_cm": 100 * sim["accuracy"]["mean_m"] if sim["accuracy"].get("mean_m") is not None else float("nan"),
            "p95_cm": 100 * sim["accuracy"]["p95_m"] if sim["accuracy"].get("p95_m") is not None else float("nan"),
            "ground_10": comp["ground"]["10cm"],
            "roof_10": comp.get("roof", {}).get("10cm", float("nan")),
            "wall_10": comp.get("wall", {}).get("10cm", float("nan")),
            "wall_20": comp.get("wall", {}).get("20cm", float("nan")),
            "wall_s": time.perf_counter() - t,
        }
        print(f"{label}: simulated in {rows[label]['wall_s']:.0f} s", flush=True)
    print(f"\n{site.name}, {args.profile} profile\n")
    print(
        "| network | photos | VOAR FC / wall FC | reconstructability / walls | photos with a partner | registered | mean / p95 error | ground / roof / wall C@10 cm | wall C@20 cm |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for label, r in rows.items():
        print(
            f"| {label} | {r['photos']} | {100 * r['functional_coverage']:.1f} / {100 * r['wall_functional_coverage']:.1f} % | "
            f"{100 * r['reconstructability']:.1f} / {100 * r['wall_reconstructability']:.1f} % | {100 * r['photos_with_partner']:.0f} % | "
            f"{r['registered']}/{r['photos']} | {r['mean_cm']:.1f} / {r['p95_cm']:.1f} cm | "
            f"{100 * r['ground_10']:.1f} / {100 * r['roof_10']:.1f} / {100 * r['wall_10']:.1f} % | {100 * r['wall_20']:.1f} % |"
        )
    labels = list(rows)
    if len(labels) >= 3:
        for score in ("wall_reconstructability", "wall_functional_coverage"):
            rho = spearmanr([rows[k][score] for k in labels], [rows[k]["wall_10"] for k in labels]).statistic
            order_s = sorted(labels, key=lambda k: -rows[k][score])
            order_m = sorted(labels, key=lambda k: -rows[k]["wall_10"])
            print(f"\nwalls ranked by {score}: {' > '.join(order_s)}")
            print(f"walls ranked by the model (C@10 cm): {' > '.join(order_m)}   Spearman rho {rho:.2f}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
