"""The job spec: a TOML file validated by pydantic at the boundary.

This is the only pydantic module.  Sections are frozen models with unknown keys refused; every
command that takes a job also takes ``--set section.key=value`` overrides, parsed as TOML values
and validated the same way.  Relative paths in ``[site]`` are relative to the job file.
"""

from __future__ import annotations

import difflib
import tomllib
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from voar.errors import ConfigError

if TYPE_CHECKING:
    from _typeshed import DataclassInstance


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SiteSpec(_Section):
    """Where the survey is: a built-in site, or an AOI file plus a DEM/DSM."""

    demo: str | None = None
    aoi: str | None = None
    dem: str | None = None
    aoi_name: str | None = None
    cell_m: float | None = Field(default=None, gt=0, le=1000)
    margin_m: float | None = Field(default=None, ge=0, le=5000)
    z_unit: Literal["auto", "m", "ft", "us-ft"] = "auto"
    resampling: Literal["auto", "bilinear", "cubic", "average", "max", "nearest"] = "auto"
    max_fill_m: float = Field(default=25.0, ge=0)
    #: Nodata holes wider than ``max_fill_m`` inside the AOI: refuse the raster ("fill"), or
    #: survey only what the raster knows ("exclude": the holes' samples are left out).
    nodata: Literal["fill", "exclude"] = "fill"
    wall_slope_deg: float = Field(default=50.0, gt=0, lt=90)

    @model_validator(mode="after")
    def _one_source(self) -> SiteSpec:
        if self.demo is not None and (self.aoi is not None or self.dem is not None):
            raise ValueError("give either site.demo or site.aoi with site.dem, not both")
        if self.demo is None and (self.aoi is None or self.dem is None):
            raise ValueError('give site.demo = "NAME" (see `voar sites`) or both site.aoi and site.dem')
        return self


class CustomCameraSpec(_Section):
    """A camera not in the catalog."""

    name: str = "custom"
    sensor_w_mm: float
    sensor_h_mm: float
    focal_mm: float
    image_w_px: int
    image_h_px: int
    gimbal_pitch_min_deg: float = -90.0
    gimbal_pitch_max_deg: float = 0.0


class CameraSpec(_Section):
    """Which camera, and the range at which its photos are useful."""

    model: str = "gopro-hero3-black-12mp"
    custom: CustomCameraSpec | None = None
    near_m: float = Field(default=2.0, ge=0)
    #: The farthest a view may be from a sample and still count, metres.  With
    #: ``network.gsd_cm`` it is the distance at which the camera's GSD reaches that value,
    #: or this one if given and nearer.
    far_m: float = Field(default=45.0, gt=0)

    @model_validator(mode="after")
    def _near_below_far(self) -> CameraSpec:
        if self.near_m >= self.far_m:
            raise ValueError(f"camera.near_m ({self.near_m:g}) must be below camera.far_m ({self.far_m:g})")
        return self


class NetworkSpec(_Section):
    """The camera network to optimise: photo count and where photos may be taken."""

    photos: int = Field(default=80, ge=1, le=100_000)
    #: The coarsest ground sample distance a view may have to count, cm/px (on a plane
    #: facing the camera, as ground stations state it for nadir photos): the far limit
    #: follows from it and the camera (``camera.far_m`` then caps it only if given), and the
    #: grid it is compared with flies at the height giving it.  Unset: ``camera.far_m``.
    gsd_cm: float | None = Field(default=None, gt=0, le=1000)
    min_agl_m: float = Field(default=10.0, ge=0)
    max_agl_m: float = Field(default=45.0, gt=0)
    ceiling_agl_m: float = Field(default=120.0, gt=0)
    pitch: Literal["nadir", "free"] = "nadir"
    pitch_min_deg: float = Field(default=-90.0, ge=-120, le=45)
    pitch_max_deg: float = Field(default=-30.0, ge=-120, le=45)
    #: "site": nadir and near-nadir photos (pitch <= -80 deg) face the site heading (the AOI's
    #: longest edge, as the grid's lines), so their images share one orientation and the
    #: aircraft does not turn between them; "free" leaves their yaw to the optimiser; "auto"
    #: (default) is "site" for the reconstruction objective, which scores image rotation, and
    #: "free" for the objectives that count views and are blind to it.
    heading: Literal["auto", "site", "free"] = "auto"
    #: Fewest photos for this functional coverage (``voar.optimize.fewest``), ``photos`` the
    #: cap; unset, the network has exactly ``photos``.
    target_fc: float | None = Field(default=None, gt=0, le=1)
    #: Generations of each re-optimisation after a photo is taken out (default a tenth of
    #: ``optimizer.generations``, at least 50).
    target_step_generations: int | None = Field(default=None, ge=1)

    @model_validator(mode="after")
    def _ranges(self) -> NetworkSpec:
        if self.min_agl_m >= self.max_agl_m:
            raise ValueError(f"network.min_agl_m ({self.min_agl_m:g}) must be below network.max_agl_m ({self.max_agl_m:g})")
        if self.max_agl_m > self.ceiling_agl_m:
            raise ValueError(f"network.max_agl_m ({self.max_agl_m:g}) is above the ceiling network.ceiling_agl_m ({self.ceiling_agl_m:g})")
        if self.pitch_min_deg > self.pitch_max_deg:
            raise ValueError("network.pitch_min_deg must not exceed network.pitch_max_deg")
        return self


class FitnessSpec(_Section):
    """How a camera network is scored (thesis eq. 3.2)."""

    objective: Literal["thesis", "coverage", "reconstruction"] = "reconstruction"
    sectors: int = Field(default=5, ge=1, le=72)
    min_views: int = Field(default=3, ge=1, le=1000)
    views_cap: int = Field(default=0, ge=0)
    max_incidence_deg: float = Field(default=70.0, gt=0, le=90)
    #: Under the count-based objectives a sample's views closer than this (as seen from the
    #: sample) count as one: a second photo from the same spot adds no parallax.  0 turns it off.
    min_parallax_deg: float = Field(default=5.0, ge=0, lt=90)
    occlusion: Literal["los", "none"] = "los"
    march_step: float = Field(default=1.0, gt=0, le=1)
    #: What a minute of flight costs in the search, as a share of the survey's weight (the
    #: score of every surface sample seen once): 0 (the default) leaves flight time out.  The
    #: search scores each network's flight with a fast estimate (``voar.kernels.flight``).
    flight_weight: float = Field(default=0.0, ge=0, le=100)


class GridSpec(_Section):
    """The standard lawn-mower survey every optimised network is compared with."""

    photos: int | None = Field(default=None, ge=1)
    altitude_agl_m: float | None = Field(default=None, gt=0)
    gsd_m: float | None = Field(default=None, gt=0)
    front_overlap: float = Field(default=0.8, ge=0, lt=1)
    side_overlap: float = Field(default=0.7, ge=0, lt=1)
    angle_deg: float | None = None
    crosshatch: bool = False
    pitch_deg: float = Field(default=-90.0, ge=-90, le=0)
    height_ref: Literal["terrain", "takeoff"] = "terrain"

    @model_validator(mode="after")
    def _one_height(self) -> GridSpec:
        given = [k for k in ("photos", "altitude_agl_m", "gsd_m") if getattr(self, k) is not None]
        if len(given) > 1:
            raise ValueError(f"give at most one of grid.photos, grid.altitude_agl_m and grid.gsd_m (got {', '.join(given)})")
        return self


class OptimizerSpec(_Section):
    """The island-model genetic algorithm (thesis table 3.1 defaults)."""

    seed: int = Field(default=1, ge=0)
    #: One island of 40 by default: on the demo, at equal evaluations, it beat two islands of
    #: 20, with or without different rates (benchmarks/optimize.py); more islands are for Ray
    #: clusters, one per worker.  The thesis' table 3.1 has 20.
    population: int = Field(default=40, ge=2)
    generations: int = Field(default=4000, ge=1)
    #: The mutation's steps narrow to nothing over this many generations (Michalewicz's
    #: schedule, its G); past them crossover and the local search refine the network until
    #: the stall rule or the cap ends the run.  0: over ``generations``, the thesis' schedule.
    #: Narrowing over 1,000 rather than 4,000 reaches in 1,000 generations more than the
    #: thesis' schedule does in 2,000 (docs/benchmarks.md, "When the search stops").
    schedule_generations: int = Field(default=1000, ge=0)
    tournament: int = Field(default=4, ge=1)
    p_crossover: float = Field(default=0.9, ge=0, le=1)
    p_mutation: float = Field(default=0.3, ge=0, le=1)
    mutation_b: float = Field(default=0.2, gt=0)
    mutation_cameras: int = Field(default=1, ge=1)
    crossover: Literal["exchange", "blend"] = "exchange"
    #: The exchange crossover passes the father's cameras within a disc of this radius (m)
    #: about a random point; 0: those beyond a random line across the whole site (the
    #: thesis').  Unset: the camera's far limit, so a child differs from its mother in the
    #: cameras of one neighbourhood and costs what they see (on the demo 0.2 % less score in
    #: 78 % of the search's time, on synthetic-blocks the same score in 56 %: docs/benchmarks.md).
    exchange_radius_m: float | None = Field(default=None, ge=0)
    #: "greedy" skips the islands: the lazy greedy network alone, a quick preview.
    method: Literal["ga", "greedy"] = "ga"
    #: "greedy": islands start from the lazy greedy network and perturbations of it (the
    #: memetic search); "random" is the thesis' start, "grid" the standard grid's network.
    init: Literal["random", "grid", "greedy"] = "greedy"
    #: Share of generations in which the best network tries a local-search move: one camera
    #: replaced by the best of ``local_search_proposals`` nearby poses, kept if the score rises.
    local_search: float = Field(default=0.2, ge=0, le=1)
    local_search_proposals: int = Field(default=8, ge=1)
    #: "rates": islands evolve with different mutation rates and steps (``GASettings.for_island``);
    #: "none": every island with the settings above.
    island_variety: Literal["none", "rates"] = "none"
    islands: int = Field(default=1, ge=1, le=1024)
    topology: Literal["ring", "full"] = "ring"
    migration_interval: int = Field(default=50, ge=1)
    migrants: int = Field(default=1, ge=0)
    backend: Literal["inprocess", "threads", "ray"] = "threads"
    #: Cores the run uses on this machine: the threads backend's threads (and the greedy's),
    #: the CPUs of a Ray instance the run starts here (not of a cluster it joins).  Unset:
    #: every core.  The network does not depend on it; on Ray an island is one actor, so
    #: more workers than islands sit idle in the search.
    workers: int | None = Field(default=None, ge=1, le=1024)
    #: The run stops when the best score has gained no more than ``stall_tolerance`` of itself
    #: over the last ``stall_generations`` generations (checked every ``migration_interval``,
    #: so the stop is the same on every backend); 0 turns it off, ``generations`` is the cap.
    #: The defaults' cost in score is measured in the README ("When the search stops").
    stall_generations: int = Field(default=300, ge=0)
    stall_tolerance: float = Field(default=0.003, ge=0, lt=1)
    #: Stop at the first epoch boundary after this many seconds (0: no budget).  Unlike the
    #: stall rule it depends on the machine, so the network may differ between runs.
    time_budget_s: float = Field(default=0.0, ge=0)

    @model_validator(mode="after")
    def _migrants_fit(self) -> OptimizerSpec:
        if self.migrants >= self.population:
            raise ValueError(f"optimizer.migrants ({self.migrants}) must be below optimizer.population ({self.population})")
        return self


class TilesSpec(_Section):
    """Spatial decomposition of large sites (``voar.optimize.tiles``): the AOI split into square
    tiles, each planned as its own task, then a seam pass along the tile borders."""

    #: "auto": tile a site whose AOI is wider or taller than one tile; "off": never.
    mode: Literal["auto", "off"] = "auto"
    #: Side of a tile in metres; unset, ``voar.optimize.tiles.TILE_REACHES`` times the far limit.
    side_m: float | None = Field(default=None, gt=0)
    #: Tasks run at once (threads on this machine; Ray tasks need their CPUs): 0, one per core.
    workers: int = Field(default=0, ge=0, le=1024)
    #: Generations of each seam's re-optimisation; unset, those of ``optimizer.generations``.
    seam_generations: int | None = Field(default=None, ge=0)
    #: Ray retries of a tile whose worker dies (its node lost, or killed for memory).
    max_retries: int = Field(default=3, ge=0, le=100)


class RouteSpec(_Section):
    """Flight route, timing model and sorties.

    The aircraft's values (speeds, rates, battery, photo interval, exposure, hold) default
    from the camera's aircraft profile (``voar.aircraft``); a value set here overrides it.
    Without a profile they are VOAR's conservative defaults: 4 m/s, a stop at every photo.
    """

    #: Mission speed between and through photos, m/s.
    speed_mps: float = Field(default=4.0, gt=0, le=40)
    climb_mps: float = Field(default=2.5, gt=0, le=20)
    descent_mps: float = Field(default=1.5, gt=0, le=20)
    yaw_rate_dps: float = Field(default=60.0, gt=0)
    #: Gimbal pitch rate, degrees per second.
    gimbal_rate_dps: float = Field(default=30.0, gt=0)
    #: Horizontal acceleration and jerk of the waypoint controller (ArduPilot's WPNAV_ACCEL
    #: and WPNAV_JERK), m/s/s and m/s/s/s.
    accel_mps2: float = Field(default=2.5, gt=0, le=20)
    jerk_mps3: float = Field(default=1.0, gt=0, le=50)
    #: Vertical acceleration and jerk (ArduPilot's WPNAV_ACCEL_Z and PSC_JERK_Z): every leg's
    #: climb or descent starts and ends level.
    accel_z_mps2: float = Field(default=1.0, gt=0, le=20)
    jerk_z_mps3: float = Field(default=5.0, gt=0, le=50)
    #: Speed of the last metres down to the ground at home (ArduPilot's LAND_SPEED), m/s.
    land_speed_mps: float = Field(default=0.5, gt=0, le=10)
    #: Gimbal settle after a turn, before a photo, seconds.
    settle_s: float = Field(default=1.0, ge=0)
    #: Time held still at a stopped photo while the exposure completes, seconds.
    hold_s: float = Field(default=4.0, ge=0)
    #: Take a photo without stopping when the gimbal and heading can turn to it on the way
    #: from the previous one.
    photos_on_the_move: bool = False
    #: Shortest time between two photos, seconds.
    photo_interval_s: float = Field(default=2.0, gt=0)
    #: Shutter time, seconds, and the motion blur a photo on the move may have, in pixels of
    #: its GSD: the speed through it is at most blur_px * GSD / exposure_s.
    exposure_s: float = Field(default=0.002, gt=0, le=1)
    blur_px: float = Field(default=0.5, gt=0, le=10)
    #: The fastest the autopilot passes a photo's waypoint without stopping, m/s.  ArduPilot
    #: blends one leg into the next within WPNAV_RADIUS at its cornering acceleration, so it
    #: passes waypoints at about sqrt(WPNAV_ACCEL_C x WPNAV_RADIUS), 3.2 m/s at its defaults;
    #: DJI's pass-through waypoints keep the speed (unset: no limit but cruise and blur).
    pass_speed_max_mps: float | None = Field(default=None, gt=0, le=40)
    #: The aircraft profile the unset values came from ("" when the camera has none).
    aircraft: str = ""
    home: list[float] | None = None
    solver: Literal["ortools", "fast-tsp", "auto", "thesis-ga", "exact"] = "ortools"
    #: Flight time per battery before the reserve, minutes.
    battery_min: float = Field(default=20.0, gt=0)
    reserve_pct: float = Field(default=20.0, ge=0, lt=100)
    max_waypoints: int = Field(default=0, ge=0)
    #: The whole flight in one sortie of at most this many minutes (None: as many batteries as
    #: the photos need).  The search keeps every network's estimated flight within it.
    max_flight_min: float | None = Field(default=None, gt=0)
    min_clearance_m: float = Field(default=5.0, ge=0)
    #: A leg over terrain the DSM does not know (beyond the raster, a nodata hole left out):
    #: fly it ``unknown_clearance_m`` above the highest known ground around it ("climb"), or
    #: refuse the route ("refuse").
    unknown_terrain: Literal["climb", "refuse"] = "climb"
    unknown_clearance_m: float = Field(default=20.0, ge=0)
    #: Heading the aircraft has on the ground at take-off (degrees from north); unset = not
    #: known, so the first photo of each sortie waits for the longest turn (180 degrees).
    takeoff_heading_deg: float | None = Field(default=None, ge=0, lt=360)
    #: Plans of more photos than this are routed over a sparse candidate graph (each photo's
    #: ``candidate_legs`` nearest legs, and home's to every photo) instead of all pairs: only
    #: those legs are checked against the terrain, so large surveys route in seconds.
    dense_max_photos: int = Field(default=200, ge=0)
    #: Legs each photo keeps to its nearest photos (horizontal distance) in the sparse graph.
    candidate_legs: int = Field(default=12, ge=2, le=200)

    @model_validator(mode="after")
    def _home_is_lat_lon(self) -> RouteSpec:
        if self.home is not None:
            if len(self.home) != 2 or not (-90 <= self.home[0] <= 90 and -180 <= self.home[1] <= 180):
                raise ValueError(f"route.home must be [lat, lon] in WGS84 degrees (got {self.home})")
        return self

    @model_validator(mode="after")
    def _one_battery(self) -> RouteSpec:
        if "battery_min" not in self.model_fields_set and not self.aircraft:
            return self  # the job checks it again once the aircraft has set the battery
        usable = self.battery_min * (1.0 - self.reserve_pct / 100.0)
        if self.max_flight_min is not None and self.max_flight_min > usable + 1e-9:
            raise ValueError(
                f"route.max_flight_min = {self.max_flight_min:g} min is more than one battery gives ({usable:g} usable min of "
                "route.battery_min after route.reserve_pct): lower it, or raise route.battery_min"
            )
        return self


MISSION_FORMATS = ("waypoints", "plan", "wpml", "litchi", "awm", "kml", "geojson")


class MissionSpec(_Section):
    """Mission files written for every sortie, and how the autopilot is told to fly them."""

    #: Formats to write; unset = every format that can express this mission (the others are
    #: skipped with a note, e.g. DJI WPML for an aircraft that is not WPML-capable).  A format
    #: asked for by name that cannot express the mission is an error.
    formats: list[Literal["waypoints", "plan", "wpml", "litchi", "awm", "kml", "geojson"]] | None = Field(default=None, min_length=1)
    autopilot: Literal["ardupilot", "px4"] = "ardupilot"
    #: Altitude reference of MAVLink and DJI files: above home (take-off), above mean sea level
    #: (the DEM's vertical datum), or above the terrain (ArduPilot's terrain frame).
    frame: Literal["relative", "amsl", "terrain"] = "relative"
    #: How MAVLink files point the gimbal and fire the shutter.
    gimbal_command: Literal["gimbal-manager", "mount-control"] = "gimbal-manager"
    camera_command: Literal["image-start-capture", "digicam-control"] = "image-start-capture"
    #: Waypoints per DJI Ground Station (.awm) file (the thesis' ground station took 15).
    batch_size: int = Field(default=15, ge=2, le=99)
    #: Margin of the inclusion geofence around the AOI, metres.
    fence_margin_m: float = Field(default=30.0, ge=0)


class ZoneSpec(_Section):
    """One private zone or region of interest: a KML/GeoJSON file or an inline polygon."""

    kind: Literal["private", "roi"] = "private"
    #: KML, KMZ or GeoJSON; every polygon in it is taken (relative to the job file).
    file: str | None = None
    #: Inline polygon as [[lon, lat], ...] (WGS84), closed or not.
    polygon: list[list[float]] | None = None
    name: str = ""
    #: Private: penalty per seen sector (times privacy.penalty); ROI: peak of the reward map.
    weight: float = Field(default=1.0, gt=0)

    @model_validator(mode="after")
    def _one_source(self) -> ZoneSpec:
        if (self.file is None) == (self.polygon is None):
            raise ValueError('give each [[privacy.zones]] either file = "..." or polygon = [[lon, lat], ...], not both or neither')
        if self.polygon is not None and (len(self.polygon) < 3 or any(len(p) != 2 for p in self.polygon)):
            raise ValueError("a zone polygon needs at least 3 [lon, lat] points")
        return self


class PrivacySpec(_Section):
    """Private zones, regions of interest, and how the optimiser treats them (thesis ch. 6)."""

    zones: list[ZoneSpec] = Field(default_factory=list)
    #: "audit": only report violations; "penalty": subtract weight x seen sectors from the
    #: fitness; "forbid": no photo and no transit may see a private sector.
    mode: Literal["audit", "penalty", "forbid"] = "audit"
    #: Side of the squares private zones are reported in, metres (thesis: 5 m).  Every surface
    #: point of a zone at the DSM's resolution is checked; sectors only group them.
    sector_m: float = Field(default=5.0, gt=0, le=100)
    #: Penalty mode: fitness subtracted for a seen sector's worth of private surface
    #: (sector_m squared), in units of an average surface sample's score.
    penalty: float = Field(default=10.0, gt=0)
    #: A view of a private point is an intrusion when its ground sample distance there is
    #: this fine or finer, m/px (0.05 m resolves a person); the privacy far limit is where the
    #: camera's GSD reaches it, whatever camera.far_m says.
    max_gsd_m: float = Field(default=0.05, gt=0, le=10)
    #: A private point is seen when its surface faces the camera within this angle: 90 (the
    #: default) counts every grazing view, however poor for photogrammetry.
    max_incidence_deg: float = Field(default=90.0, gt=0, le=90)
    #: Forbid mode: whether photos may be taken and legs flown over a private zone.  When not
    #: (the default) photos stand off the zones and the route flies around them.
    allow_overflight: bool = False
    #: With allow_overflight: the least height above the ground over a private zone, metres
    #: (None: the route's own heights).
    overflight_agl_m: float | None = Field(default=None, gt=0, le=500)
    #: Standard deviation of the ROI reward map's Gaussian (thesis ch. 6), metres.
    roi_sigma_m: float = Field(default=20.0, gt=0)
    #: Longest flight time between two transit checks of the audit, seconds.
    transit_step_s: float = Field(default=1.0, gt=0, le=10)

    @model_validator(mode="after")
    def _overflight_height_needs_overflight(self) -> PrivacySpec:
        if self.overflight_agl_m is not None and not self.allow_overflight:
            raise ValueError(
                "privacy.overflight_agl_m sets how high legs cross a private zone, so it needs privacy.allow_overflight = true"
            )
        return self


class StoreSpec(_Section):
    """Where runs are kept."""

    path: str = "runs"


class JobSpec(_Section):
    """A whole job: every section, with defaults for all but ``[site]``."""

    name: str = "job"
    description: str = ""
    site: SiteSpec
    camera: CameraSpec = CameraSpec()
    network: NetworkSpec = NetworkSpec()
    fitness: FitnessSpec = FitnessSpec()
    grid: GridSpec = GridSpec()
    optimizer: OptimizerSpec = OptimizerSpec()
    tiles: TilesSpec = TilesSpec()
    route: RouteSpec = RouteSpec()
    mission: MissionSpec = MissionSpec()
    privacy: PrivacySpec = PrivacySpec()
    store: StoreSpec = StoreSpec()

    @model_validator(mode="after")
    def _far_from_gsd(self) -> JobSpec:
        # Validators run in order: the crossover's reach below follows the far limit set here.
        if self.network.gsd_cm is None:
            return self
        from voar.camera import custom_camera, get_camera
        from voar.errors import CameraError

        cam = self.camera
        try:
            optics = custom_camera(**cam.custom.model_dump()) if cam.custom is not None else get_camera(cam.model)
        except CameraError as exc:
            raise ValueError(str(exc).rstrip(".")) from exc  # the message gains its full stop where it is reported
        far = float(optics.distance_for_gsd_m(self.network.gsd_cm / 100.0))
        if "far_m" in cam.model_fields_set:
            far = min(far, cam.far_m)
        if far <= cam.near_m:
            raise ValueError(
                f"network.gsd_cm = {self.network.gsd_cm:g} puts the far limit at {far:.2f} m, not beyond camera.near_m = {cam.near_m:g} m:"
                " allow a coarser GSD or a shorter near distance"
            )
        return self.model_copy(update={"camera": cam.model_copy(update={"far_m": far})})

    @model_validator(mode="after")
    def _route_from_aircraft(self) -> JobSpec:
        # The camera's aircraft fills every [route] value the job leaves unset.
        from voar.aircraft import aircraft_for, route_defaults

        route = self.route
        drone = "" if self.camera.custom is not None else _catalog_drone(self.camera.model)
        values, aircraft = route_defaults(drone)
        update: dict[str, Any] = {k: v for k, v in values.items() if k not in route.model_fields_set}
        if "aircraft" not in route.model_fields_set:
            update["aircraft"] = aircraft.name
        profile = aircraft_for(route.aircraft if "aircraft" in route.model_fields_set else drone)
        if profile is not None and "speed_mps" in route.model_fields_set and route.speed_mps > profile.max_mps + 1e-9:
            raise ValueError(
                f"route.speed_mps = {route.speed_mps:g} is above the {profile.name}'s top speed of {profile.max_mps:g} m/s: lower it"
            )
        if not update:
            return self
        resolved = route.model_copy(update=update)
        resolved = RouteSpec.model_validate(resolved.model_dump())  # the battery's checks, on the values the aircraft set
        return self.model_copy(update={"route": resolved})

    @model_validator(mode="after")
    def _crossover_reach(self) -> JobSpec:
        if self.optimizer.exchange_radius_m is not None:
            return self
        optimizer = self.optimizer.model_copy(update={"exchange_radius_m": self.camera.far_m})
        return self.model_copy(update={"optimizer": optimizer})


def _catalog_drone(model: str) -> str:
    """The aircraft a catalog camera is flown on ("" for a name the catalog lacks: its own
    check reports that)."""
    from voar.camera import CameraError, get_camera

    try:
        return get_camera(model).drone
    except CameraError:
        return ""


SECTIONS = {
    name: field.annotation
    for name, field in JobSpec.model_fields.items()
    if isinstance(field.annotation, type) and issubclass(field.annotation, _Section)
}


@dataclass(frozen=True)
class Job:
    """A validated job and where it came from.

    ``text`` is the job file as written and ``overrides`` the ``--set`` strings, so the run
    store can record exactly what was asked.  ``base_dir`` anchors relative paths.
    """

    spec: JobSpec
    path: Path | None
    text: str
    overrides: tuple[str, ...]
    base_dir: Path

    def resolve(self, path_or_url: str) -> str:
        """An input path made absolute against the job file; URLs pass through."""
        if "://" in path_or_url or path_or_url.startswith("/vsi"):
            return path_or_url
        p = Path(path_or_url).expanduser()
        return str(p if p.is_absolute() else (self.base_dir / p).resolve())


def section_values(cls: type[DataclassInstance], section: BaseModel) -> dict[str, Any]:
    """The fields of dataclass ``cls`` taken from a job section of the same field names."""
    return {name: getattr(section, name) for name in cls.__dataclass_fields__}


def load_job(path: str | Path, overrides: tuple[str, ...] | list[str] = ()) -> Job:
    """Read, override and validate a job file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"Job file '{path}' does not exist: check the path.") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"Job file '{path}' cannot be read ({exc}): give a UTF-8 TOML file.") from exc
    return job_from_text(text, path=path, overrides=overrides)


def job_from_text(
    text: str,
    path: Path | None = None,
    overrides: tuple[str, ...] | list[str] = (),
    base_dir: Path | None = None,
) -> Job:
    """Validate job TOML text (``path`` only names it in messages and anchors relative paths)."""
    where = f"Job file '{path}'" if path else "The job"
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where} is not valid TOML ({exc}): fix the syntax at that line.") from exc
    for item in overrides:
        apply_override(raw, item)
    spec = validate(raw, where)
    if base_dir is None:
        base_dir = path.resolve().parent if path else Path.cwd()
    return Job(spec=spec, path=path, text=text, overrides=tuple(overrides), base_dir=base_dir)


def apply_override(raw: dict, item: str) -> None:
    """Apply one ``section.key=value`` override to raw TOML data in place."""
    key, sep, value = item.partition("=")
    key = key.strip()
    parts = key.split(".")
    if not sep or len(parts) < 2 or not all(parts):
        raise ConfigError(f"Override '{item}' is not of the form section.key=value: write e.g. --set network.photos=60.")
    if parts[0] not in SECTIONS:
        raise ConfigError(f"Override '{item}' names unknown section [{parts[0]}]: {_suggest(parts[0], SECTIONS)}")
    parsed = _parse_value(value.strip())
    node = raw
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(f"Override '{item}': '{part}' is a value, not a section.")
        node = child
    node[parts[-1]] = parsed


def _parse_value(text: str) -> Any:
    """A TOML value (number, bool, array, quoted string), else the bare text as a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def validate(raw: dict, where: str = "The job") -> JobSpec:
    """Validate raw TOML data into a ``JobSpec``, turning the first problem into a ``ConfigError``."""
    try:
        return JobSpec.model_validate(raw)
    except ValidationError as exc:
        raise ConfigError(_describe(dict(exc.errors()[0]), where)) from None


def _describe(err: dict, where: str) -> str:
    loc = [str(p) for p in err["loc"]]
    kind = err["type"]
    if kind == "extra_forbidden":
        section_path, key = loc[:-1], loc[-1]
        model = _model_at(section_path)
        known = list(model.model_fields) if model else []
        if not section_path:
            return f"{where} has unknown section or key '{key}': {_suggest(key, known)}"
        section = ".".join(section_path)
        return f"{where} has unknown key '{key}' in section [{section}]: {_suggest(key, known)}"
    if kind == "missing":
        return f"{where} is missing '{'.'.join(loc)}': add it (see jobs/demo-mill.toml for an example)."
    msg = err["msg"].removeprefix("Value error, ")
    if kind == "value_error" or not loc:
        # Our own validators already name the fields involved.
        return f"{where}: {msg}."
    value = err.get("input")
    shown = f" (got {value!r})" if value is not None and not isinstance(value, dict) else ""
    msg = msg.replace("Input should be", "it should be", 1)
    return f"{where}: {'.'.join(loc)} is invalid{shown}: {msg}."


def _model_at(path: list[str]) -> type[BaseModel] | None:
    model: type[BaseModel] = JobSpec
    for part in path:
        field = model.model_fields.get(part)
        if field is None:
            return None
        annotation = field.annotation
        candidates = getattr(annotation, "__args__", (annotation,))
        found = next((c for c in candidates if isinstance(c, type) and issubclass(c, BaseModel)), None)
        if found is None:
            return None
        model = found
    return model


def _suggest(word: str, choices: Collection[str]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1)
    if close:
        return f"did you mean '{close[0]}'?"
    return "known ones are " + ", ".join(sorted(choices)) + "."
