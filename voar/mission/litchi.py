"""Litchi Mission Hub CSV: one ``<stem>.csv`` per sortie, imported with Mission Hub's Import.

The 46 columns are those Litchi's own exports carry (the column list of litchiutilities.com's
"Litchi CSV Format Description", and writers such as hotosm/drone-flightplan): position,
altitude, heading, curve size, rotation direction, gimbal mode and pitch, 15 action type and
parameter pairs, altitude mode, speed, a point of interest and the photo intervals.  The CSV
holds waypoint settings only; the mission-wide ones are set in Mission Hub after the import:
Heading Mode "Custom" (so the aircraft flies each waypoint's heading), Path Mode "Straight
Lines" (actions run only where the aircraft stops) and Finish Action "Return to Home".

Every waypoint stops (curve size 0) and gives the gimbal pitch with "interpolate" (2), so the
pitch moves smoothly along each leg and transit corners keep the previous photo's pose.  A photo
waypoint runs, in order: rotate aircraft (4) to its heading, tilt camera (5) to its pitch, stay
(0) for ``turn_s + hold_s`` (in milliseconds, split in parts of at most 32,767 ms, DJI's limit)
and take photo (1); a photo taken on the move has no stay, and its waypoint the pass speed
(Litchi's Straight Lines mode still halts at each waypoint for a moment to run the actions).  Unused action slots are ``-1,0`` and unused intervals ``-1``, as Litchi
writes them.

Altitude.  ``relative`` writes ``alt_rel_m`` with altitude mode 0 (above the take-off point's
ground, Litchi's default); ``terrain`` writes ``alt_agl_m`` with mode 1 ("Above Ground"), which
Litchi resolves with its own elevation data, not VOAR's DSM; ``amsl`` is refused, since Litchi
has no sea-level altitude.  Litchi flies DJI's waypoint engine: at most 99 waypoints, altitudes
from -200 to 500 m, speeds up to 15 m/s.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import TYPE_CHECKING

from voar.errors import MissionError
from voar.mission.model import (
    Mission,
    MissionItem,
    SortieMission,
    carried_poses,
    check_no_transit_poses,
    check_photo_pitch,
    sortie_stem,
    turns_clockwise,
)

if TYPE_CHECKING:
    from voar.config import MissionSpec

HEADER = (
    ["latitude", "longitude", "altitude(m)", "heading(deg)", "curvesize(m)", "rotationdir", "gimbalmode", "gimbalpitchangle"]
    + [name for k in range(1, 16) for name in (f"actiontype{k}", f"actionparam{k}")]
    + [
        "altitudemode",
        "speed(m/s)",
        "poi_latitude",
        "poi_longitude",
        "poi_altitude(m)",
        "poi_altitudemode",
        "photo_timeinterval",
        "photo_distinterval",
    ]
)

MAX_WAYPOINTS = 99
MAX_ACTIONS = 15
ALTITUDE_RANGE_M = (-200.0, 500.0)
MAX_SPEED_MPS = 15.0
#: DJI's waypoint "stay" action takes at most this many milliseconds.
MAX_STAY_MS = 32767

ACTION_NONE, ACTION_STAY, ACTION_PHOTO, ACTION_ROTATE, ACTION_TILT = -1, 0, 1, 4, 5
GIMBAL_INTERPOLATE = 2
ROTATE_CLOCKWISE, ROTATE_COUNTERCLOCKWISE = 0, 1
#: Litchi's altitude modes: above the take-off point's ground, or above the ground below.
ALTITUDE_MODES = {"relative": 0, "terrain": 1}


def write_litchi(mission: Mission, spec: MissionSpec, out_dir: Path) -> list[Path]:
    """Write ``<stem>.csv`` per sortie into ``out_dir``; return the paths.

    Raises
    ------
    MissionError
        For ``mission.frame = "amsl"``, a sortie of more than 99 waypoints, an altitude or speed
        outside Litchi's ranges, or a photo pitch outside the gimbal's limits.
    """
    if spec.frame not in ALTITUDE_MODES:
        raise MissionError(
            f"Litchi has no altitude above mean sea level (mission.frame = {spec.frame!r}): set mission.frame "
            "to 'relative' or 'terrain' for Litchi, or leave 'litchi' out of mission.formats."
        )
    if mission.speed_mps > MAX_SPEED_MPS:
        raise MissionError(
            f"Route speed {mission.speed_mps:g} m/s is above Litchi's {MAX_SPEED_MPS:g} m/s: set route.speed_mps "
            f"to at most {MAX_SPEED_MPS:g}."
        )
    check_photo_pitch(mission)
    check_no_transit_poses(mission, "Litchi CSV")
    out_dir = Path(out_dir)
    written = []
    for sortie in mission.sorties:
        rows = _rows(mission, sortie, spec.frame)
        path = out_dir / f"{sortie_stem(mission, sortie)}.csv"
        with open(path, "w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f, lineterminator="\n")
            writer.writerow(HEADER)
            writer.writerows(rows)
        written.append(path)
    return written


def _rows(mission: Mission, sortie: SortieMission, frame: str) -> list[list]:
    if len(sortie.items) > MAX_WAYPOINTS:
        raise MissionError(
            f"Sortie {sortie.index} has {len(sortie.items)} waypoints but Litchi takes at most {MAX_WAYPOINTS}: "
            f"set route.max_waypoints to {MAX_WAYPOINTS} or less and plan again."
        )
    mode = ALTITUDE_MODES[frame]
    rows = []
    previous_yaw = None
    for item, (yaw, pitch) in zip(sortie.items, carried_poses(sortie)):
        altitude = item.alt_rel_m if mode == 0 else item.alt_agl_m
        lo, hi = ALTITUDE_RANGE_M
        if not lo <= altitude <= hi:
            raise MissionError(
                f"Sortie {sortie.index} has a waypoint at {altitude:.1f} m ({frame}), outside Litchi's {lo:g} to "
                f"{hi:g} m: choose a route.home whose ground is nearer the waypoints' heights."
            )
        clockwise = previous_yaw is None or turns_clockwise(previous_yaw, yaw)
        actions = _actions(item, sortie) if item.is_photo else []
        slots = actions + [(ACTION_NONE, 0)] * (MAX_ACTIONS - len(actions))
        rows.append(
            [
                _deg(item.lat),
                _deg(item.lon),
                _num(altitude),
                _num(yaw % 360.0),
                0,
                ROTATE_CLOCKWISE if clockwise else ROTATE_COUNTERCLOCKWISE,
                GIMBAL_INTERPOLATE,
                _num(pitch),
            ]
            + [value for slot in slots for value in slot]
            + [mode, _num(item.speed_mps if math.isfinite(item.speed_mps) else mission.speed_mps), 0, 0, 0, 0, -1, -1]
        )
        previous_yaw = yaw
    return rows


def _actions(item: MissionItem, sortie: SortieMission) -> list[tuple]:
    """Rotate, tilt, stay, photo: the (type, param) pairs of one photo waypoint."""
    actions: list[tuple] = [(ACTION_ROTATE, _num(item.yaw_deg % 360.0)), (ACTION_TILT, _num(item.pitch_deg))]
    stay_ms = int(math.ceil((item.turn_s + item.hold_s) * 1000.0 - 1e-6))
    while stay_ms > 0:
        part = min(stay_ms, MAX_STAY_MS)
        actions.append((ACTION_STAY, part))
        stay_ms -= part
    actions.append((ACTION_PHOTO, 0))
    if len(actions) > MAX_ACTIONS:
        raise MissionError(
            f"Photo {item.photo} in sortie {sortie.index} waits {item.turn_s + item.hold_s:.0f} s, more than "
            f"Litchi's {MAX_ACTIONS} actions can hold: lower route.hold_s or route.settle_s."
        )
    return actions


def _deg(value: float) -> str:
    # Nine decimals of a degree are about 0.1 mm.
    return f"{value:.9f}"


def _num(value: float) -> str:
    text = f"{value:.3f}".rstrip("0").rstrip(".")
    return "0" if text == "-0" else text
