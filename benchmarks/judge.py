"""The plan against every baseline through the judge, per surface class, with VOAR's predictions.

For each simulated run (``voar simulate RUN --profile full``: the plan beside the nadir grid, the
five-direction oblique grid and the greedy network, all at the plan's photo count) this prints,
per network and surface class, the judged completeness within 10 cm and the median and RMS
error beside what VOAR predicts before flight (the reconstruction objective's reconstructable
share and the predicted depth error, ``voar.evaluate``); then the targets: walls at least 1.5x
the oblique grid's, ground and roofs within 2 points of the best baseline, median and RMS error
per class at most 1.2x the best baseline's, the predicted error within 30 % of the judged one,
and Spearman's rho between VOAR's figures and the judged ones over the networks.

    .venv/bin/python benchmarks/judge.py --store STORE RUN_ID [--store STORE2 RUN_ID2 ...]
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from scipy.stats import spearmanr

from voar.evaluate import evaluate
from voar.kernels.scene import scene_for
from voar.simulate.baselines import NETWORK_NAMES
from voar.simulate.run import judged_networks, load_run
from voar.store import RunStore

CLASSES = ("ground", "roof", "wall")


def judged_rows(store: RunStore, run_id: str) -> tuple[str, dict[str, dict]]:
    """(site name, {network: figures}) of a simulated run: judged and predicted, per class."""
    job, site, camera, held = load_run(store, run_id)
    report = json.loads((store.run_dir(run_id) / "simulate" / "simulate.json").read_text())
    scene = scene_for(site, camera, job.spec.camera, job.spec.fitness)
    networks = judged_networks(job, site, camera, scene, held, list(report["networks"]))
    rows = {}
    for label, sim in report["networks"].items():
        m = evaluate(site, camera, networks[label], job.spec.fitness, job.spec.camera, scene=scene).metrics
        row = {"photos": sim["photos"], "score": m["score"], "registered": sim.get("registered")}
        for cls in CLASSES:
            comp = sim["completeness"]["by_class"].get(cls) or {}
            acc = sim["accuracy"]["by_class"].get(cls) or {}
            row[cls] = {
                "complete": comp.get("10cm"),
                "median": acc.get("median_m"),
                "rms": acc.get("rms_m"),
                "predicted_complete": m.get(f"{cls}_reconstructability"),
                "predicted_median": m.get(f"{cls}_predicted_error_m"),
                "predicted_rms": m.get(f"{cls}_predicted_rmse_m"),
            }
        row["complete_all"] = sim["completeness"].get("10cm")
        rows[label] = row
    return site.name, rows


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.1f}"


def _cm(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.1f}"


def print_scene(name: str, rows: dict[str, dict]) -> dict[str, bool]:
    print(f"\n### {name}\n")
    print(
        "| network | photos | "
        + " | ".join(f"{c}: C@10 cm judged (predicted) | {c}: median / RMS cm judged (predicted)" for c in CLASSES)
        + " |"
    )
    print("|---|---|" + "---|---|" * len(CLASSES))
    for label, r in rows.items():
        cells = []
        for c in CLASSES:
            x = r[c]
            cells.append(f"{_pct(x['complete'])} ({_pct(x['predicted_complete'])})")
            cells.append(f"{_cm(x['median'])} / {_cm(x['rms'])} ({_cm(x['predicted_median'])} / {_cm(x['predicted_rms'])})")
        print(f"| {NETWORK_NAMES.get(label, label)} | {r['photos']} | " + " | ".join(cells) + " |")
    plan = rows["plan"]
    baselines = {k: v for k, v in rows.items() if k != "plan"}
    verdict = {}
    if "oblique-grid" in rows and rows["oblique-grid"]["wall"]["complete"]:
        ratio = plan["wall"]["complete"] / rows["oblique-grid"]["wall"]["complete"]
        verdict[f"walls {ratio:.2f}x the oblique grid's (>= 1.5)"] = ratio >= 1.5
    for c in ("ground", "roof"):
        best = max(v[c]["complete"] for v in baselines.values())
        gap = 100 * (best - plan[c]["complete"])
        verdict[f"{c} {gap:+.1f} points below the best baseline (<= 2)"] = gap <= 2.0
    for c in CLASSES:
        for key in ("median", "rms"):
            best = min(v[c][key] for v in baselines.values() if v[c][key] is not None)
            ratio = plan[c][key] / best
            verdict[f"{c} {key} error {ratio:.2f}x the best baseline's (<= 1.2)"] = ratio <= 1.2
    for c in CLASSES:
        judged = np.array([np.nan if v[c]["median"] is None else v[c]["median"] for v in rows.values()], float)
        predicted = np.array([np.nan if v[c]["predicted_median"] is None else v[c]["predicted_median"] for v in rows.values()], float)
        worst = float(np.nanmax(np.abs(predicted / judged - 1.0)))
        verdict[f"{c} predicted median error within {100 * worst:.0f} % of the judged (<= 30 %)"] = worst <= 0.3
    labels = list(rows)

    def rho(xs: list, ys: list) -> float:
        x = np.array([np.nan if v is None else v for v in xs], float)
        y = np.array([np.nan if v is None else v for v in ys], float)
        keep = np.isfinite(x) & np.isfinite(y)
        return float(spearmanr(x[keep], y[keep]).statistic) if keep.sum() >= 3 else float("nan")

    if len(labels) >= 3:
        for c in CLASSES:
            r = rho([rows[k][c]["predicted_complete"] for k in labels], [rows[k][c]["complete"] for k in labels])
            verdict[f"{c}: predicted completeness ranks the networks as the judge, rho {r:.2f} (>= 0.8)"] = r >= 0.8 - 1e-9
            r = rho([rows[k][c]["predicted_median"] for k in labels], [rows[k][c]["median"] for k in labels])
            verdict[f"{c}: predicted error ranks the networks as the judge, rho {r:.2f} (>= 0.8)"] = r >= 0.8 - 1e-9
        r = rho([rows[k]["score"] for k in labels], [rows[k]["complete_all"] for k in labels])
        verdict[f"the score ranks the networks as the model's completeness, rho {r:.2f} (>= 0.8)"] = r >= 0.8 - 1e-9
    print()
    for what, ok in verdict.items():
        print(f"- {'met' if ok else 'NOT met'}: {what}")
    return verdict


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", action="append", required=True, help="the run store of the run that follows; once per run")
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--json", help="also write every figure to this file")
    args = ap.parse_intermixed_args()  # --store S1 RUN1 --store S2 RUN2
    if len(args.store) not in (1, len(args.runs)):
        ap.error("give one --store for all runs, or one per run")
    stores = args.store * len(args.runs) if len(args.store) == 1 else args.store
    out = {}
    for store, run_id in zip(stores, args.runs):
        name, rows = judged_rows(RunStore(store), run_id)
        out[name] = {"run_id": run_id, "networks": rows, "targets": print_scene(name, rows)}
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
