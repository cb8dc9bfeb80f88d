"""Visibility models against the truth: how often the kernels' seen/unseen verdict for a
(camera, sample) pair matches ray casting on the true scene, by surface class.

Rows:
- ``kernels``: the numba kernels as the optimiser runs them (the line of sight over the step
  surface where a cell holds a step, the bilinear DSM elsewhere);
- ``Embree, DSM mesh``: the same rules and samples with the line of sight cast by Embree over
  the DSM's own mesh (``raster_scene``), an independent check of the kernels' walk;
- ``Embree, face normals``: that, with each wall sample given the normal of the mesh face it
  stands on instead of the wall's (structure tensor) normal.

The network is the job's standard grid (``voar simulate`` reports the same agreement for any
run's networks).  Target (issue 13): >= 99 % on ground and roofs, >= 97 % on walls.

    .venv/bin/python benchmarks/visibility.py [JOB.toml ...]   (default: the demo and amsterdam-ahn3)
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from voar.config import job_from_text, load_job
from voar.grid import standard_grid
from voar.inputs import camera_for, grid_spec_for, site_for
from voar.kernels.reference import camera_axes
from voar.kernels.scene import scene_for
from voar.kernels.visibility import camera_views
from voar.simulate.render import RayCaster
from voar.simulate.truth import raster_scene, true_scene
from voar.simulate.visibility import CLASSES, reach_for, sample_classes, true_points
from voar.site.samples import KIND_WALL

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"
AMSTERDAM = """
name = "amsterdam"
[site]
demo = "amsterdam-ahn3"
[camera]
model = "gopro-hero3-black-12mp"
[network]
photos = 40
min_agl_m = 11.0
max_agl_m = 45.0
"""


def _rules(pose, points, normals, scene, caster, eps):
    """The kernels' tests (range, frustum, incidence) and a line of sight cast on ``caster``."""
    f, r, u = camera_axes(float(pose[3]), float(pose[4]))
    d = points - pose[:3]
    dist = np.linalg.norm(d, axis=1)
    depth = d @ f
    in_view = (dist >= scene.near_m) & (dist <= scene.far_m) & (depth > 0)
    in_view &= (np.abs(d @ r) <= depth * scene.tan_half_h) & (np.abs(d @ u) <= depth * scene.tan_half_v)
    seen = in_view & (np.einsum("ij,ij->i", normals, -d) >= scene.cos_max_incidence * dist)
    live = np.nonzero(seen)[0]
    start = points[live] + eps * normals[live]
    to = pose[:3] - start
    reach = np.linalg.norm(to, axis=1)
    hit, _ = caster.cast(start, to / reach[:, None])
    seen[live] = hit >= reach - 1e-3
    return seen, in_view


def agreement(job) -> dict:
    site = site_for(job)
    camera = camera_for(job)
    spec = job.spec
    scene = scene_for(site, camera, spec.camera, spec.fitness)
    poses = standard_grid(site, camera, grid_spec_for(job), spec.network).poses
    truth = true_scene(site)
    true_caster = RayCaster(truth)
    dsm_mesh = raster_scene(site)
    dsm_caster = RayCaster(dsm_mesh)
    s = site.samples
    wall = s.kind == KIND_WALL
    reach = reach_for(site.terrain.cell_m)
    tp, tf, ok = true_points(truth, s.xyz, s.normal, reach)
    tn = truth.face_normals()[tf]
    cls = sample_classes(s.kind, s.normal, tn)
    _, mesh_face, _ = true_points(dsm_mesh, s.xyz, s.normal, reach)
    face_normal = np.where(wall[:, None], dsm_mesh.face_normals()[mesh_face], s.normal)
    counts = {m: np.zeros((len(CLASSES), 2)) for m in ("kernels", "Embree, DSM mesh", "Embree, face normals")}
    for pose in poses:
        views = camera_views(scene, pose)
        kernel = np.zeros(s.n, bool)
        orig = scene.order[views.index]
        kernel[orig[orig < s.n]] = True
        truly, in_view = _rules(pose, tp, tn, scene, true_caster, 0.01)
        truly &= ok
        verdicts = {
            "kernels": kernel,
            "Embree, DSM mesh": _rules(pose, s.xyz, s.normal, scene, dsm_caster, scene.eps_m)[0],
            "Embree, face normals": _rules(pose, s.xyz, face_normal, scene, dsm_caster, scene.eps_m)[0],
        }
        for model, said in verdicts.items():
            cand = (in_view & ok) | said
            for k in range(len(CLASSES)):
                m = cand & (cls == k)
                counts[model][k] += (m.sum(), (m & (said == truly)).sum())
    return {
        model: [c[k, 1] / c[k, 0] if c[k, 0] else float("nan") for k in range(len(CLASSES))] for model, c in counts.items()
    }, poses.shape[0]


def main() -> None:
    jobs = [load_job(p) for p in sys.argv[1:]] or [load_job(DEMO), job_from_text(AMSTERDAM, base_dir=Path(tempfile.gettempdir()))]
    print("| site | model | " + " | ".join(CLASSES) + " |")
    print("|---|---|" + "---|" * len(CLASSES))
    for job in jobs:
        t = time.perf_counter()
        rows, n = agreement(job)
        for model, values in rows.items():
            print(
                f"| {job.spec.site.demo or job.spec.name} ({n} grid photos) | {model} | "
                + " | ".join(f"{100 * v:.2f} %" for v in values)
                + " |"
            )
        print(f"|  | ({time.perf_counter() - t:.0f} s) |" + " |" * len(CLASSES))


if __name__ == "__main__":
    main()
