"""Aircraft profiles: how fast a survey drone flies, climbs and turns, how long its battery
lasts, and how quickly its camera can shoot, each with its source.

A catalog camera names the aircraft it is flown on (``Camera.drone``); the job's ``[route]``
takes every value it does not set from that aircraft (``route_defaults``).  A camera without a
profile here (a custom camera, a hand-held one) keeps ``CONSERVATIVE``: VOAR's cautious
defaults of a slow aircraft that stops at every photo, which the job's ``[route]`` should
replace with the aircraft's own figures.

The speed a route flies is ``cruise_mps``, the speed survey apps default to for mapping, not
the aircraft's top speed; photos on the move are flown slower where motion blur or the photo
interval asks for it (``voar.route.flight``).  Acceleration and jerk are the waypoint
controller's (ArduPilot's ``WPNAV_ACCEL`` and ``WPNAV_JERK`` defaults: DJI publishes none).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

__all__ = ["AIRCRAFT", "CONSERVATIVE", "Aircraft", "aircraft_for", "route_defaults"]

#: ArduPilot's waypoint controller defaults (WPNAV_ACCEL 250 cm/s/s, WPNAV_JERK 1 m/s/s/s).
_ACCEL_MPS2 = 2.5
_JERK_MPS3 = 1.0


@dataclass(frozen=True)
class Aircraft:
    """One aircraft's flight and camera limits, in the route's units."""

    name: str
    #: Mission speed between and through photos, m/s.
    cruise_mps: float
    #: Top speed the route may not exceed (``route.speed_mps`` is checked against it), m/s.
    max_mps: float
    climb_mps: float
    descent_mps: float
    yaw_rate_dps: float
    #: Gimbal pitch rate, degrees per second.
    gimbal_rate_dps: float
    #: Flight time a plan may count on per battery, before ``route.reserve_pct``, minutes.
    battery_min: float
    #: Shortest time between two photos, seconds.
    photo_interval_s: float
    #: Shutter time a survey flies with, seconds.
    exposure_s: float
    #: Time held still at a stopped photo for the exposure to complete, seconds.
    hold_s: float = 1.0
    accel_mps2: float = _ACCEL_MPS2
    jerk_mps3: float = _JERK_MPS3
    #: Whether photos may be taken without stopping.
    on_the_move: bool = True
    #: The fastest its autopilot passes a waypoint without stopping (None: at any speed, as
    #: DJI's pass-through waypoints do).
    pass_speed_max_mps: float | None = None
    source: str = ""

    def route_values(self) -> dict[str, float | bool | None]:
        """The ``[route]`` values this aircraft sets."""
        return {
            "speed_mps": self.cruise_mps,
            "climb_mps": self.climb_mps,
            "descent_mps": self.descent_mps,
            "yaw_rate_dps": self.yaw_rate_dps,
            "gimbal_rate_dps": self.gimbal_rate_dps,
            "battery_min": self.battery_min,
            "photo_interval_s": self.photo_interval_s,
            "exposure_s": self.exposure_s,
            "hold_s": self.hold_s,
            "accel_mps2": self.accel_mps2,
            "jerk_mps3": self.jerk_mps3,
            "photos_on_the_move": self.on_the_move,
            "pass_speed_max_mps": self.pass_speed_max_mps,
        }

    def as_dict(self) -> dict:
        return asdict(self)


#: VOAR's cautious values for an aircraft it does not know: 4 m/s, a 20-minute battery, a stop
#: at every photo, and, if photos on the move are asked for, waypoints passed as an ArduPilot
#: aircraft at its defaults passes them.
CONSERVATIVE = Aircraft(
    name="",
    cruise_mps=4.0,
    max_mps=10.0,
    climb_mps=2.5,
    descent_mps=1.5,
    yaw_rate_dps=60.0,
    gimbal_rate_dps=30.0,
    battery_min=20.0,
    photo_interval_s=2.0,
    exposure_s=1.0 / 500.0,
    hold_s=4.0,
    on_the_move=False,
    # An ArduPilot aircraft at its defaults: sqrt(WPNAV_ACCEL_C x WPNAV_RADIUS) = sqrt(5 x 2).
    pass_speed_max_mps=3.2,
    source="VOAR's conservative defaults for an aircraft without a profile: set [route] to the aircraft's own figures.",
)

_ENTRIES = (
    Aircraft(
        name="DJI Phantom 4 RTK",
        cruise_mps=10.0,
        max_mps=14.0,
        climb_mps=5.0,
        descent_mps=3.0,
        yaw_rate_dps=90.0,
        gimbal_rate_dps=90.0,
        battery_min=30.0,
        photo_interval_s=2.0,
        exposure_s=1.0 / 1000.0,
        source=(
            "DJI Phantom 4 RTK specs: max speed 50 km/h (14 m/s) in P mode, max ascent 6 m/s (5 m/s in automatic "
            "flight), max descent 3 m/s, max angular velocity 150 deg/s (90 deg/s used for a smooth mission yaw), "
            "gimbal max controllable angular speed 90 deg/s, max flight time about 30 min, mechanical shutter. "
            "Cruise 10 m/s and 2 s between photos as DJI GS RTK plans mapping at this overlap; exposure 1/1000 s, "
            "the fast end of the 1/500-1/1000 s survey guides recommend (not a DJI figure)."
        ),
    ),
    Aircraft(
        name="DJI Mavic 3 Enterprise",
        cruise_mps=12.0,
        max_mps=15.0,
        climb_mps=6.0,
        descent_mps=6.0,
        yaw_rate_dps=90.0,
        gimbal_rate_dps=100.0,
        battery_min=45.0,
        photo_interval_s=0.7,
        exposure_s=1.0 / 1000.0,
        source=(
            "DJI Mavic 3 Enterprise specs: max speed 15 m/s (normal mode), max ascent and descent 6 m/s, max flight "
            "time 45 min, 0.7 s interval shooting with the mechanical shutter, gimbal max controllable speed "
            "100 deg/s. Cruise 12 m/s and yaw 90 deg/s chosen for mapping; exposure 1/1000 s (not a DJI figure)."
        ),
    ),
    Aircraft(
        name="DJI Matrice 4E",
        cruise_mps=12.0,
        max_mps=21.0,
        climb_mps=6.0,
        descent_mps=6.0,
        yaw_rate_dps=90.0,
        gimbal_rate_dps=100.0,
        battery_min=49.0,
        photo_interval_s=0.5,
        exposure_s=1.0 / 1000.0,
        source=(
            "DJI Matrice 4E specs: max horizontal speed 21 m/s, max flight time 49 min, 0.5 s interval shooting "
            "with the mechanical shutter. Climb and descent 6 m/s, gimbal 100 deg/s as the Mavic 3 Enterprise "
            "(not verified); cruise 12 m/s and exposure 1/1000 s chosen for mapping."
        ),
    ),
    Aircraft(
        name="DJI Matrice 350 RTK",
        cruise_mps=12.0,
        max_mps=23.0,
        climb_mps=6.0,
        descent_mps=5.0,
        yaw_rate_dps=60.0,
        gimbal_rate_dps=60.0,
        battery_min=40.0,
        photo_interval_s=0.7,
        exposure_s=1.0 / 1000.0,
        source=(
            "DJI Matrice 350 RTK specs: max horizontal speed 23 m/s, max ascent 6 m/s, max descent 5 m/s, max angular "
            "velocity 100 deg/s (60 used), flight time 55 min without payload (40 min planned with the 0.8 kg "
            "Zenmuse P1, below DJI's 43 min at 0.9 kg); Zenmuse P1 0.7 s minimum interval, shutter 1/2000-1/8 s. "
            "Gimbal rate 60 deg/s not verified; cruise 12 m/s and exposure 1/1000 s chosen for mapping."
        ),
    ),
    Aircraft(
        name="Autel EVO II Pro",
        cruise_mps=10.0,
        max_mps=20.0,
        climb_mps=5.0,
        descent_mps=4.0,
        yaw_rate_dps=90.0,
        gimbal_rate_dps=60.0,
        battery_min=40.0,
        photo_interval_s=2.0,
        exposure_s=1.0 / 1000.0,
        source=(
            "Autel EVO II Pro specs: max speed 20 m/s, max ascent 8 m/s (5 used), max descent 4 m/s, max flight time "
            "40 min, max angular velocity 120 deg/s (90 used). Photo interval 2 s, gimbal 60 deg/s, cruise 10 m/s "
            "and exposure 1/1000 s chosen (not Autel figures)."
        ),
    ),
    Aircraft(
        name="Parrot Anafi",
        cruise_mps=8.0,
        max_mps=15.0,
        climb_mps=4.0,
        descent_mps=3.0,
        yaw_rate_dps=60.0,
        gimbal_rate_dps=60.0,
        battery_min=25.0,
        photo_interval_s=1.0,
        exposure_s=1.0 / 1000.0,
        source=(
            "Parrot Anafi specs: max horizontal speed 15 m/s, max vertical speed 4 m/s, max flight time 25 min, "
            "timelapse from 1 s. Descent 3 m/s, gimbal 60 deg/s, cruise 8 m/s and exposure 1/1000 s chosen "
            "(not Parrot figures)."
        ),
    ),
    Aircraft(
        name="DJI Phantom 2",
        cruise_mps=5.0,
        max_mps=15.0,
        climb_mps=4.0,
        descent_mps=2.0,
        yaw_rate_dps=60.0,
        gimbal_rate_dps=30.0,
        battery_min=20.0,
        photo_interval_s=2.0,
        exposure_s=1.0 / 500.0,
        source=(
            "DJI Phantom 2 specs: max flight speed 15 m/s, max ascent 6 m/s (4 used), max descent 2 m/s, hover time "
            "about 25 min (20 planned with a GoPro and gimbal). The thesis flew it at a few m/s: cruise 5 m/s; the "
            "GoPro's 2 s timelapse and 1/500 s exposure assumed (not DJI or GoPro figures)."
        ),
    ),
)

#: Every aircraft by name, as the cameras' ``drone`` field spells it.
AIRCRAFT: dict[str, Aircraft] = {a.name: a for a in _ENTRIES}


def aircraft_for(drone: str) -> Aircraft | None:
    """The profile of the aircraft a camera is flown on, or None when VOAR has none."""
    return AIRCRAFT.get(drone)


def route_defaults(drone: str) -> tuple[dict[str, float | bool | None], Aircraft]:
    """The ``[route]`` values for a camera's aircraft, and the profile they come from
    (``CONSERVATIVE`` when the aircraft is unknown)."""
    aircraft = aircraft_for(drone) or CONSERVATIVE
    return aircraft.route_values(), aircraft
