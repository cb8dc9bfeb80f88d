"""A test vehicle: a real MAVLink peer that serves the mission protocol as ArduCopter does.

Run as a separate process, ``python mavlink_vehicle.py [options]``: it listens on
``tcpin:127.0.0.1:<free port>``, prints the port on stdout, sends a HEARTBEAT at 1 Hz as an
ArduCopter (MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_ARDUPILOTMEGA) and answers one client until it is
killed.  Everything stays on 127.0.0.1.

What it copies from ArduPilot (``libraries/GCS_MAVLink/MissionItemProtocol.cpp`` and
``libraries/AP_Mission/AP_Mission.cpp``):

* MISSION_CLEAR_ALL -> MISSION_ACK ACCEPTED (ERROR while an upload is in progress);
* MISSION_COUNT -> a MISSION_REQUEST_INT for each item in turn; the request is sent again after
  ``resend_s`` without an item, and the upload is cancelled (ACK OPERATION_CANCELLED) after
  ``upload_timeout_s``; an item with the wrong seq gets ACK INVALID_SEQUENCE and the transfer
  goes on; after the last item, ACK ACCEPTED;
* items are checked as ``AP_Mission::sanity_check_params`` does: a NaN param 1-4 (NaN param4 is
  allowed on NAV_WAYPOINT, NAV_LAND and NAV_TAKEOFF) or any infinite one is refused with
  MAV_MISSION_INVALID_PARAMn and ends the transfer, as do a bad latitude, longitude or altitude;
* items are stored as AP_Mission stores them: a position's altitude in whole centimetres
  (truncated), read back in the plain frame (RELATIVE_ALT, GLOBAL, TERRAIN_ALT), items without a
  position read back in frame 0; slot 0 always reads back as the vehicle's own home;
* MISSION_REQUEST_LIST -> MISSION_COUNT; MISSION_REQUEST_INT -> MISSION_ITEM_INT (and the legacy
  MISSION_REQUEST -> MISSION_ITEM); both are DENIED during an upload.

Options to misbehave: ``--drop-items N`` ignores the first N items it receives, ``--drop-requests N``
the first N item requests of a download, ``--reject NAME --reject-seq S`` refuses item S with
that MAV_MISSION_RESULT, ``--corrupt-seq S`` reads item S back with param1 off by one,
``--no-heartbeat`` never sends a heartbeat, ``--legacy-requests`` asks for items with
MISSION_REQUEST as older ArduPilot does.  ``--autopilot px4`` announces PX4 instead and keeps
slot 0 as uploaded, reading positions back in the ``*_INT`` frames as PX4's
``MavlinkMissionManager::format_mavlink_mission_item`` does; the rest stays ArduPilot's.
"""

from __future__ import annotations

import argparse
import math
import os
import struct
import sys
import time

# MAVLink 2 from the first byte, as ArduPilot speaks it (pymavlink picks its wire version from
# this variable when it is imported).
os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

#: Commands whose x, y, z are a position (AP_Mission::stored_in_location, the ones tests use).
LOCATION_COMMANDS = {
    mavlink2.MAV_CMD_NAV_WAYPOINT,
    mavlink2.MAV_CMD_NAV_TAKEOFF,
    mavlink2.MAV_CMD_NAV_LAND,
    mavlink2.MAV_CMD_NAV_LOITER_TIME,
    mavlink2.MAV_CMD_NAV_SPLINE_WAYPOINT,
}
#: PX4 reads a position back in the ``*_INT`` synonym of its frame.
PX4_FRAME = {
    mavlink2.MAV_FRAME_GLOBAL: mavlink2.MAV_FRAME_GLOBAL_INT,
    mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT: mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
}
AUTOPILOT = {"ardupilot": mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, "px4": mavlink2.MAV_AUTOPILOT_PX4}
#: Frames AP_Mission accepts for a position, and the frame it reads each back in.
STORED_FRAME = {
    mavlink2.MAV_FRAME_GLOBAL: mavlink2.MAV_FRAME_GLOBAL,
    mavlink2.MAV_FRAME_GLOBAL_INT: mavlink2.MAV_FRAME_GLOBAL,
    mavlink2.MAV_FRAME_MISSION: mavlink2.MAV_FRAME_GLOBAL,
    mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT: mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT: mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT,
}
NAN_PARAM4_ALLOWED = {mavlink2.MAV_CMD_NAV_WAYPOINT, mavlink2.MAV_CMD_NAV_LAND, mavlink2.MAV_CMD_NAV_TAKEOFF}
INVALID_PARAM = [
    mavlink2.MAV_MISSION_INVALID_PARAM1,
    mavlink2.MAV_MISSION_INVALID_PARAM2,
    mavlink2.MAV_MISSION_INVALID_PARAM3,
    mavlink2.MAV_MISSION_INVALID_PARAM4,
]
LOCATION_ALT_MAX_M = 83000


def _float32(v: float) -> float:
    """``v`` rounded to a C float, as the autopilot holds it."""
    return struct.unpack("<f", struct.pack("<f", v))[0]


class Vehicle:
    """Mission state of one ArduCopter-like vehicle; ``handle`` each message, ``update`` often."""

    def __init__(self, conn, opts):
        self.conn = conn
        self.opts = opts
        self.home = (int(round(opts.home_lat * 1e7)), int(round(opts.home_lon * 1e7)), opts.home_alt_m)
        self.stored = []  # MISSION_ITEM_INT messages as received, seq 1..n-1 matter
        self.receiving = None  # dict while an upload runs
        self.drop_items = opts.drop_items
        self.drop_requests = opts.drop_requests

    # -- upload --------------------------------------------------------------------------
    def handle(self, msg) -> None:
        kind = msg.get_type()
        if getattr(msg, "target_system", self.conn.source_system) not in (0, self.conn.source_system):
            return
        if getattr(msg, "mission_type", 0) != mavlink2.MAV_MISSION_TYPE_MISSION:
            return
        handler = getattr(self, "_on_" + kind.lower(), None)
        if handler is not None:
            handler(msg)

    def _ack(self, msg, result) -> None:
        self.conn.mav.mission_ack_send(msg.get_srcSystem(), msg.get_srcComponent(), result, 0)

    def _on_mission_clear_all(self, msg) -> None:
        if self.receiving is not None:
            self._ack(msg, mavlink2.MAV_MISSION_ERROR)
            return
        self.stored = []
        self._ack(msg, mavlink2.MAV_MISSION_ACCEPTED)

    def _on_mission_count(self, msg) -> None:
        if self.receiving is not None and (msg.get_srcSystem(), msg.get_srcComponent()) != self.receiving["peer"]:
            self._ack(msg, mavlink2.MAV_MISSION_DENIED)
            return
        if msg.count > self.opts.max_items:
            self._ack(msg, mavlink2.MAV_MISSION_NO_SPACE)
            return
        now = time.monotonic()
        self.receiving = {
            "peer": (msg.get_srcSystem(), msg.get_srcComponent()),
            "count": msg.count,
            "next": 0,
            "items": [],
            "last_receive": now,
            "last_request": 0.0,
        }
        if msg.count == 0:
            self._complete(msg)
            return
        self._request()

    def _request(self) -> None:
        r = self.receiving
        sysid, compid = r["peer"]
        if self.opts.legacy_requests:
            self.conn.mav.mission_request_send(sysid, compid, r["next"], 0)
        else:
            self.conn.mav.mission_request_int_send(sysid, compid, r["next"], 0)
        r["last_request"] = time.monotonic()

    def _on_mission_item(self, msg) -> None:
        # A float MISSION_ITEM becomes an INT one (AP_Mission::convert_MISSION_ITEM_to_MISSION_ITEM_INT).
        scale = 1e7 if msg.command in LOCATION_COMMANDS else 1.0
        self._on_mission_item_int(
            mavlink2.MAVLink_mission_item_int_message(
                msg.target_system,
                msg.target_component,
                msg.seq,
                msg.frame,
                msg.command,
                msg.current,
                msg.autocontinue,
                msg.param1,
                msg.param2,
                msg.param3,
                msg.param4,
                int(msg.x * scale),
                int(msg.y * scale),
                msg.z,
                0,
            ),
            src=msg,
        )

    def _on_mission_item_int(self, msg, src=None) -> None:
        src = src or msg
        r = self.receiving
        if r is None or (src.get_srcSystem(), src.get_srcComponent()) != r["peer"]:
            return
        if self.drop_items > 0:
            self.drop_items -= 1
            return
        if msg.seq != r["next"]:
            self._ack(src, mavlink2.MAV_MISSION_INVALID_SEQUENCE)
            return
        result = self._check(msg)
        if result != mavlink2.MAV_MISSION_ACCEPTED:
            self.receiving = None
            self._ack(src, result)
            return
        r["items"].append(msg)
        r["next"] += 1
        r["last_receive"] = time.monotonic()
        if r["next"] == r["count"]:
            self._complete(src)
        else:
            self._request()

    def _check(self, msg) -> int:
        if self.opts.reject is not None and msg.seq == self.opts.reject_seq:
            return self.opts.reject
        params = (msg.param1, msg.param2, msg.param3, msg.param4)
        for i, p in enumerate(params):
            nan_ok = i == 3 and msg.command in NAN_PARAM4_ALLOWED
            if math.isinf(p) or (math.isnan(p) and not nan_ok):
                return INVALID_PARAM[i]
        if msg.command in LOCATION_COMMANDS:
            if abs(msg.x) > 90e7:
                return mavlink2.MAV_MISSION_INVALID_PARAM5_X
            if abs(msg.y) > 180e7:
                return mavlink2.MAV_MISSION_INVALID_PARAM6_Y
            if math.isnan(msg.z) or abs(msg.z) >= LOCATION_ALT_MAX_M:
                return mavlink2.MAV_MISSION_INVALID_PARAM7
            if msg.frame not in STORED_FRAME:
                return mavlink2.MAV_MISSION_UNSUPPORTED_FRAME
        return mavlink2.MAV_MISSION_ACCEPTED

    def _complete(self, msg) -> None:
        self.stored = self.receiving["items"]
        self.receiving = None
        self._ack(msg, mavlink2.MAV_MISSION_ACCEPTED)

    def update(self, now: float) -> None:
        """Resend the pending request, or give the upload up, as MissionItemProtocol::update does."""
        r = self.receiving
        if r is None:
            return
        if now - r["last_receive"] > self.opts.upload_timeout_s:
            self.receiving = None
            self.conn.mav.mission_ack_send(*r["peer"], mavlink2.MAV_MISSION_OPERATION_CANCELLED, 0)
        elif now - r["last_request"] > self.opts.resend_s:
            self._request()

    # -- download ------------------------------------------------------------------------
    def _on_mission_request_list(self, msg) -> None:
        if self.receiving is not None:
            self._ack(msg, mavlink2.MAV_MISSION_DENIED)
            return
        self.conn.mav.mission_count_send(msg.get_srcSystem(), msg.get_srcComponent(), len(self.stored), 0)

    def _on_mission_request_int(self, msg) -> None:
        item = self._served(msg)
        if item is not None:
            self.conn.mav.mission_item_int_send(msg.get_srcSystem(), msg.get_srcComponent(), *item)

    def _on_mission_request(self, msg) -> None:
        item = self._served(msg)
        if item is not None:
            seq, frame, command, current, auto, p1, p2, p3, p4, x, y, z, mtype = item
            scale = 1e-7 if command in LOCATION_COMMANDS else 1.0
            self.conn.mav.mission_item_send(
                msg.get_srcSystem(),
                msg.get_srcComponent(),
                seq,
                frame,
                command,
                current,
                auto,
                p1,
                p2,
                p3,
                p4,
                x * scale,
                y * scale,
                z,
                mtype,
            )

    def _served(self, msg):
        """The stored item ``msg.seq`` as AP_Mission::mission_cmd_to_mavlink_int returns it."""
        if self.receiving is not None:
            self._ack(msg, mavlink2.MAV_MISSION_DENIED)
            return None
        if self.drop_requests > 0:
            self.drop_requests -= 1
            return None
        if msg.seq >= len(self.stored):
            self._ack(msg, mavlink2.MAV_MISSION_INVALID_SEQUENCE)
            return None
        px4 = self.opts.autopilot == "px4"
        if msg.seq == 0 and not px4:
            lat, lon, alt = self.home  # slot 0 is always the vehicle's current home
            return (0, mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0, lat, lon, alt, 0)
        it = self.stored[msg.seq]
        if it.command in LOCATION_COMMANDS:
            # Location::alt is int32 centimetres: packet.z * 100.0f truncated, read back / 100.0f.
            z = _float32(int(_float32(_float32(it.z) * 100.0)) / 100.0)
            frame = STORED_FRAME[it.frame]
            if px4:
                frame = PX4_FRAME.get(frame, frame)
        else:
            z, frame = _float32(it.z), mavlink2.MAV_FRAME_GLOBAL
        p1 = it.param1 + (1.0 if msg.seq == self.opts.corrupt_seq else 0.0)
        return (it.seq, frame, it.command, 0, 1, p1, it.param2, it.param3, it.param4, it.x, it.y, z, 0)


def _result(name: str) -> int:
    value = getattr(mavlink2, name, None)
    return int(name) if value is None else value


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sysid", type=int, default=1)
    p.add_argument("--autopilot", choices=sorted(AUTOPILOT), default="ardupilot")
    p.add_argument("--no-heartbeat", action="store_true")
    p.add_argument("--drop-items", type=int, default=0)
    p.add_argument("--drop-requests", type=int, default=0)
    p.add_argument("--reject", type=_result, default=None, help="a MAV_MISSION_RESULT name or number")
    p.add_argument("--reject-seq", type=int, default=1)
    p.add_argument("--corrupt-seq", type=int, default=-1)
    p.add_argument("--legacy-requests", action="store_true")
    p.add_argument("--resend-s", type=float, default=1.0)
    p.add_argument("--upload-timeout-s", type=float, default=8.0)
    p.add_argument("--max-items", type=int, default=700)
    p.add_argument("--home-lat", type=float, default=39.9575)
    p.add_argument("--home-lon", type=float, default=-111.8540)
    p.add_argument("--home-alt-m", type=float, default=1430.0)
    opts = p.parse_args(argv)

    conn = mavutil.mavlink_connection("tcpin:127.0.0.1:0", source_system=opts.sysid, source_component=1)
    print(conn.listen.getsockname()[1], flush=True)
    vehicle = Vehicle(conn, opts)
    last_heartbeat = 0.0
    while True:
        now = time.monotonic()
        if not opts.no_heartbeat and now - last_heartbeat >= 1.0:
            conn.mav.heartbeat_send(
                mavlink2.MAV_TYPE_QUADROTOR,
                AUTOPILOT[opts.autopilot],
                mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                0,
                mavlink2.MAV_STATE_STANDBY,
            )
            last_heartbeat = now
        msg = conn.recv_match(blocking=True, timeout=0.02)
        if msg is not None and msg.get_type() != "BAD_DATA":
            vehicle.handle(msg)
        vehicle.update(time.monotonic())


if __name__ == "__main__":
    sys.exit(main())
