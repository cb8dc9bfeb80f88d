"""Privacy: zones and their samples, the audit (photos, transit, overflight), penalty and forbid modes, routes around zones, the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely

from voar.camera import get_camera
from voar.config import MissionSpec, job_from_text
from voar.errors import PrivacyError, VoarError
from voar.evaluate import evaluate
from voar.kernels import reference
from voar.kernels.scene import scene_for
from voar.kernels.visibility import camera_views
from voar.mission.model import build_mission
from voar.privacy import audit_mission, privacy_setup, repair_photos, stow_transit
from voar.privacy.audit import mission_hops, privacy_scene, seen_samples, transit_positions
from voar.route.flight import FlightModel
from voar.route.plan import plan_route
from voar.site import Site
from voar.site.aoi import Aoi
from voar.site.crs import LocalFrame
from voar.site.samples import KIND_GROUND, KIND_ROOF, KIND_WALL, make_samples
from voar.site.terrain import TerrainGrid

X0, Y0 = 426_000.0, 4_423_000.0
DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"
GOPRO = get_camera("gopro-hero3-black-12mp")  # gimbal -90..0: it cannot simply look at the sky


def site_with(wall: float = 0.0, n: int = 161) -> Site:
    """Flat ground at 1400 m, AOI in the west half, optionally a north-south wall at x = 100 m."""
    heights = np.full((n, n), 1400.0)
    if wall:
        heights[:, 100:102] += wall
    terrain = TerrainGrid(heights_m=heights, x0_m=X0, y0_m=Y0 + n - 1, cell_m=1.0, epsg=32612)
    aoi_local = shapely.box(X0 + 20, Y0 + 20, X0 + 90, Y0 + n - 21)
    frame = LocalFrame(32612)
    lonlat = shapely.transform(aoi_local, lambda xy: np.column_stack(frame.to_lonlat(xy[:, 0], xy[:, 1])))
    return Site(
        name="privacy-test",
        aoi=Aoi(polygon=lonlat, name="t", source="test", note=""),
        frame=frame,
        aoi_local=aoi_local,
        terrain=terrain,
        samples=make_samples(terrain, aoi_local),
        dem_source="test",
    )


def lonlat_ring(site, x0, y0, x1, y1):
    xs, ys = [x0, x1, x1, x0], [y0, y0, y1, y1]
    lon, lat = site.frame.to_lonlat(np.array(xs) + X0, np.array(ys) + Y0)
    return [[float(a), float(b)] for a, b in zip(lon, lat)]


def job_for(site, zones, mode="audit", extra=""):
    blocks = "".join(f'[[privacy.zones]]\nkind = "{kind}"\nname = "{name}"\npolygon = {json.dumps(ring)}\n' for kind, name, ring in zones)
    return job_from_text(f'[site]\ndemo = "tintic-mill"\n[privacy]\nmode = "{mode}"\n{extra}\n{blocks}')


def east_zone(site):
    return [("private", "east", lonlat_ring(site, 110, 40, 140, 120))]


def looking_east(site, n=6, x=85.0, agl=20.0):
    ys = np.linspace(50, 110, n)
    return np.column_stack([np.full(n, X0 + x), Y0 + ys, np.full(n, 1400.0 + agl), np.full(n, 90.0), np.full(n, -30.0)])


def fly(site, job, poses, camera=GOPRO):
    route = plan_route(site, poses, job.spec.route, job.spec.network, get_camera(job.spec.camera.model))
    return build_mission(site, camera, poses, route, job.spec.route, MissionSpec(), "r", "t")


# --- zones and their samples ------------------------------------------------------------------


def test_every_cell_of_the_zone_is_a_privacy_sample():
    site = site_with(wall=12.0)
    privacy = privacy_setup(job_for(site, east_zone(site)), site, GOPRO)
    s = privacy.samples
    assert s.n == 31 * 81  # every node whose 1 m cell meets the 30 m x 80 m zone
    assert s.area_m2.sum() == pytest.approx(privacy.zones[0].local.area, rel=1e-9)
    np.testing.assert_allclose(s.xyz[:, 2], site.terrain.height_at(s.xyz[:, 0], s.xyz[:, 1]))
    assert np.allclose(np.linalg.norm(s.normal, axis=1), 1.0)
    assert s.n_sectors == (30 // 5 + 1) * (80 // 5 + 1)  # boundary nodes sit on the next square's edge
    assert shapely.union_all(s.squares()).buffer(1e-6).covers(privacy.zones[0].local)
    # A zone over the wall holds its roof and both faces.
    walled = privacy_setup(job_for(site, [("private", "w", lonlat_ring(site, 95, 40, 110, 60))]), site, GOPRO).samples
    assert {KIND_GROUND, KIND_ROOF, KIND_WALL} <= set(walled.kind.tolist())
    walls = int((walled.kind == KIND_WALL).sum())
    assert walls >= 2 * 19 * 12 and walls % (2 * 12) == 0  # both faces along the zone, a sample per metre up 12 m


def test_zone_files_give_the_same_samples_as_inline_polygons(tmp_path):
    site = site_with()
    ring = east_zone(site)[0][2]
    (tmp_path / "zone.geojson").write_text(json.dumps({"type": "Polygon", "coordinates": [ring + [ring[0]]]}))
    job = job_from_text('[site]\ndemo = "tintic-mill"\n[[privacy.zones]]\nfile = "zone.geojson"\n', path=tmp_path / "job.toml")
    from_file = privacy_setup(job, site, GOPRO).samples
    inline = privacy_setup(job_for(site, east_zone(site)), site, GOPRO).samples
    np.testing.assert_allclose(from_file.xyz, inline.xyz, atol=1e-6)


def test_roi_reward_map_and_private_samples_weights():
    site = site_with()
    roi = ("roi", "tank", lonlat_ring(site, 40, 60, 50, 70))
    private = ("private", "p", lonlat_ring(site, 20, 20, 40, 40))
    weights = privacy_setup(job_for(site, [roi, private], extra="roi_sigma_m = 10.0"), site, GOPRO).weights
    xy = site.samples.xyz[:, :2] - [X0, Y0]
    inside_roi = (xy[:, 0] > 41) & (xy[:, 0] < 49) & (xy[:, 1] > 61) & (xy[:, 1] < 69)
    assert np.allclose(weights[inside_roi], 2.0)  # 1 + weight * exp(0)
    far = (xy[:, 0] > 80) & (xy[:, 1] > 120)
    assert np.allclose(weights[far], 1.0, atol=1e-6)
    in_private = (xy[:, 0] < 39) & (xy[:, 1] < 39)
    assert np.all(weights[in_private] == 0.0)


def test_a_zone_over_the_whole_aoi_is_refused():
    site = site_with()
    with pytest.raises(PrivacyError, match="cover 100% of the AOI") as info:
        privacy_setup(job_for(site, [("private", "all", lonlat_ring(site, 10, 10, 100, 150))]), site, GOPRO)
    assert isinstance(info.value, VoarError) and str(info.value).count(". ") == 0


def test_a_zone_beyond_the_terrain_is_refused():
    site = site_with()
    with pytest.raises(PrivacyError, match="raise site.margin_m"):
        privacy_setup(job_for(site, [("private", "far", lonlat_ring(site, 150, 40, 200, 80))]), site, GOPRO)


# --- audit -------------------------------------------------------------------------------------


def test_a_zone_behind_a_wall_is_not_seen():
    open_site, walled = site_with(), site_with(wall=15.0)
    for site, expect_seen in ((open_site, True), (walled, False)):
        job = job_for(site, east_zone(site))
        privacy = privacy_setup(job, site, GOPRO)
        poses = looking_east(site)
        audit = audit_mission(site, GOPRO, job.spec, fly(site, job, poses), poses, privacy.samples, privacy.zones)
        assert (audit.n_seen > 0) == expect_seen
        assert (len(audit.summary()["per_photo"]) > 0) == expect_seen


def test_audit_matches_the_optimisers_scene():
    """The same poses through the optimiser's scene (privacy samples appended, privacy's rules)
    see the same private points, and penalty mode subtracts exactly their share of sectors."""
    site = site_with()
    job = job_for(site, east_zone(site), mode="penalty")
    privacy = privacy_setup(job, site, GOPRO)
    poses = looking_east(site)
    scene = scene_for(site, GOPRO, job.spec.camera, job.spec.fitness, weights=privacy.weights, **privacy.scene_args)
    ev = evaluate(site, GOPRO, poses, job.spec.fitness, job.spec.camera, scene=scene)
    audit = audit_mission(site, GOPRO, job.spec, fly(site, job, poses), poses, privacy.samples, privacy.zones)
    seen = np.unique(np.concatenate(list(audit.by_photo.values())))
    assert ev.metrics["private_points_seen"] == seen.size > 0
    plain = evaluate(site, GOPRO, poses, job.spec.fitness, job.spec.camera)
    expected = job.spec.privacy.penalty * privacy.samples.area_m2[seen].sum() / job.spec.privacy.sector_m**2
    assert plain.metrics["score"] - ev.metrics["score"] == pytest.approx(expected, rel=1e-6)
    # The compiled kernel and the NumPy reference agree on the appended samples.
    for pose in poses:
        fast = np.sort(camera_views(scene, pose).index)
        slow = np.sort(reference.camera_views(scene, pose)[0])
        np.testing.assert_array_equal(fast, slow)


def test_grazing_views_and_views_beyond_the_survey_range_count():
    """The survey ignores a view past camera.far_m or steeper than 70 degrees; privacy does not,
    out to where the GSD reaches privacy.max_gsd_m."""
    site = site_with()
    job = job_for(site, east_zone(site))
    privacy = privacy_setup(job, site, GOPRO)
    s = privacy.samples
    far = GOPRO.distance_for_gsd_m(job.spec.privacy.max_gsd_m)
    assert far > 1.9 * job.spec.camera.far_m
    scene = privacy_scene(site, GOPRO, job.spec, s)
    survey = scene_for(site, GOPRO, job.spec.camera, job.spec.fitness)  # the survey's rules, on the same ground
    # A camera 10 m up, 10 m west of the zone, looking east: its far ground is seen at over 70 degrees of incidence.
    pose = np.array([X0 + 100.0, Y0 + 80.0, 1410.0, 90.0, -10.0])
    seen = seen_samples(scene, pose)
    d = np.linalg.norm(s.xyz[seen] - pose[:3], axis=1)
    incidence = np.degrees(np.arccos((pose[2] - s.xyz[seen, 2]) / d))  # flat ground: the normal is up
    assert (incidence > 70).any() and (d > job.spec.camera.far_m).any() and d.max() <= far + 1e-9
    assert survey.far_m < d.max()
    # The same view, checked point by point by the NumPy reference.
    np.testing.assert_array_equal(seen, np.sort(scene.order[reference.camera_views(scene, pose)[0]]))


def test_transit_is_checked_at_least_once_per_second():
    model = FlightModel(speed_mps=4.0, climb_mps=2.0, descent_mps=1.0)
    points = np.array([[0.0, 0, 10], [40.0, 0, 10], [40.0, 0, 20]])
    positions = transit_positions(points, model, 1.0)
    gaps = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    assert positions[0].tolist() == points[0].tolist() and positions[-1].tolist() == points[-1].tolist()
    # At least one position per second of flight, so none further apart than a second at full speed.
    level, climb = (float(model.straight_s(a[None], b[None])[0]) for a, b in zip(points[:-1], points[1:]))
    assert level > 10.0 and climb > 5.0  # both legs speed up and slow down
    assert len(positions) == 1 + np.ceil(level) + np.ceil(climb)
    assert gaps[: int(np.ceil(level))].max() <= 4.0 + 1e-9 and gaps[int(np.ceil(level)) :].max() <= 2.0 + 1e-9


def test_transit_views_are_violations_too():
    """Photos that look away from the zone, but the camera holds their pose while flying past it."""
    site = site_with()
    job = job_for(site, [("private", "strip", lonlat_ring(site, 50, 75, 90, 85))])
    privacy = privacy_setup(job, site, GOPRO)
    n = 6
    poses = np.column_stack(
        [
            np.full(n, X0 + 70),
            Y0 + np.r_[np.linspace(30, 55, 3), np.linspace(105, 130, 3)],
            np.full(n, 1420.0),
            np.zeros(n),
            np.full(n, -90.0),
        ]
    )
    mission = fly(site, job, poses)
    audit = audit_mission(site, GOPRO, job.spec, mission, poses, privacy.samples, privacy.zones)
    assert not audit.summary()["per_photo"]  # no photo sees the strip ...
    assert audit.summary()["seen_in_transit"] > 0  # ... but crossing it with a nadir camera does
    assert audit.summary()["legs_over_zones"] >= 1 and audit.summary()["photos_over_zones"] == 0
    stowed = stow_transit(site, GOPRO, job.spec, mission, privacy.samples)
    after = audit_mission(site, GOPRO, job.spec, stowed, poses, privacy.samples, privacy.zones)
    assert after.n_seen == 0
    photos = [i for s in stowed.sorties for i in s.photos]
    assert all(i.transit_pitch_deg == GOPRO.gimbal_pitch_max_deg for i in photos)
    assert sum(len(h.points) > 0 for h in mission_hops(site, stowed)) == len(photos) + len(stowed.sorties)


def test_stowed_transit_is_in_the_mavlink_file(tmp_path):
    from pymavlink import mavutil, mavwp

    from voar.mission.mavlink import write_waypoints

    site = site_with()
    job = job_for(site, [("private", "strip", lonlat_ring(site, 50, 75, 90, 85))], mode="forbid")
    privacy = privacy_setup(job, site, GOPRO)
    poses = looking_east(site)
    poses[:, 3:] = [0.0, -90.0]
    stowed = stow_transit(site, GOPRO, job.spec, fly(site, job, poses), privacy.samples)
    path = write_waypoints(stowed, MissionSpec(), tmp_path)[0]
    loader = mavwp.MAVWPLoader()
    loader.load(str(path))
    items = [loader.wp(i) for i in range(loader.count())]
    commands = [w.command for w in items]
    gimbal = mavutil.mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW
    assert commands[1] == gimbal and items[1].param1 == GOPRO.gimbal_pitch_max_deg  # stowed before take-off
    shots = [i for i, c in enumerate(commands) if c == mavutil.mavlink.MAV_CMD_IMAGE_START_CAPTURE]
    for i in shots:
        after = commands[i + 1 :]
        j = after.index(gimbal)  # the next gimbal command after a shot stows the camera
        assert items[i + 1 + j].param1 == GOPRO.gimbal_pitch_max_deg
        assert mavutil.mavlink.MAV_CMD_NAV_WAYPOINT not in after[:j]


def test_repair_moves_photos_off_the_zone():
    site = site_with()
    job = job_for(site, east_zone(site), mode="forbid")
    privacy = privacy_setup(job, site, GOPRO)
    poses = looking_east(site)
    repaired, notes = repair_photos(site, GOPRO, job.spec, poses, privacy)
    assert notes and len(notes) <= len(poses)
    audit = audit_mission(site, GOPRO, job.spec, fly(site, job, repaired), repaired, privacy.samples, privacy.zones)
    assert not audit.summary()["per_photo"]
    assert shapely.contains_xy(site.aoi_local.buffer(1.0), repaired[:, 0], repaired[:, 1]).all()


def test_repair_moves_a_photo_standing_over_a_zone_inside_the_aoi():
    site = site_with()
    job = job_for(site, [("private", "yard", lonlat_ring(site, 45, 70, 65, 90))], mode="forbid")
    privacy = privacy_setup(job, site, GOPRO)
    # Looking up the AOI, away from the yard, but standing over it.
    poses = np.array([[X0 + 55.0, Y0 + 80.0, 1415.0, 0.0, 0.0]])
    repaired, notes = repair_photos(site, GOPRO, job.spec, poses, privacy)
    assert notes == ["photo 0 moved off a private zone (over a private zone)"]
    assert not privacy.private_local().intersects(shapely.Point(repaired[0, :2]))


def test_forbid_routes_fly_around_the_zone_or_over_it_as_high_as_asked():
    site = site_with()
    job = job_for(site, [("private", "yard", lonlat_ring(site, 30, 60, 80, 100))], mode="forbid")
    privacy = privacy_setup(job, site, GOPRO)
    zone = privacy.private_local()
    poses = np.array([[X0 + 55.0, Y0 + 40.0, 1420.0, 0.0, -90.0], [X0 + 55.0, Y0 + 120.0, 1420.0, 180.0, -90.0]])
    straight = plan_route(site, poses, job.spec.route, job.spec.network, get_camera(job.spec.camera.model))
    around = plan_route(site, poses, job.spec.route, job.spec.network, get_camera(job.spec.camera.model), avoid=zone)
    over_line = lambda path: shapely.intersection(shapely.LineString(path[:, :2]), zone).length  # noqa: E731
    assert over_line(straight.sorties[0].path) > 30.0
    inside = shapely.intersection(shapely.LineString(around.sorties[0].path[:, :2]), zone)
    assert inside.length - shapely.intersection(inside, zone.boundary).length < 1e-6
    assert around.time_s > straight.time_s and any("go around private zones" in n for n in around.notes)
    # Allowed over it, the legs cross 60 m above the ground.
    high = plan_route(site, poses, job.spec.route, job.spec.network, get_camera(job.spec.camera.model), over=zone, over_agl_m=60.0)
    path = high.sorties[0].path
    for a, b in zip(path[:-1], path[1:]):
        if over_line(np.array([a, b])) > 0:
            assert min(a[2], b[2]) >= 1400.0 + 60.0 - 1e-9


# --- end to end --------------------------------------------------------------------------------

FAST = ["--set", "site.cell_m=3", "--set", "optimizer.generations=15", "--set", "network.photos=24", "--quiet"]


@pytest.fixture(scope="module")
def demo_zone(tmp_path_factory):
    """A private strip beside the demo AOI's east edge, as a KML file."""
    from voar.config import load_job
    from voar.inputs import site_for

    site = site_for(load_job(DEMO, ["site.cell_m=3"]))
    xmin, ymin, xmax, ymax = site.aoi_local.bounds
    tx1 = site.terrain.bounds_m[2]
    xs, ys = [xmax + 5, tx1 - 3, tx1 - 3, xmax + 5, xmax + 5], [ymin + 20, ymin + 20, ymax - 20, ymax - 20, ymin + 20]
    lon, lat = site.frame.to_lonlat(np.array(xs), np.array(ys))
    coords = " ".join(f"{a:.8f},{b:.8f}" for a, b in zip(lon, lat))
    folder = tmp_path_factory.mktemp("zone")
    (folder / "neighbour.kml").write_text(
        '<?xml version="1.0"?><kml xmlns="http://www.opengis.net/kml/2.2"><Document><Placemark><name>neighbour</name>'
        f"<Polygon><outerBoundaryIs><LinearRing><coordinates>{coords}</coordinates></LinearRing></outerBoundaryIs></Polygon>"
        "</Placemark></Document></kml>"
    )
    job = folder / "job.toml"
    job.write_text(DEMO.read_text() + '\n[[privacy.zones]]\nfile = "neighbour.kml"\n')
    return job


@pytest.mark.parametrize("mode", ["audit", "forbid"])
def test_plan_audits_and_forbid_sees_nothing(demo_zone, tmp_path, cli, mode):
    store = tmp_path / "runs"
    code, out, err = cli("plan", str(demo_zone), *FAST, "--json", "--set", f'store.path="{store}"', "--set", f'privacy.mode="{mode}"')
    assert code == 0, err
    summary = json.loads(out)
    privacy = summary["privacy"]
    assert privacy["mode"] == mode and privacy["sectors"] > 50 and privacy["samples"] > 2 * privacy["sectors"]  # 3 m cells in 5 m sectors
    run_dir = store / summary["run_id"]
    assert {p.name for p in (run_dir / "privacy").iterdir()} == {"audit.json", "violations.kml", "map.png"}
    code, out, err = cli("audit", summary["run_id"], "--store", str(store), "--json")
    again = json.loads(out)
    assert again["samples_seen"] == privacy["samples_seen"] and again["transit_checks"] == privacy["transit_checks"]
    assert code == (1 if privacy["samples_seen"] or privacy["photos_over_zones"] or privacy["legs_over_zones"] else 0)
    if mode == "forbid":
        assert privacy["samples_seen"] == privacy["photos_over_zones"] == privacy["legs_over_zones"] == 0
    plan = json.loads((run_dir / "missions" / "demo-mill-sortie01.plan").read_text())
    exclusions = [p for p in plan["geoFence"]["polygons"] if not p["inclusion"]]
    assert len(exclusions) == 1 and len(exclusions[0]["polygon"]) >= 4  # the neighbour's strip
    assert "Private zones" in (run_dir / "missions" / "demo-mill.kml").read_text()
    # The report carries the audit: its counts and its map.
    report = (run_dir / "report.html").read_text(encoding="utf-8")
    section = report[report.index('<section id="privacy">') : report.index('<section id="missions">')]
    assert f"<td>samples_seen</td><td>{privacy['samples_seen']}</td>" in section and "data:image/png;base64," in section
    from voar.store import RunStore

    table = RunStore(store).table("privacy", summary["run_id"])
    assert table.num_rows == privacy["samples"] and sum(table.column("seen").to_pylist()) == privacy["samples_seen"]


def test_a_zone_over_the_whole_aoi_exits_2_and_leaves_the_store_alone(tmp_path, cli):
    store = tmp_path / "runs"
    job = tmp_path / "job.toml"
    job.write_text(
        DEMO.read_text()
        + "\n[[privacy.zones]]\npolygon = [[-111.857, 39.9555], [-111.8525, 39.9555], [-111.8525, 39.9598], [-111.857, 39.9598]]\n"
    )
    code, out, err = cli("plan", str(job), *FAST, "--set", f'store.path="{store}"')
    assert code == 2 and "nothing is left to photograph" in err and "Traceback" not in err
    assert not store.exists() or not any(store.iterdir())


def test_a_home_inside_a_zone_to_keep_off_exits_2_before_any_work(demo_zone, tmp_path, cli):
    from voar.config import load_job
    from voar.inputs import site_for

    job = load_job(demo_zone, ["site.cell_m=3"])
    site = site_for(job)
    centre = site.terrain.bounds_m[2] - 10, site.aoi_local.centroid.y  # inside the neighbour's strip
    lon, lat = site.frame.to_lonlat(*centre)
    store = tmp_path / "runs"
    args = [
        "plan",
        str(demo_zone),
        *FAST,
        "--set",
        f'store.path="{store}"',
        "--set",
        'privacy.mode="forbid"',
        "--set",
        f"route.home=[{float(lat)}, {float(lon)}]",
    ]
    code, out, err = cli(*args)
    assert code == 2 and "lies in a private zone the flight must keep off" in err and "Traceback" not in err
    assert err.count(". ") == 0 and (not store.exists() or not any(store.iterdir()))


def test_an_overflight_height_without_overflight_exits_2(tmp_path, cli):
    store = tmp_path / "runs"
    code, out, err = cli("plan", str(DEMO), *FAST, "--set", f'store.path="{store}"', "--set", "privacy.overflight_agl_m=60")
    assert code == 2 and "needs privacy.allow_overflight = true" in err and "Traceback" not in err
    assert not store.exists()


def test_formats_without_transit_poses_refuse_a_stowed_mission(tmp_path):
    from voar.errors import MissionError
    from voar.mission.export import write_formats

    site = site_with()
    job = job_for(site, [("private", "strip", lonlat_ring(site, 50, 75, 90, 85))], mode="forbid")
    poses = looking_east(site)
    poses[:, 3:] = [0.0, -90.0]
    stowed = stow_transit(site, GOPRO, job.spec, fly(site, job, poses), privacy_setup(job, site, GOPRO).samples)
    for fmt in ("litchi", "awm"):
        with pytest.raises(MissionError, match="cannot turn the camera away between photos"):
            write_formats(stowed, MissionSpec(), tmp_path / fmt, formats=[fmt])
    written, skipped = write_formats(stowed, MissionSpec(), tmp_path / "all")
    assert {"litchi", "awm", "wpml"} <= set(skipped) and any(p.suffix == ".waypoints" for p in written)
