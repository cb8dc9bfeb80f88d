"""Where the stereo step fails: its misses on one surface class, by the geometry of the pair.

Simulates one network of a run (``voar simulate``'s full profile) and, for every reference
photo's two stereo partners, takes the true surface points of a class (roofs by default) that
both photos see (inside the frame, not hidden in the true scene) and counts those the pair's
depth map left unmatched.  The misses are shown by the angle by which the pair's baseline
leaves the image plane and by the angle between the optical axes: the reconstruction
objective's ``baseline_weight`` and ``axes_weight`` rest on these figures.

    .venv/bin/python benchmarks/stereo_pairs.py --store runs RUN_ID [--network plan|grid] [--surface roof]
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import numpy as np

from voar.kernels.scene import scene_for
from voar.simulate.measure import _sample_faces
from voar.simulate.profiles import get_profile
from voar.simulate.render import RayCaster, intrinsics_for
from voar.simulate.run import load_run, simulate_network
from voar.simulate.truth import true_scene
from voar.site.samples import KIND_NAMES
from voar.store import RunStore

BASELINE_BINS_DEG = (0, 2, 5, 8, 12, 16, 20, 25, 35, 45)
AXES_BINS_DEG = (0, 2, 5, 10, 20, 30)


def seen_by(pose, rotation, centre, k, w, h, points, caster):
    """(in view, row, col): which points a photo sees (in its frame, first hit), and where."""
    cam = (points - centre) @ rotation.T
    z = cam[:, 2]
    front = z > 0.1
    u = k[0, 0] * cam[:, 0] / np.where(front, z, 1.0) + k[0, 2]
    v = k[1, 1] * cam[:, 1] / np.where(front, z, 1.0) + k[1, 2]
    inside = front & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    ray = points - pose[:3]
    length = np.linalg.norm(ray, axis=1)
    hit, _ = caster.cast(np.broadcast_to(pose[:3], ray.shape), ray / length[:, None])
    return inside & (hit >= length - 0.05), np.clip(v, 0, h - 1).astype(int), np.clip(u, 0, w - 1).astype(int)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--store", default="runs")
    ap.add_argument("--network", default="plan", choices=["plan", "grid"])
    ap.add_argument("--surface", default="roof", choices=list(KIND_NAMES.values()))
    ap.add_argument("--samples", type=int, default=4000, help="true surface points of the class")
    args = ap.parse_args()
    job, site, camera, networks = load_run(RunStore(args.store), args.run)
    poses = networks[args.network]
    profile = get_profile("full")
    truth = true_scene(site)
    caster = RayCaster(truth)
    sparse_of, refs = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        simulate_network(
            args.network,
            poses,
            site=site,
            camera=camera,
            truth=truth,
            caster=caster,
            kernel_scene=scene_for(site, camera, job.spec.camera, job.spec.fitness),
            profile=profile,
            out_dir=Path(tmp) / "net",
            seed=int(job.spec.optimizer.seed),
            say=print,
            on_sparse=lambda s: sparse_of.update(model=s),
            on_reference=lambda i, used, depths: refs.update({i: list(zip(used, [d.astype(np.float32) for d in depths]))}),
        )
    sparse = sparse_of["model"]
    intr = intrinsics_for(camera, profile.width_px)
    k = intr.matrix.copy()
    k[:2] *= profile.dense_scale
    w, h = int(round(intr.width * profile.dense_scale)), int(round(intr.height * profile.dense_scale))
    code = next(c for c, name in KIND_NAMES.items() if name == args.surface)
    faces = np.flatnonzero(np.asarray(truth.in_aoi, dtype=bool) & (np.asarray(truth.face_class) == code))
    points, _ = _sample_faces(truth, faces, args.samples, np.random.default_rng(0))
    view = {i: seen_by(poses[i], sparse.rotation[i], sparse.centre[i], k, w, h, points, caster) for i in refs}
    for j in {j for pairs in refs.values() for j, _ in pairs} - set(view):
        view[j] = seen_by(poses[j], sparse.rotation[j], sparse.centre[j], k, w, h, points, caster)
    rows = []  # (baseline out of plane deg, axes deg, points both see, of them unmatched)
    for i, pairs in refs.items():
        in_i, r, c = view[i]
        for j, depth in pairs:
            both = in_i & view[j][0]
            if both.sum() < 20:
                continue
            base = sparse.centre[j] - sparse.centre[i]
            mean_axis = sparse.rotation[i][2] + sparse.rotation[j][2]
            out_of_plane = math.degrees(math.asin(min(abs(base @ mean_axis) / (np.linalg.norm(base) * np.linalg.norm(mean_axis)), 1.0)))
            axes = math.degrees(math.acos(np.clip(sparse.rotation[i][2] @ sparse.rotation[j][2], -1.0, 1.0)))
            missed = int((~np.isfinite(depth[r[both], c[both]])).sum())
            rows.append((out_of_plane, axes, int(both.sum()), missed))
    table = np.array(rows, dtype=np.float64).reshape(-1, 4)
    print(f"\n{site.name}, {args.network} of {args.run}: {args.surface} points both photos of a stereo pair see, left unmatched\n")
    for name, col, bins in (("baseline out of the image plane", 0, BASELINE_BINS_DEG), ("optical axes apart", 1, AXES_BINS_DEG)):
        print(f"| {name} | pairs | points | unmatched |\n|---|---|---|---|")
        for lo, hi in zip(bins[:-1], bins[1:]):
            m = (table[:, col] >= lo) & (table[:, col] < hi)
            if m.any():
                print(f"| {lo}-{hi}° | {int(m.sum())} | {int(table[m, 2].sum()):,} | {100 * table[m, 3].sum() / table[m, 2].sum():.0f} % |")
        print()


if __name__ == "__main__":
    main()
