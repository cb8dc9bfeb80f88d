"""Aircraft profiles: the route's values come from the camera's aircraft unless the job sets them."""

from __future__ import annotations

import pytest

from voar.aircraft import AIRCRAFT, CONSERVATIVE, aircraft_for
from voar.camera import CATALOG
from voar.config import RouteSpec, job_from_text
from voar.errors import ConfigError

MINIMAL = '[site]\ndemo = "tintic-mill"\n'
CUSTOM = MINIMAL + "[camera.custom]\nsensor_w_mm = 13.2\nsensor_h_mm = 8.8\nfocal_mm = 8.8\nimage_w_px = 5472\nimage_h_px = 3648\n"


def test_every_catalog_aircraft_has_a_profile_with_its_sources():
    drones = {camera.drone for camera in CATALOG.values() if camera.drone}
    assert drones <= set(AIRCRAFT)
    for aircraft in AIRCRAFT.values():
        assert aircraft.source and aircraft.cruise_mps <= aircraft.max_mps
        # Every value it sets is a valid [route] value.
        RouteSpec(**aircraft.route_values())


def test_the_route_takes_the_cameras_aircraft():
    route = job_from_text(MINIMAL, overrides=["camera.model=dji-phantom-4-rtk"]).spec.route
    p4 = AIRCRAFT["DJI Phantom 4 RTK"]
    assert route.aircraft == p4.name
    assert (route.speed_mps, route.climb_mps, route.descent_mps, route.battery_min) == (
        p4.cruise_mps,
        p4.climb_mps,
        p4.descent_mps,
        p4.battery_min,
    )
    assert route.photos_on_the_move and route.photo_interval_s == p4.photo_interval_s and route.exposure_s == p4.exposure_s


def test_a_value_the_job_sets_overrides_the_aircraft():
    route = job_from_text(
        MINIMAL, overrides=["camera.model=dji-phantom-4-rtk", "route.speed_mps=6", "route.photos_on_the_move=false"]
    ).spec.route
    assert route.speed_mps == 6.0 and not route.photos_on_the_move
    assert route.climb_mps == AIRCRAFT["DJI Phantom 4 RTK"].climb_mps  # the rest still from the profile


def test_a_custom_camera_keeps_the_conservative_defaults_and_says_so():
    route = job_from_text(CUSTOM).spec.route
    assert route.aircraft == "" and aircraft_for(route.aircraft) is None
    assert (route.speed_mps, route.hold_s, route.battery_min) == (CONSERVATIVE.cruise_mps, CONSERVATIVE.hold_s, CONSERVATIVE.battery_min)
    assert not route.photos_on_the_move
    assert "conservative" in CONSERVATIVE.source


def test_the_resolved_route_is_the_same_when_read_again():
    """A stored spec holds every value: reading it back changes nothing (runs resume the same)."""
    spec = job_from_text(MINIMAL, overrides=["camera.model=dji-mavic-3-enterprise"]).spec
    again = type(spec).model_validate(spec.model_dump())
    assert again.route == spec.route


def test_a_speed_above_the_aircrafts_top_speed_is_refused():
    with pytest.raises(ConfigError, match=r"route.speed_mps = 20 is above the DJI Phantom 4 RTK's top speed of 14 m/s: lower it"):
        job_from_text(MINIMAL, overrides=["camera.model=dji-phantom-4-rtk", "route.speed_mps=20"])


def test_a_profiles_battery_still_bounds_the_one_sortie_cap():
    with pytest.raises(ConfigError, match="route.max_flight_min"):
        job_from_text(MINIMAL, overrides=["camera.model=dji-phantom-4-rtk", "route.max_flight_min=25"])
    job_from_text(MINIMAL, overrides=["camera.model=dji-phantom-4-rtk", "route.max_flight_min=24"])  # 30 min less 20 %
