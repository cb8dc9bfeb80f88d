"""Forbid mode on real rasters: the Amsterdam strip and a Minnesota yard stay out of every photo
and of the whole flight, re-checked point by point with the NumPy reference kernel.

The re-check builds its own scene of every private point (far limit from the camera's optics and
``privacy.max_gsd_m``, any facing view counts) and tests each photo pose, and the flight every
half second of flying time with the camera pose the mission holds, with
``voar.kernels.reference.camera_views`` — not the compiled kernel the planner used, and not the
sectors.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely

from voar.camera import get_camera
from voar.config import load_job
from voar.inputs import camera_for, site_for
from voar.kernels import reference
from voar.kernels.scene import build_scene
from voar.mission.export import MISSION_JSON
from voar.mission.model import Mission, sortie_paths
from voar.pipeline import run_job
from voar.poses import read_poses
from voar.privacy import privacy_setup
from voar.privacy.audit import mission_hops, transit_positions
from voar.route.flight import FlightModel

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"


def polygon_toml(site, xs, ys) -> str:
    lon, lat = site.frame.to_lonlat(np.array(xs, float), np.array(ys, float))
    return "[" + ", ".join(f"[{a:.8f}, {b:.8f}]" for a, b in zip(lon, lat)) + "]"


def amsterdam_strip(site) -> str:
    """The terrain east of the AOI: about 4 m x 50 m, the issue's strip as far as the raster reaches."""
    _, _, xmax, _ = site.aoi_local.bounds
    _, ty0, tx1, ty1 = site.terrain.bounds_m
    return polygon_toml(site, [xmax, tx1, tx1, xmax], [ty0, ty0, ty1, ty1])


def minnesota_yard(site) -> str:
    """A 40 m x 40 m yard in the middle of the AOI."""
    c = site.aoi_local.centroid
    return polygon_toml(site, [c.x - 20, c.x + 20, c.x + 20, c.x - 20], [c.y - 20, c.y - 20, c.y + 20, c.y + 20])


CASES = {
    "amsterdam-strip": ('site.demo="amsterdam-ahn3"', 30, amsterdam_strip),
    "minnesota-yard": ('site.demo="minnesota-lidar"', 40, minnesota_yard),
}


@pytest.mark.parametrize("case", list(CASES))
def test_forbid_keeps_every_private_point_out_of_photos_and_flight(case, tmp_path):
    demo, photos, zone_of = CASES[case]
    base = [demo, f"network.photos={photos}", "optimizer.generations=20"]
    zone = f'privacy.zones=[{{name = "{case}", polygon = {zone_of(site_for(load_job(DEMO, base)))}}}]'
    job = load_job(DEMO, [*base, zone, 'privacy.mode="forbid"'])
    result = run_job(job, store_root=tmp_path)
    summary = result.summary["privacy"]
    assert summary["samples_seen"] == summary["photos_over_zones"] == summary["legs_over_zones"] == 0

    site, camera = site_for(job), camera_for(job)
    privacy = privacy_setup(job, site, camera)
    samples, rules = privacy.samples, job.spec.privacy
    assert samples.n == summary["samples"] > 500
    far = rules.max_gsd_m * camera.focal_mm / camera.pixel_pitch_mm
    scene = build_scene(samples, site.terrain, camera, near_m=0.01, far_m=far, max_incidence_deg=90.0, surface=site.surface)
    poses = read_poses(result.run_dir / "network.parquet", site.frame)
    mission = Mission.load(result.run_dir / "missions" / MISSION_JSON)
    zones = privacy.private_local()
    # Photos: none sees a private point, none stands over a zone.
    for pose in poses:
        assert reference.camera_views(scene, pose)[0].size == 0
    assert not shapely.intersects_xy(zones, poses[:, 0], poses[:, 1]).any()
    # The flight, every half second, with the pose the camera holds there.
    model = FlightModel.from_spec(job.spec.route, get_camera(job.spec.camera.model))
    checks = 0
    for hop in mission_hops(site, mission):
        for x, y, z in transit_positions(hop.points, model, 0.5):
            assert reference.camera_views(scene, (x, y, z, hop.yaw_deg, hop.pitch_deg))[0].size == 0
            checks += 1
    assert checks >= summary["transit_checks"]
    # No leg crosses a zone's interior.
    for path in sortie_paths(mission, site.frame):
        inside = shapely.intersection(shapely.LineString(path[:, :2]), zones)
        assert inside.length - shapely.intersection(inside, zones.boundary).length < 1e-6
    audit = json.loads((result.run_dir / "privacy" / "audit.json").read_text())
    assert audit["samples_seen"] == 0 and audit["sectors"] == samples.n_sectors
