"""``simulate_run``: fly a recorded run's network and its grid in a virtual camera, reconstruct
both with COLMAP, and measure each model against the true scene.

Everything is written to ``<run>/simulate/`` at once when both networks are done (a failed
simulation leaves the folder and the store as they were), and a ``simulate`` table joins the
run's record in the store: one row per network and surface class (``row = "model"``) and one
per measured element (``row = "element"``).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, SupportsFloat

import numpy as np

from voar.errors import SimulateError, StoreError
from voar.simulate.baselines import NETWORK_LABELS, NETWORK_NAMES

if TYPE_CHECKING:
    import pyarrow as pa

    from voar.camera import Camera
    from voar.config import Job
    from voar.kernels.scene import Scene
    from voar.simulate.profiles import Profile
    from voar.simulate.render import RayCaster
    from voar.simulate.scene import TrueScene
    from voar.simulate.sfm import Sparse
    from voar.site import Site
    from voar.store import RunStore

__all__ = ["simulate_run", "simulate_network", "photo_names", "NETWORKS"]

#: The networks a run holds: its optimised network and its standard grid.  The other
#: baselines (``voar.simulate.baselines``) are planned when simulated, at the plan's count.
NETWORKS = (("plan", "network.parquet"), ("grid", "grid.csv"))
VERSIONED = ("pycolmap", "opencv-python-headless", "embreex", "numpy", "voar")


class _Bar(Protocol):
    """A progress bar in named stages (``voar.progress.StageProgress``)."""

    def stage(self, name: str, total: int) -> None: ...

    def update(self, done: int) -> None: ...


def _check_optional() -> None:
    """One sentence naming the missing extra, before any work is done."""
    missing = []
    for module, package in (("pycolmap", "pycolmap"), ("cv2", "opencv-python-headless"), ("embreex", "embreex")):
        try:
            __import__(module)
        except ImportError:
            missing.append(package)
    if missing:
        raise SimulateError(
            f"voar simulate needs {', '.join(missing)}, which {'is' if len(missing) == 1 else 'are'} not installed: run pip install -e '.[simulate]' (make test installs it)."
        )


def load_run(store: RunStore, run_id: str) -> tuple[Job, Site, Camera, dict[str, np.ndarray]]:
    """(job, site, camera, {network: poses}) of a recorded, successful run."""
    from voar.config import job_from_text
    from voar.inputs import camera_for, site_for
    from voar.poses import read_poses

    row = store.run(run_id)
    if row["status"] != "ok":
        raise StoreError(f"Run {run_id} failed ({row.get('error')}), so it has no network to simulate: plan the job again.")
    run_dir = store.run_dir(run_id)
    summary_path = run_dir / "summary.json"
    if not summary_path.is_file():
        raise StoreError(f"Run {run_id} has no summary.json in {run_dir}: plan the job again.")
    summary = json.loads(summary_path.read_text(encoding="utf-8"))
    job = job_from_text(row["job_toml"], overrides=row.get("overrides") or [], base_dir=Path(summary.get("job_dir", run_dir)))
    site = site_for(job)
    camera = camera_for(job)
    networks = {}
    for label, name in NETWORKS:
        path = run_dir / name
        if not path.is_file():
            raise StoreError(f"Run {run_id} has no {name} in {run_dir}: plan the job again.")
        networks[label] = read_poses(path, site.frame)
    return job, site, camera, networks


def simulate_run(
    store: RunStore,
    run_id: str,
    profile: Profile,
    *,
    bar: _Bar | None = None,
    say: Callable[[str], object] = lambda msg: None,
    visibility_only: bool = False,
    networks: Sequence[str] = NETWORK_LABELS,
) -> tuple[dict[str, Any], Path | None]:
    """Simulate a recorded run's network beside its baselines (``networks``, of
    ``NETWORK_LABELS``, the plan always first); returns (simulate.json contents, folder).

    ``visibility_only`` runs just the visibility check and writes nothing (folder None).
    """
    from voar.kernels.scene import scene_for
    from voar.simulate.render import RayCaster
    from voar.simulate.truth import true_scene
    from voar.versions import package_versions

    _check_optional()
    unknown = [k for k in networks if k not in NETWORK_LABELS]
    if unknown:
        raise SimulateError(f"Unknown network '{unknown[0]}' to simulate: choose among {', '.join(NETWORK_LABELS)}.")
    job, site, camera, held = load_run(store, run_id)
    run_dir = store.run_dir(run_id)
    seed = int(job.spec.optimizer.seed)
    started = time.perf_counter()
    for stale in run_dir.glob(".simulate.*"):  # left by a simulation that was killed
        shutil.rmtree(stale, ignore_errors=True)
    # A visibility check writes nothing to the run, so it works outside it.
    tmp = Path(tempfile.mkdtemp(prefix=".simulate.", dir=None if visibility_only else run_dir))
    log_path = tmp / "simulate.log"
    log_file = open(log_path, "a", encoding="utf-8")

    def log(line: str) -> None:
        log_file.write(f"{time.strftime('%H:%M:%S')} {line}\n")
        log_file.flush()

    def tell(line: str) -> None:
        log(line)
        say(line)

    bar = _LoggedBar(bar, log)

    try:
        t = time.perf_counter()
        truth = true_scene(site)
        caster = RayCaster(truth)
        kernel_scene = scene_for(site, camera, job.spec.camera, job.spec.fitness)
        tell(f"true scene: {truth.source}, {truth.n_faces:,} faces ({time.perf_counter() - t:.1f} s)")
        flown = judged_networks(job, site, camera, kernel_scene, held, networks, tell)
        results: dict[str, dict[str, Any]] = {}
        flown_as: dict[bytes, str] = {}
        for label, poses in flown.items():
            # The same poses give the same model (the simulation is seeded): a baseline that
            # comes out as another network (the oblique grid with no room for its obliques)
            # takes that network's result and files.
            key = np.ascontiguousarray(poses, dtype=np.float64).tobytes()
            if key in flown_as:
                same = flown_as[key]
                results[label] = {**results[same], "same_as": same}
                if (tmp / same).is_dir():
                    shutil.copytree(tmp / same, tmp / label)
                tell(f"{NETWORK_NAMES.get(label, label)}: the same photos as the {NETWORK_NAMES.get(same, same)}, its model taken")
                continue
            flown_as[key] = label
            results[label] = simulate_network(
                label,
                poses,
                site=site,
                camera=camera,
                truth=truth,
                caster=caster,
                kernel_scene=kernel_scene,
                profile=profile,
                out_dir=tmp / label,
                seed=seed,
                bar=bar,
                say=tell,
                visibility_only=visibility_only,
            )
        report = {
            "run_id": run_id,
            "site": site.name,
            "profile": asdict(profile),
            "visibility_only": visibility_only,
            "truth": {"source": truth.source, "faces": truth.n_faces},
            "seed": seed,
            "versions": package_versions(VERSIONED),
            "networks": results,
            "wall_s": time.perf_counter() - started,
        }
        if visibility_only:
            # A check, not a simulation: it must not replace an earlier simulation's files or rows.
            return report, None
        (tmp / "simulate.json").write_text(json.dumps(report, indent=2, default=_json_default), encoding="utf-8")
        log_file.close()
        target = _swap_in(tmp, run_dir / "simulate")
        store.add_table(run_id, "simulate", table_rows(report))
        if (run_dir / "report.html").is_file():
            from voar.report import report_run

            report_run(store, run_id)  # the page the surveyor sends now shows the judged models
        store.update_files(run_id, [str(p.relative_to(run_dir)) for p in run_dir.rglob("*") if p.is_file() and not _hidden(p, run_dir)])
        return report, target
    finally:
        if not log_file.closed:
            log_file.close()
        shutil.rmtree(tmp, ignore_errors=True)


def judged_networks(
    job: Job,
    site: Site,
    camera: Camera,
    scene: Scene,
    held: dict[str, np.ndarray],
    networks: Sequence[str],
    say: Callable[[str], object] = lambda m: None,
) -> dict[str, np.ndarray]:
    """{label: poses} of the plan and the asked baselines, each at the plan's photo count."""
    from voar.simulate.baselines import greedy_network, nadir_grid, oblique_grid

    photos = held["plan"].shape[0]
    plans = {
        "grid": lambda: nadir_grid(job, site, camera, photos, held["grid"]),
        "oblique-grid": lambda: oblique_grid(job, site, camera, photos),
        "greedy": lambda: greedy_network(job, site, camera, scene, photos),
    }
    out = {"plan": held["plan"]}
    for label in NETWORK_LABELS[1:]:
        if label in networks:
            t = time.perf_counter()
            out[label] = plans[label]()
            say(f"{NETWORK_NAMES[label]}: {out[label].shape[0]} photos ({time.perf_counter() - t:.1f} s)")
    return out


def simulate_network(
    label: str,
    poses: np.ndarray,
    *,
    site: Site,
    camera: Camera,
    truth: TrueScene,
    caster: RayCaster,
    kernel_scene: Scene,
    profile: Profile,
    out_dir: Path,
    seed: int,
    bar: _Bar | None = None,
    say: Callable[[str], object] = lambda m: None,
    visibility_only: bool = False,
    tagged_centres: np.ndarray | None = None,
    on_sparse: Callable[[Sparse], object] | None = None,
    on_reference: Callable[[int, list[int], list[np.ndarray]], object] | None = None,
) -> dict[str, Any]:
    """Visibility check, renders, SfM, dense and measurement of one network; files in ``out_dir``.

    ``tagged_centres`` (n, 3) are the positions written into the photos' tags, which guide the
    matching and the alignment (default: the planned centres); giving others simulates a
    tagging fault.  ``on_sparse`` sees the sparse model and ``on_reference`` each reference
    photo's stereo partners and depth maps (``dense_points``), for diagnosis.
    """
    import cv2

    from voar.simulate.dense import dense_points, patch_match_points, use_patch_match
    from voar.simulate.measure import accuracy, completeness, element_lengths, face_index
    from voar.simulate.ply import write_ply
    from voar.simulate.render import intrinsics_for, look_at_points, render_photo
    from voar.simulate.sfm import footprint_diameter_m, run_sfm
    from voar.simulate.visibility import reach_for, visibility_agreement

    out_dir.mkdir(parents=True, exist_ok=True)
    timings = {}
    poses = np.asarray(poses, dtype=np.float64)
    n = poses.shape[0]
    t = time.perf_counter()
    _stage(bar, f"{label}: visibility vs truth", 1)
    vis = visibility_agreement(kernel_scene, caster, site.samples, poses, reach_for(site.terrain.cell_m))
    _done(bar, 1)
    timings["visibility"] = time.perf_counter() - t
    say(f"{label}: visibility agreement {_pct(vis['overall']['agreement'])} overall, walls {_pct(vis['walls']['agreement'])}")
    result = {"photos": n, "visibility": vis, "timings_s": timings}
    if visibility_only:
        return result

    intr = intrinsics_for(camera, profile.width_px)
    images_dir = out_dir / "images"
    thumbs_dir = out_dir / "thumbnails"
    images_dir.mkdir()
    thumbs_dir.mkdir()
    names = photo_names(n)
    images = []
    t = time.perf_counter()
    _stage(bar, f"{label}: rendering {n} photos at {intr.width}x{intr.height}", n)
    thumb_w = min(profile.thumbnail_px, intr.width)
    thumb_h = max(1, int(round(intr.height * thumb_w / intr.width)))
    for i, pose in enumerate(poses):
        image = render_photo(caster, pose, intr, seed=seed)
        images.append(image)
        cv2.imwrite(str(images_dir / names[i]), image)
        cv2.imwrite(str(thumbs_dir / names[i].replace(".png", ".jpg")), cv2.resize(image, (thumb_w, thumb_h), interpolation=cv2.INTER_AREA))
        _done(bar, i + 1)
    timings["render"] = time.perf_counter() - t

    t = time.perf_counter()
    ground_z = float(np.median(site.terrain.heights_m))
    look_at = look_at_points(poses, ground_z, kernel_scene.far_m)
    distance = float(np.median(np.linalg.norm(look_at - poses[:, :3], axis=1)))
    footprint = 0.8 * footprint_diameter_m(intr, distance)
    _stage(bar, f"{label}: structure from motion (COLMAP)", 3)
    steps = iter(range(1, 4))
    tagged = poses[:, :3] if tagged_centres is None else np.asarray(tagged_centres, dtype=np.float64)

    def sfm_say(m: str) -> None:
        say(f"{label}: {m}")
        _done(bar, next(steps, 3))

    sparse = run_sfm(
        images_dir,
        names,
        intr,
        tagged,
        look_at + (tagged - poses[:, :3]),
        footprint,
        caster.origin,
        out_dir / "colmap",
        profile,
        seed,
        say=sfm_say,
    )
    _done(bar, 3)
    timings["sfm"] = time.perf_counter() - t
    say(f"{label}: {sparse.n_registered} of {n} photos registered, {sparse.points.shape[0]:,} sparse points")
    write_ply(out_dir / "sparse.ply", sparse.points)
    if on_sparse is not None:
        on_sparse(sparse)

    dense = np.zeros((0, 3))
    dense_method = None
    if profile.dense and sparse.aligned:
        t = time.perf_counter()
        _stage(bar, f"{label}: dense stereo", max(sparse.n_registered, 1))
        if use_patch_match():
            dense_method = "COLMAP PatchMatch (CUDA)"
            dense = patch_match_points(images_dir, out_dir / "colmap", caster.origin, say=lambda m: say(f"{label}: {m}"))
        else:
            dense_method = "two-pair SGBM stereo (CPU)"
            dense = dense_points(
                images,
                sparse,
                intr,
                profile,
                say=lambda m: say(f"{label}: {m}"),
                progress=lambda d, tot: _done(bar, d),
                on_reference=on_reference,
            )
        timings["dense"] = time.perf_counter() - t
        write_ply(out_dir / "dense.ply", dense)
    shutil.rmtree(images_dir)  # the thumbnails stay; full renders are cheap to make again

    t = time.perf_counter()
    _stage(bar, f"{label}: measuring against the truth", 1)
    model = dense if dense.shape[0] else sparse.points
    if not sparse.aligned:
        model = np.zeros((0, 3))
    index = face_index(truth)
    acc = accuracy(truth, model, index=index)
    # Each class's completeness counts its own points only (the class of their nearest true face).
    comp = completeness(truth, model, n_samples=profile.completeness_samples, seed=seed, point_class=np.asarray(truth.face_class)[acc.face])
    elements = element_lengths(truth.elements, model, seed=seed) if truth.elements else []
    sparse_acc = accuracy(truth, sparse.points if sparse.aligned else np.zeros((0, 3)), index=index).summary
    if model.shape[0]:
        from voar.plots.simulate import plot_error_map

        title = f"{NETWORK_NAMES.get(label, label).capitalize()}: {n} photos, {sparse.n_registered} registered, {'dense' if dense.shape[0] else 'sparse'} model"
        plot_error_map(model[acc.kept], acc.dist_m[acc.kept], site.aoi_local, out_dir / "error-map.png", title=title)
    _done(bar, 1)
    timings["measure"] = time.perf_counter() - t
    reg = sparse.registered
    centre_err = np.linalg.norm(sparse.centre[reg] - poses[reg, :3], axis=1) if reg.any() else np.zeros(0)
    result.update(
        {
            "render": {"width_px": intr.width, "height_px": intr.height, "fx_px": intr.fx},
            "registered": sparse.n_registered,
            "models": sparse.models,
            "pairs_matched": sparse.pairs,
            "aligned": sparse.aligned,
            "camera_centre_error_m": {
                "mean": _f(centre_err.mean()) if centre_err.size else None,
                "max": _f(centre_err.max()) if centre_err.size else None,
            },
            "sparse_points": int(sparse.points.shape[0]),
            "dense_points": int(dense.shape[0]),
            "model": "dense" if dense.shape[0] else "sparse",
            "dense_method": dense_method,
            "accuracy": acc.summary,
            "sparse_accuracy": sparse_acc,
            "completeness": comp,
            "elements": elements,
            "notes": list(sparse.notes),
        }
    )
    return result


def photo_names(n: int) -> list[str]:
    """The file names of a network's ``n`` renders, in pose order (COLMAP's image names)."""
    return [f"photo-{i:03d}.png" for i in range(n)]


def table_rows(report: dict[str, Any]) -> pa.Table:
    """The ``simulate`` store table: model rows per (network, class) and element rows."""
    cols: dict[str, list] = {
        k: []
        for k in (
            "row",
            "network",
            "item",
            "photos",
            "registered",
            "points",
            "mean_m",
            "p95_m",
            "interval_lo_m",
            "interval_hi_m",
            "complete_5cm",
            "complete_10cm",
            "complete_20cm",
            "vis_agreement",
            "vis_false_visible",
            "vis_false_hidden",
            "truth_m",
            "measured_m",
            "error_pct",
            "profile",
        )
    }
    profile = report["profile"]["name"]

    def add(**values: Any) -> None:
        for key in cols:
            cols[key].append(values.get(key))

    vis_class = {"all": "overall", "ground": "ground", "roof": "roof", "wall": "walls"}
    for net, res in report["networks"].items():
        vis = res["visibility"]
        for item in ("all", "ground", "roof", "wall"):
            v = vis[vis_class[item]] if item in ("all", "wall") else vis["by_class"][item]
            acc = res.get("accuracy", {})
            a = acc if item == "all" else acc.get("by_class", {}).get(item, {})
            comp = res.get("completeness", {})
            c = comp if item == "all" else comp.get("by_class", {}).get(item) or {}
            interval = a.get("interval95_m") or [None, None]
            add(
                row="model",
                network=net,
                item=item,
                photos=res["photos"],
                registered=res.get("registered"),
                points=a.get("n_points"),
                mean_m=a.get("mean_m"),
                p95_m=a.get("p95_m"),
                interval_lo_m=interval[0],
                interval_hi_m=interval[1],
                complete_5cm=c.get("5cm"),
                complete_10cm=c.get("10cm"),
                complete_20cm=c.get("20cm"),
                vis_agreement=v["agreement"],
                vis_false_visible=v["false_visible"],
                vis_false_hidden=v["false_hidden"],
                profile=profile,
            )
        for e in res.get("elements", []):
            add(
                row="element",
                network=net,
                item=e["name"],
                photos=res["photos"],
                registered=res.get("registered"),
                points=e.get("n_points"),
                truth_m=e.get("truth_m"),
                measured_m=e.get("measured_m"),
                error_pct=e.get("error_pct"),
                profile=profile,
            )
    import pyarrow as pa

    floats = {
        "mean_m",
        "p95_m",
        "interval_lo_m",
        "interval_hi_m",
        "complete_5cm",
        "complete_10cm",
        "complete_20cm",
        "vis_agreement",
        "vis_false_visible",
        "vis_false_hidden",
        "truth_m",
        "measured_m",
        "error_pct",
    }
    ints = {"photos", "registered", "points"}
    return pa.table({k: pa.array(v, pa.float64() if k in floats else pa.int64() if k in ints else pa.string()) for k, v in cols.items()})


def _swap_in(tmp: Path, target: Path) -> Path:
    old = target.parent / ".simulate.old"
    shutil.rmtree(old, ignore_errors=True)
    if target.exists():
        target.rename(old)
    os.replace(tmp, target)
    shutil.rmtree(old, ignore_errors=True)
    return target


def _hidden(path: Path, root: Path) -> bool:
    return any(part.startswith(".") for part in path.relative_to(root).parts)


class _LoggedBar:
    """The caller's progress bar (or none), with every stage also written to the log."""

    def __init__(self, bar: _Bar | None, log: Callable[[str], None]) -> None:
        self._bar = bar
        self._log = log

    def stage(self, name: str, total: int) -> None:
        self._log(f"start {name} ({total} steps)")
        if self._bar is not None:
            self._bar.stage(name, total)

    def update(self, done: int) -> None:
        if self._bar is not None:
            self._bar.update(done)


def _stage(bar: _Bar | None, name: str, total: int) -> None:
    if bar is not None:
        bar.stage(name, total)


def _done(bar: _Bar | None, done: int) -> None:
    if bar is not None:
        bar.update(done)


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.1f}%"


def _f(v: SupportsFloat) -> float:
    return float(v)


def _json_default(o: object) -> object:
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
