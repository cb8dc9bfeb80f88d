"""VOAR's flight-time model against ArduPilot's simulator: each sortie of a stored run flown by
ArduCopter SITL, its airborne time against VOAR's estimate, and every photo's position and
pose at the shutter against the plan.

    .venv/bin/python benchmarks/sitl.py --arducopter BIN --defaults PARM --run RUN_DIR
        [--sorties 1,2] [--speedup 5] [--lift 5] [--markdown] [--out DIR]

``BIN`` is ArduCopter's SITL binary (``build/sitl/bin/arducopter`` after ``./waf configure
--board sitl`` and ``./waf copter`` in an ArduPilot checkout) and ``PARM`` its copter defaults
(``Tools/autotest/default_params/copter.parm``); this script builds neither.  Each sortie:

1. SITL starts at the mission's home (the "+" frame, ``--speedup`` times real time), with the
   settings VOAR's MAVLink missions ask of an ArduPilot aircraft (``voar/mission/mavlink.py``:
   ``WP_YAW_BEHAVIOR = 0``, a servo gimbal, a servo camera trigger) and the job's route values
   where ArduCopter has a parameter for them (``WPNAV_SPEED``, ``WPNAV_SPEED_UP``,
   ``WPNAV_SPEED_DN``, ``WPNAV_ACCEL``, ``WPNAV_JERK``, ``ATC_SLEW_YAW``);
2. the sortie's ``.waypoints`` items are uploaded over MAVLink and read back
   (``voar.mission.upload``), heights lifted ``--lift`` metres above home, since SITL's world
   is flat at home's height while the plan follows the DSM (the estimate it is set against
   gets the longer take-off and landing that makes);
3. the vehicle is armed in GUIDED, switched to AUTO and the mission started; the flight is
   followed on MAVLink until it lands and disarms.

Airborne time: from the flight log's take-off event to its landing-complete event, in the
simulator's clock, so the speedup does not change it (the telemetry's ``EXTENDED_SYS_STATE``
gives a second reading).  Photos: each logged ``CAM`` (the vehicle's position and heading at the
shutter) against the planned photo in order, the gimbal's pitch from the last ``MNT`` before
it.  Traffic stays on 127.0.0.1.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pymavlink import mavutil

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parents[1]))

from scale import table  # noqa: E402

from voar.config import MissionSpec, load_job  # noqa: E402
from voar.inputs import camera_for  # noqa: E402
from voar.mission.model import Mission  # noqa: E402
from voar.mission.upload import upload_sortie  # noqa: E402
from voar.route.flight import FlightModel  # noqa: E402

CONTROL = "tcp:127.0.0.1:5760"
UPLOAD = "tcp:127.0.0.1:5762"
#: Seconds of simulated flight allowed per planned second before a sortie is called stuck.
STUCK_FACTOR = 3.0


def sitl_params(route: dict, wp_radius_m: float) -> dict[str, float]:
    """The parameters a VOAR MAVLink mission asks of ArduCopter, and the route's rates."""
    return {
        "WPNAV_RADIUS": 100.0 * wp_radius_m,
        "WP_YAW_BEHAVIOR": 0,
        "WPNAV_SPEED": 100.0 * route["speed_mps"],
        "WPNAV_SPEED_UP": 100.0 * route["climb_mps"],
        "WPNAV_SPEED_DN": 100.0 * route["descent_mps"],
        "WPNAV_ACCEL": 100.0 * route["accel_mps2"],
        "WPNAV_JERK": route["jerk_mps3"],
        "ATC_SLEW_YAW": 100.0 * route["yaw_rate_dps"],
        # A servo gimbal on output 9 (tilt only: the aircraft carries the heading).
        "MNT1_TYPE": 1,
        "SERVO9_FUNCTION": 7,
        "MNT1_PITCH_MIN": -90,
        "MNT1_PITCH_MAX": 30,
        # A servo camera trigger on output 10.
        "CAM1_TYPE": 1,
        "SERVO10_FUNCTION": 10,
        "LOG_DISARMED": 0,
    }


def lifted(mission: Mission, lift_m: float) -> Mission:
    """The mission with every height above home raised ``lift_m`` (SITL's world is flat)."""
    sorties = tuple(
        dataclasses.replace(s, items=tuple(dataclasses.replace(i, alt_rel_m=i.alt_rel_m + lift_m) for i in s.items))
        for s in mission.sorties
    )
    return dataclasses.replace(mission, sorties=sorties, takeoff_rel_m=mission.takeoff_rel_m + lift_m)


def start_sitl(binary: Path, defaults: Path, params: dict, mission: Mission, speedup: float, work: Path) -> subprocess.Popen:
    extra = work / ("voar.parm" if params else "empty.parm")
    extra.write_text("".join(f"{k} {v}\n" for k, v in params.items()), encoding="ascii")
    home = f"{mission.home_lat:.8f},{mission.home_lon:.8f},{mission.home_ground_amsl_m:.2f},0"
    cmd = [str(binary), "--model", "+", "--speedup", f"{speedup:g}", "--defaults", f"{defaults},{extra}", "-I0", "--home", home]
    log = open(work / "sitl.log", "a", encoding="utf-8")  # noqa: SIM115 - closed with the process
    return subprocess.Popen(cmd, cwd=work, stdout=log, stderr=subprocess.STDOUT)


#: Parameters read only at boot, so stored in the EEPROM before the flight's boot: the file
#: storage for long missions (the simulated board's own holds about 130 items), the camera
#: trigger and the gimbal.
BOOT_PARAMS = {"BRD_SD_MISSION": 64, "CAM1_TYPE": 1, "MNT1_TYPE": 1}


def with_mission_storage(binary: Path, defaults: Path, mission: Mission, speedup: float, work: Path) -> None:
    """Boot SITL twice before the flight: the first boot stores ``BOOT_PARAMS``, the second
    finds ``BRD_SD_MISSION`` stored and writes the storage file, which the flight's boot finds."""
    for boot in range(2):
        proc = start_sitl(binary, defaults, {}, mission, speedup, work)
        try:
            link = connect(CONTROL)
            if boot == 0:
                for name, value in BOOT_PARAMS.items():
                    link.mav.param_set_send(
                        link.target_system, link.target_component, name.encode(), value, mavutil.mavlink.MAV_PARAM_TYPE_INT16
                    )
                    if link.recv_match(type="PARAM_VALUE", blocking=True, timeout=10) is None:
                        raise SystemExit(f"SITL did not take {name}")
            time.sleep(3.0)  # the parameter, then the storage file, are written
            link.close()
        finally:
            proc.terminate()
            proc.wait(timeout=10)
    if not (work / "mission.stg").exists():
        raise SystemExit("SITL wrote no mission.stg: its file storage is not available")


def connect(address: str, timeout_s: float = 60.0):
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            link = mavutil.mavlink_connection(address, source_system=250, autoreconnect=False)
            if link.wait_heartbeat(timeout=10) is not None:
                return link
        except OSError:
            pass
        if time.monotonic() > deadline:
            raise SystemExit(f"no heartbeat from SITL at {address}")
        time.sleep(1.0)


def armed(link, wait_s: float = 4.0) -> bool:
    """Whether the vehicle's heartbeats say it is armed, within ``wait_s``."""
    end = time.monotonic() + wait_s
    while time.monotonic() < end:
        beat = link.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
        if beat is not None and beat.get_srcComponent() == 1 and beat.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
            return True
    return False


def command(link, cmd: int, *params: float) -> None:
    p = [*params, 0, 0, 0, 0, 0, 0, 0][:7]
    link.mav.command_long_send(link.target_system, link.target_component, cmd, 0, *p)


def stream(link, message_id: int, hz: float) -> None:
    command(link, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, message_id, 1e6 / hz)


def fly_sortie(binary, defaults, mission: Mission, route: dict, index: int, speedup: float, wp_radius_m: float, work: Path) -> dict:
    with_mission_storage(binary, defaults, mission, speedup, work)
    proc = start_sitl(binary, defaults, sitl_params(route, wp_radius_m), mission, speedup, work)
    try:
        link = connect(CONTROL)
        for msg_id, hz in (
            (mavutil.mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10),
            (mavutil.mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 5),
            (mavutil.mavlink.MAVLINK_MSG_ID_MOUNT_STATUS, 10),
        ):
            stream(link, msg_id, hz)
        time.sleep(5.0)  # the mission library attaches its file storage after the first heartbeats
        upload_sortie(mission, MissionSpec(), index, UPLOAD, heartbeat_timeout_s=60)
        # Ready to arm once the EKF has GPS: try until the vehicle accepts, then straight to AUTO
        # (GUIDED disarms an aircraft that does not take off within seconds).
        deadline = time.monotonic() + 180.0
        while not armed(link):
            if time.monotonic() > deadline:
                raise SystemExit("SITL would not arm")
            link.set_mode("GUIDED")
            command(link, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        link.set_mode("AUTO")
        command(link, mavutil.mavlink.MAV_CMD_MISSION_START, 0, 0)
        planned_s = mission.sortie(index).time_s
        t_air = t_ground = None
        shots, pitch, boot_ms, reached = [], math.nan, 0, {}
        wall_limit = time.monotonic() + STUCK_FACTOR * planned_s / speedup + 120.0
        while time.monotonic() < wall_limit:
            msg = link.recv_match(blocking=True, timeout=5)
            if msg is None:
                continue
            kind = msg.get_type()
            if hasattr(msg, "time_boot_ms"):
                boot_ms = msg.time_boot_ms
            if kind == "EXTENDED_SYS_STATE":
                if msg.landed_state == mavutil.mavlink.MAV_LANDED_STATE_IN_AIR and t_air is None:
                    t_air = boot_ms / 1000.0
                if msg.landed_state == mavutil.mavlink.MAV_LANDED_STATE_ON_GROUND and t_air is not None and t_ground is None:
                    t_ground = boot_ms / 1000.0
            elif kind == "MISSION_ITEM_REACHED":
                reached.setdefault(msg.seq, boot_ms / 1000.0)
            elif kind == "MOUNT_STATUS":
                pitch = msg.pointing_a / 100.0
            elif kind == "CAMERA_FEEDBACK":
                shots.append({"lat": msg.lat / 1e7, "lon": msg.lng / 1e7, "alt_rel": msg.alt_rel, "yaw": msg.yaw, "pitch": pitch})
            elif kind == "HEARTBEAT" and t_ground is not None and not msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
                break
        airborne = None if t_air is None or t_ground is None else t_ground - t_air
        return {"sortie": index, "planned_s": planned_s, "airborne_s": airborne, "t_air": t_air, "reached": reached, "shots": shots}
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()


#: ArduCopter's log events (``LogEvent``): take-off detected, landing complete.
EV_NOT_LANDED, EV_LAND_COMPLETE = 28, 18


def from_flight_log(work: Path) -> dict:
    """Airborne time and the shutter events from the flight's dataflash log: ``EV`` take-off
    to landing, every ``CAM`` (the vehicle's position and heading at the shutter) with the
    gimbal's pitch from the last ``MNT`` before it."""
    from pymavlink import DFReader

    path = max((work / "logs").glob("*.BIN"), key=lambda p: p.stat().st_mtime)
    log = DFReader.DFReader_binary(str(path))
    takeoff = landed = None
    pitch, shots = math.nan, []
    while (msg := log.recv_match(type=["EV", "CAM", "MNT"])) is not None:
        t = msg.TimeUS / 1e6
        kind = msg.get_type()
        if kind == "EV" and msg.Id == EV_NOT_LANDED and takeoff is None:
            takeoff = t
        elif kind == "EV" and msg.Id == EV_LAND_COMPLETE and takeoff is not None and landed is None:
            landed = t
        elif kind == "MNT":
            pitch = msg.Pitch
        elif kind == "CAM":
            shots.append({"t": t, "lat": msg.Lat, "lon": msg.Lng, "alt_rel": msg.RelAlt, "yaw": msg.Y, "pitch": pitch})
    return {"log": str(path), "airborne_s": None if takeoff is None or landed is None else landed - takeoff, "shots": shots}


def photo_errors(mission: Mission, flown: dict) -> dict:
    """Horizontal distance (m), heading and pitch error (deg) of each shot against its photo."""
    photos = mission.sortie(flown["sortie"]).photos
    shots = flown["shots"]
    n = min(len(photos), len(shots))
    lat0 = math.radians(mission.home_lat)
    dist, yaw, pitch = [], [], []
    for p, s in zip(photos[:n], shots[:n]):
        dn = math.radians(s["lat"] - p.lat) * 6_371_000.0
        de = math.radians(s["lon"] - p.lon) * 6_371_000.0 * math.cos(lat0)
        dist.append(math.hypot(dn, de))
        yaw.append(abs((s["yaw"] - p.yaw_deg + 180.0) % 360.0 - 180.0))
        pitch.append(abs(s["pitch"] - p.pitch_deg) if math.isfinite(s["pitch"]) else math.nan)
    return {"planned": len(photos), "shots": len(shots), "dist": dist, "yaw": yaw, "pitch": pitch}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arducopter", type=Path, required=True)
    parser.add_argument("--defaults", type=Path, required=True, help="ArduCopter SITL's copter.parm")
    parser.add_argument("--run", type=Path, required=True, help="a stored run's folder")
    parser.add_argument("--sorties", default="", help="sortie numbers, comma-separated (default: all)")
    parser.add_argument("--speedup", type=float, default=5.0)
    parser.add_argument("--lift", type=float, default=5.0, help="metres added to every height above home")
    parser.add_argument(
        "--wp-radius",
        type=float,
        default=2.0,
        help="WPNAV_RADIUS in metres (ArduPilot's default 2); the plan's route.pass_speed_max_mps should be sqrt(2 x accel x radius)",
    )
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args()
    mission = lifted(Mission.load(args.run / "missions" / "mission.json"), args.lift)
    overrides = json.loads((args.run / "overrides.json").read_text(encoding="utf-8"))
    job = load_job(args.run / "job.toml", overrides)
    route = job.spec.route.model_dump()
    # The lift makes the take-off and the landing longer; the estimate gets that much more.
    model = FlightModel.from_spec(job.spec.route, camera_for(job))
    clearance = job.spec.route.min_clearance_m
    lift_s = sum(model.takeoff_landing_s(clearance + args.lift)) - sum(model.takeoff_landing_s(clearance))
    wanted = [int(s) for s in args.sorties.split(",") if s] or [s.index for s in mission.sorties]
    out = args.out or Path(tempfile.mkdtemp(prefix="voar-sitl-"))
    rows, ratios = [], []
    for index in wanted:
        work = out / f"sortie{index:02d}"
        work.mkdir(parents=True, exist_ok=True)
        print(f"flying sortie {index} in SITL ...", file=sys.stderr, flush=True)
        flown = fly_sortie(args.arducopter.resolve(), args.defaults.resolve(), mission, route, index, args.speedup, args.wp_radius, work)
        logged = from_flight_log(work)
        flown.update(telemetry_airborne_s=flown["airborne_s"], airborne_s=logged["airborne_s"], shots=logged["shots"], log=logged["log"])
        err = photo_errors(mission, flown)
        (work / "flown.json").write_text(json.dumps(flown, indent=1), encoding="utf-8")
        airborne = flown["airborne_s"]
        flown["planned_s"] += lift_s
        ratio = airborne / flown["planned_s"] if airborne else math.nan
        ratios.append([f"{index}", f"{ratio:.3f}", f"{(ratio - 1) * 100:+.1f} %"])
        d, y, p = (np.array(err[k], float) for k in ("dist", "yaw", "pitch"))
        rows.append(
            [
                f"{index}",
                f"{err['planned']}",
                f"{err['shots']}",
                f"{flown['planned_s']:.0f} s",
                f"{airborne:.0f} s" if airborne else "-",
                f"{np.nanmax(d):.2f} m" if d.size else "-",
                f"{np.nanmax(y):.2f}" if y.size else "-",
                f"{np.nanmax(p):.2f}" if p.size and np.isfinite(p).any() else "-",
            ]
        )
    print(f"flights in {out}", file=sys.stderr)
    table("Ratios (SITL airborne time / VOAR's estimate)", ["sortie", "ratio", "difference"], ratios, args.markdown)
    table(
        "Absolute figures",
        [
            "sortie",
            "photos",
            "shutter events",
            "VOAR's estimate",
            "SITL airborne",
            "worst position",
            "worst heading (deg)",
            "worst pitch (deg)",
        ],
        rows,
        args.markdown,
    )


if __name__ == "__main__":
    main()
