"""The run report: ``report.html``, one self-contained page a surveyor can open and send.

``write_report`` builds it from a run's summary and folder (``network.parquet``,
``missions/mission.json``, ``history.parquet``, the job text and the PNGs ``voar plan`` wrote)
and the run's site and evaluation, which ``voar plan`` passes in and ``voar report`` rebuilds
from the stored job.  ``voar.report.page`` says what the page holds and how it stays offline.
"""

from __future__ import annotations

import json
import shlex
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from voar.errors import StoreError
from voar.fileio import atomic_path
from voar.report import figures
from voar.report.page import AIRCRAFT_SETTINGS, Page, cards, figure, figure_png, paragraph, picture, preformatted, table
from voar.report.tables import OBJECTIVE_LABELS, comparison_rows, objective_line, objective_rows, stop_phrase

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.config import Job, JobSpec
    from voar.evaluate import Evaluation
    from voar.mission.model import Mission
    from voar.site import Site
    from voar.store import RunStore

REPORT_HTML = "report.html"

__all__ = ["REPORT_HTML", "report_run", "write_report"]


def write_report(run_dir: Path, out: Path | None, summary: dict, site: Site, camera: Camera, job: Job, evaluation: Evaluation) -> Path:
    """Write the report of the run in ``run_dir`` (its ``summary``) to ``out`` (default
    ``run_dir/report.html``) atomically."""
    run_dir = Path(run_dir)
    out = run_dir / REPORT_HTML if out is None else Path(out)
    text = build_report(run_dir, summary, site, camera, job, evaluation)
    with atomic_path(out) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")
    return out


def report_run(store: RunStore, run_id: str, out: Path | None = None) -> Path:
    """``voar report``: rebuild a stored run's site and evaluation, and write its report."""
    from voar.config import job_from_text
    from voar.evaluate import evaluate
    from voar.inputs import camera_for, site_for
    from voar.poses import read_poses

    row = store.run(run_id)
    if row["status"] != "ok":
        raise StoreError(f"Run {run_id} failed ({row.get('error')}), so it has no results to report: plan the job again.")
    run_dir = store.run_dir(run_id)
    summary_path = run_dir / "summary.json"
    if not summary_path.is_file() or not (run_dir / "network.parquet").is_file():
        raise StoreError(f"Run {run_id} has no summary.json or network.parquet in {run_dir}: plan the job again.")
    summary = json.loads(summary_path.read_text(encoding="utf-8"))
    job = job_from_text(row["job_toml"], overrides=row.get("overrides") or [], base_dir=Path(summary.get("job_dir", run_dir)))
    site, camera = site_for(job), camera_for(job)
    poses = read_poses(run_dir / "network.parquet", site.frame)
    evaluation = evaluate(site, camera, poses, job.spec.fitness, job.spec.camera)
    return write_report(run_dir, out, summary, site, camera, job, evaluation)


def build_report(run_dir: Path, summary: dict, site: Site, camera: Camera, job: Job, evaluation: Evaluation) -> str:
    """The report's HTML text (``summary`` is the run's ``summary.json``)."""
    from voar.mission.export import MISSION_JSON
    from voar.mission.model import Mission, sortie_paths
    from voar.poses import read_poses

    poses = read_poses(run_dir / "network.parquet", site.frame)
    mission_path = run_dir / "missions" / MISSION_JSON
    mission = Mission.load(mission_path) if mission_path.is_file() else None
    paths = sortie_paths(mission, site.frame) if mission is not None else []
    m, spec = summary["metrics"], job.spec
    page = Page(
        title=f"{spec.name}: survey plan",
        subtitle=[
            f"run {summary['run_id']}, planned {summary.get('finished', '')[:19].replace('T', ' ')} UTC on {summary.get('host', '')}",
            f"site {site.name}, {camera.label}, {m['photos']} photos",
        ],
    )
    page.add("summary", _summary(summary, spec.fitness.objective))
    page.add("site", _site(site, run_dir))
    home = np.array(summary["route"]["home"], dtype=float)
    labels = [f"sortie {s.index}: {len(s.photos)} photos, {s.time_s / 60:.1f} min" for s in mission.sorties] if mission else []
    # Drawn last: a 3D scene takes longest to start (seconds where WebGL runs in software).
    page.add("plan3d", figure(figures.plan_3d(site, camera, poses, paths, home, labels), "plan3d-figure", order=1))
    page.add("qa", _qa(site, evaluation, spec.fitness.min_views, run_dir))
    page.add("comparison", _comparison(summary, spec, run_dir))
    simulated = run_dir / "simulate" / "simulate.json"
    if simulated.is_file():
        page.add("simulation", _simulation(json.loads(simulated.read_text(encoding="utf-8")), run_dir / "simulate"))
    if "tiles" in summary:
        page.add("tiles", _tiles(summary["tiles"], run_dir))
    page.add("sorties", _sorties(site, mission, paths, summary, spec, run_dir))
    if "privacy" in summary:
        page.add("privacy", _privacy(summary["privacy"], run_dir))
    page.add("missions", _missions(summary, spec))
    page.add("reproduce", _reproduce(summary, job))
    return page.html()


def _summary(summary: dict, objective: str) -> str:
    m, r = summary["metrics"], summary["route"]
    # The objective the search optimised leads: under the reconstruction objective, what it
    # predicts per surface class; functional coverage beside it, with the grid's.
    items = [(f"{label}, optimised (grid {grid})", value) for label, value, grid in objective_rows(summary, objective)]
    items += [
        ("photos", f"{m['photos']}"),
        ("sorties", f"{r['sorties']}"),
        (
            "flight time",
            f"{r['flight_time_s'] / 60:.1f} min (grid {summary['grid']['route']['flight_time_s'] / 60:.1f} min)"
            if "grid" in summary and "route" in summary["grid"]
            else f"{r['flight_time_s'] / 60:.1f} min",
        ),
        ("median best GSD", f"{100 * m['median_gsd_m']:.2f} cm"),
        ("lowest clearance flown", f"{r['min_clearance_m']:.1f} m"),
    ]
    if "aircraft" in r:  # a stored run of an older version records neither
        items.append(("photos on the move", f"{r['photos_on_the_move']} of {m['photos']}"))
        items.append(("aircraft", f"{r['aircraft'] or 'none: conservative defaults'}, {r['speed_mps']:g} m/s"))
    notes = [*summary["site"].get("notes", []), *r.get("notes", [])]
    lead = paragraph(f"Optimised for {objective_line(summary, objective)}.")
    opt = summary.get("optimizer", {})
    if opt.get("stopped") not in (None, "greedy"):
        lead += paragraph(f"The search ran {opt['generations']} generations and {stop_phrase(opt)}.", "note")
    return lead + cards(items) + "".join(paragraph(n, "note") for n in notes if n)


def _site(site: Site, run_dir: Path) -> str:
    import matplotlib.pyplot as plt

    from voar.plots.site import draw_aoi, hillshade_axes, north_arrow, scale_bar
    from voar.site.terrain import FILLED

    t = site.terrain
    fig, ax = plt.subplots(figsize=(8.5, 7.0), dpi=100)
    try:
        hillshade_axes(ax, t)
        if t.state is not None and (t.state == FILLED).any():
            ax.contourf(t.xs_m, t.ys_m, (t.state == FILLED).astype(float), levels=[0.5, 1.5], colors=["orange"], alpha=0.55, zorder=3)
            ax.fill([], [], color="orange", alpha=0.55, label="filled nodata (interpolated)")
        draw_aoi(ax, site.aoi_local, label="AOI")
        scale_bar(ax, t)
        north_arrow(ax, t)
        ax.set_aspect("equal")
        ax.ticklabel_format(useOffset=False, style="plain")
        ax.legend(loc="lower right", fontsize=8)
        ax.set_title(f"{site.name}: terrain, AOI, and where the raster has data", fontsize=11)
        png = figure_png(fig)
    finally:
        plt.close(fig)
    state = t.state if t.state is not None else np.zeros(t.shape, np.uint8)
    shares = [100.0 * float((state == k).mean()) for k in range(3)]
    facts = table(
        ["", ""],
        [
            ["area of interest", f"{site.aoi_local.area / 1e4:.2f} ha"],
            ["terrain", f"{site.dem_source}, {t.cell_m:g} m cells, {t.shape[1]} x {t.shape[0]} nodes, EPSG:{t.epsg}"],
            ["nodes measured / filled / not known", f"{shares[0]:.1f}% / {shares[1]:.1f}% / {shares[2]:.1f}%"],
            ["surface samples", ", ".join(f"{n:,} {k}" for k, n in site.samples.counts_by_kind().items())],
        ],
    )
    return f'<div class="two"><div>{picture(png, "site map")}</div><div>{facts}</div></div>'


def _qa(site: Site, evaluation: Evaluation, min_views: int, run_dir: Path) -> str:
    views, gsd = evaluation.views, evaluation.best_gsd_m
    under = views < min_views
    area = site.samples.area_m2
    spots = figures.worst_spots(site, views, min_views)
    rows = [
        [k + 1, f"{s['lat']:.6f}", f"{s['lon']:.6f}", f"{s['area_m2']:.0f}", s["fewest_views"], s["kinds"]] for k, s in enumerate(spots)
    ]
    listing = (
        table(["#", "lat", "lon", "area under-viewed (m²)", "fewest views", "samples"], rows, numeric={0, 3, 4})
        if rows
        else paragraph(f"Every sample has at least {min_views} views.")
    )
    text = paragraph(
        f"{100 * area[under].sum() / area.sum():.1f}% of the surface ({int(under.sum()):,} of {views.size:,} samples) has fewer than "
        f"{min_views} views; the squares of {figures.SPOT_M:g} m holding most of it are listed below, worst first."
    )
    return (
        picture(_read(run_dir / "coverage.png"), "views per sample") + picture(_gsd_png(site, gsd), "best GSD per sample") + text + listing
    )


def _gsd_png(site: Site, best_gsd_m: npt.NDArray[np.float64]) -> bytes:
    """The finest GSD of each ground and roof sample over the hillshade, unseen samples grey."""
    import matplotlib.pyplot as plt

    from voar.plots.site import draw_aoi, hillshade_axes, north_arrow, scale_bar
    from voar.site.samples import KIND_WALL

    s = site.samples
    surface = s.kind != KIND_WALL
    seen = surface & np.isfinite(best_gsd_m)
    fig, ax = plt.subplots(figsize=(9.5, 7.0), dpi=100)
    try:
        hillshade_axes(ax, site.terrain, alpha=0.5)
        size = max(0.5, 3.0 * 150.0 / max(site.terrain.shape))
        ax.scatter(s.xyz[surface & ~seen, 0], s.xyz[surface & ~seen, 1], s=size, c="0.55", lw=0, label="not seen")
        dots = ax.scatter(s.xyz[seen, 0], s.xyz[seen, 1], s=size, c=100 * best_gsd_m[seen], cmap="cividis_r", lw=0)
        fig.colorbar(dots, ax=ax, label="best GSD (cm per pixel)", shrink=0.8)
        draw_aoi(ax, site.aoi_local)
        scale_bar(ax, site.terrain)
        north_arrow(ax, site.terrain)
        ax.set_aspect("equal")
        ax.set_title("finest ground sample distance of any photo of each sample", fontsize=11)
        ax.ticklabel_format(useOffset=False, style="plain")
        return figure_png(fig)
    finally:
        plt.close(fig)


def _simulation(report: dict, folder: Path) -> str:
    """Each network's model per surface class: completeness within 10 cm, median and RMS error."""
    from voar.simulate.baselines import NETWORK_NAMES

    def stats(net: dict, cls: str) -> list[str]:
        comp = (net.get("completeness", {}).get("by_class", {}).get(cls)) or {}
        acc = net.get("accuracy", {}).get("by_class", {}).get(cls) or {}
        share = "-" if comp.get("10cm") is None else f"{100 * comp['10cm']:.1f}%"
        error = "-" if acc.get("median_m") is None else f"{100 * acc['median_m']:.1f} / {100 * acc['rms_m']:.1f} cm"
        return [share, error]

    header = ["network", "photos", "registered"]
    for cls in ("ground", "roof", "wall"):
        header += [f"{cls}: complete ≤10 cm", f"{cls}: error median / RMS"]
    rows = []
    for label, net in report["networks"].items():
        row = [NETWORK_NAMES.get(label, label), str(net["photos"]), str(net.get("registered", "-"))]
        for cls in ("ground", "roof", "wall"):
            row += stats(net, cls)
        rows.append(row)
    profile = report.get("profile", {}).get("name", "")
    out = paragraph(
        f"Each network flown in a virtual camera over the true scene ({report.get('truth', {}).get('source', '')}), "
        f"reconstructed with COLMAP and dense stereo, and measured against it ({profile} profile): the share of each "
        "surface with a model point within 10 cm, and how far the model's points lie from it. The baselines fly the "
        "plan's photo count."
    )
    out += table(header, rows, numeric=set(range(1, len(header))))
    maps = "".join(
        picture(_read(folder / label / "error-map.png"), f"{NETWORK_NAMES.get(label, label)}: error map")
        for label in report["networks"]
        if (folder / label / "error-map.png").is_file()
    )
    return out + maps


def _comparison(summary: dict, spec: JobSpec, run_dir: Path) -> str:
    rows = comparison_rows(summary, spec.fitness.objective)
    out = table(["", "optimised", "standard grid"], [list(r) for r in rows], numeric={1, 2})
    out += paragraph(
        f"The grid: {summary['grid']['altitude_agl_m']:.1f} m above ground, lines at {summary['grid']['angle_deg']:.0f}°. "
        + " ".join(summary["grid"].get("notes", [])),
        "note",
    )
    history = None
    if (run_dir / "history.parquet").is_file():
        import pyarrow.parquet as pq

        history = pq.read_table(run_dir / "history.parquet")
    out += figure(figures.convergence(history, OBJECTIVE_LABELS[spec.fitness.objective]), "convergence-figure")
    out += figure(figures.photos_curve(summary.get("photos")), "photos-figure")
    return out


def _sorties(
    site: Site, mission: Mission | None, paths: Sequence[npt.NDArray[np.float64]], summary: dict, spec: JobSpec, run_dir: Path
) -> str:
    from voar.route.flight import leg_clearance

    if mission is None:
        return paragraph("This run has no mission.")
    full_s = spec.route.battery_min * 60.0
    rows = []
    for sortie, path in zip(mission.sorties, paths):
        flown = path[1:-1]  # the vertical take-off and landing are not legs over terrain
        clear, _, agl = leg_clearance(site.terrain, flown[:-1], flown[1:], site.terrain.cell_m)
        rows.append(
            [
                sortie.index,
                len(sortie.photos),
                f"{sortie.time_s / 60:.1f}",
                f"{sortie.distance_m:.0f}",
                f"{100 * sortie.time_s / full_s:.0f}%",
                f"{float(clear.min()):.1f}",
                f"{float(agl.max()):.1f}",
            ]
        )
    out = table(
        ["sortie", "photos", "flight time (min)", "distance (m)", "battery used", "lowest clearance (m)", "highest above ground (m)"],
        rows,
        numeric=set(range(7)),
    )
    out += paragraph(
        f"Battery {spec.route.battery_min:g} min, {spec.route.reserve_pct:g}% kept in reserve; take-off heading "
        + (
            "not known, so each sortie's first photo waits for a 180° turn."
            if spec.route.takeoff_heading_deg is None
            else f"{spec.route.takeoff_heading_deg:g}°."
        ),
        "note",
    )
    return out + picture(_read(run_dir / "profile.png"), "altitude and clearance profile")


def _tiles(tiles: dict, run_dir: Path) -> str:
    """The tile grid and seams (``voar.optimize.tiles``): a picture and a row per tile and seam."""
    text = paragraph(
        f"The site was planned in {tiles['rows']} x {tiles['cols']} tiles of {tiles['width_m']:.0f} x {tiles['height_m']:.0f} m, each "
        f"seeing a halo of {tiles['reach_m']:.0f} m (the far limit) and the cameras of the tiles planned before it; then the cameras within "
        f"reach of each border were re-optimised with every other camera fixed. {tiles['evaluations']:,} evaluations in {tiles['wall_s']:.1f} s."
    )
    tile_rows = [
        [t["tile"], t["phase"] + 1, t["photos"], t["samples"], t["fixed"], f"{t['score']:.1f}", t["evaluations"], f"{t['wall_s']:.1f}"]
        for t in tiles["tiles"]
    ]
    seam_rows = [
        [
            s["seam"],
            "vertical" if s["vertical"] else "horizontal",
            s["phase"] + 1,
            s["photos"],
            f"{s['before']:.1f}",
            f"{s['after']:.1f}",
            "kept" if s["accepted"] else "not kept",
            f"{s['wall_s']:.1f}",
        ]
        for s in tiles["seams"]
    ]
    return (
        text
        + picture(_read(run_dir / "tiles.png"), "tile grid and seams")
        + table(
            ["tile", "phase", "photos", "samples", "fixed cameras", "score", "evaluations", "wall s"], tile_rows, {0, 1, 2, 3, 4, 5, 6, 7}
        )
        + table(["seam", "border", "phase", "photos", "score before", "score after", "", "wall s"], seam_rows, {0, 2, 3, 4, 5, 7})
    )


def _privacy(privacy: dict, run_dir: Path) -> str:
    rows = [[k, v] for k, v in privacy.items() if isinstance(v, (int, float, str))]
    return table(["", ""], rows) + picture(_read(run_dir / "privacy" / "map.png"), "privacy audit map")


def _missions(summary: dict, spec: JobSpec) -> str:
    files = [f for f in summary.get("missions", []) if not f.endswith(".json")]
    rows = [[Path(f).name, Path(f).suffix.lstrip(".")] for f in files]
    out = table(["file (in missions/)", "format"], rows)
    skipped = summary.get("missions_skipped") or {}
    if skipped:
        out += table(["format not written", "why"], [[k, v] for k, v in skipped.items()])
    out += paragraph(f"MAVLink files: autopilot {spec.mission.autopilot}, altitudes {spec.mission.frame}; set on the aircraft:")
    out += table(["parameter", "value", "why"], [list(r) for r in AIRCRAFT_SETTINGS[spec.mission.autopilot]])
    return out


def _reproduce(summary: dict, job: Job) -> str:
    rows = [
        ["run", summary["run_id"]],
        ["seed", summary["seed"]],
        ["host", summary.get("host", "")],
        ["started", summary.get("started", "")],
        ["finished", summary.get("finished", "")],
        ["overrides", " ".join(summary.get("overrides", [])) or "none"],
    ]
    rows += [[f"version of {k}", v] for k, v in summary.get("versions", {}).items()]
    timings = summary.get("timings_s", {})
    out = table(["", ""], rows) + table(["stage", "seconds"], [[k, f"{v:.2f}"] for k, v in timings.items()], numeric={1})
    out += paragraph("The job as planned (the overrides above apply on top):") + preformatted(job.text)
    return (
        out
        + paragraph("Run again with the same job, overrides and seed to get the same network and mission:", "note")
        + preformatted(
            shlex.join(
                [
                    "voar",
                    "plan",
                    job.path.name if job.path else "JOB.toml",
                    *(a for o in summary.get("overrides", []) for a in ("--set", o)),
                ]
            )
        )
    )


def _read(path: Path) -> bytes | None:
    return path.read_bytes() if path.is_file() else None
