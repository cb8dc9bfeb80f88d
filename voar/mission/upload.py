"""Uploading a sortie to a vehicle over MAVLink, then reading it back to prove it arrived.

The MAVLink mission protocol (https://mavlink.io/en/services/mission.html), client side, as
ArduPilot serves it (``libraries/GCS_MAVLink/MissionItemProtocol.cpp``):

1. wait for a HEARTBEAT from an autopilot; that system and component are the target;
2. MISSION_CLEAR_ALL, wait for its MISSION_ACK;
3. MISSION_COUNT, then answer every MISSION_REQUEST_INT (or legacy MISSION_REQUEST) with the
   MISSION_ITEM_INT of that seq until the vehicle's MISSION_ACK; when nothing comes for
   ``timeout_s`` the COUNT or the last item is sent again, up to ``retries`` times in a row;
4. read the mission back (MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST_INT for each
   seq -> MISSION_ITEM_INT, then our MISSION_ACK) and compare every item with the one sent.

The comparison allows for what autopilots do with an item: ints (command, x, y) must be equal,
float params equal within 1e-4 (relative above 1: they travel as float32), altitudes within a
centimetre (ArduPilot stores whole centimetres, truncated), frames equal up to the ``*_INT``
synonyms (PX4 reads positions back in the ``_INT`` frames), and the frame of an item without a
position is not compared (ArduPilot stores none and reads back 0).  ArduPilot keeps its own home
in slot 0 and overwrites ours, so slot 0's position is not compared; PX4 keeps home outside the
mission, so for a PX4 vehicle slot 0 is not sent at all.

We speak MAVLink 2 from the first byte (ArduPilot and PX4 parse it on every link), as
source system 255, component 190 (MAV_COMP_ID_MISSIONPLANNER), and send a GCS heartbeat at 1 Hz
so routers and ``udpout`` links learn where we are.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from voar.errors import UploadError
from voar.mission.mavlink import PLAIN_FRAME, MissionItemInt, command_name, has_position, mission_items

if TYPE_CHECKING:
    from voar.config import MissionSpec
    from voar.mission.model import Mission

#: ``progress(phase, done, total)``, phase "upload" or "verify".
Progress = Callable[[str, int, int], object]

SOURCE_SYSTEM = 255
SOURCE_COMPONENT = mavlink2.MAV_COMP_ID_MISSIONPLANNER
#: Baud rate of a serial address without one (SiK telemetry radios' default).
DEFAULT_BAUD = 57600
NETWORK_SCHEMES = ("tcp", "tcpin", "udp", "udpin", "udpout")
#: Float params compare within this, relative to the value when it exceeds 1.
PARAM_TOLERANCE = 1e-4
#: Altitudes of positions compare within this: ArduPilot stores truncated centimetres.
ALTITUDE_TOLERANCE_M = 0.0101
AUTOPILOTS = {mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilot", mavlink2.MAV_AUTOPILOT_PX4: "px4"}
HEARTBEAT_PERIOD_S = 1.0
ADDRESS_HELP = "use tcp:HOST:PORT, udp:HOST:PORT (listen), udpout:HOST:PORT or a serial device such as /dev/ttyUSB0,57600"


@dataclass(frozen=True)
class UploadReport:
    """What an upload did."""

    #: Sortie index (0 for ``upload_items`` without one).
    sortie: int
    #: Items in the vehicle's mission after the upload.
    items_sent: int
    #: Every item read back equal to the one sent.
    verified: bool
    seconds: float
    vehicle_sysid: int
    vehicle_compid: int
    #: "ardupilot", "px4" or "other", from the vehicle's heartbeat.
    autopilot: str
    #: Messages sent again because the vehicle did not answer in time.
    resends: int


def upload_sortie(
    mission: Mission,
    spec: MissionSpec,
    sortie_index: int,
    connect: str,
    timeout_s: float = 5.0,
    retries: int = 3,
    heartbeat_timeout_s: float = 30,
    progress: Progress | None = None,
) -> UploadReport:
    """Upload sortie ``sortie_index`` of ``mission`` to the vehicle at ``connect`` and verify it.

    Parameters
    ----------
    mission : voar.mission.model.Mission
    spec : voar.config.MissionSpec
        The ``[mission]`` section the items are built with (autopilot, frame, commands).
    sortie_index : int
        ``SortieMission.index`` (1-based).
    connect : str
        ``tcp:HOST:PORT``, ``udp:HOST:PORT`` / ``udpin:HOST:PORT`` (listen there),
        ``udpout:HOST:PORT`` (send there) or a serial device, ``/dev/ttyUSB0,57600``.
    timeout_s : float
        How long to wait for each answer before sending again.
    retries : int
        Resends in a row before giving up.
    heartbeat_timeout_s : float
        How long to wait for the vehicle's first heartbeat.
    progress : callable(phase, done, total) or None
        Called with phase "upload" or "verify" after each item.

    Raises ``MissionError`` when the spec cannot be flown and ``UploadError`` when the vehicle
    cannot be reached, refuses the mission or reads it back different.
    """
    items = mission_items(mission, mission.sortie(sortie_index), spec)
    return upload_items(
        items,
        connect,
        autopilot=spec.autopilot,
        sortie=sortie_index,
        timeout_s=timeout_s,
        retries=retries,
        heartbeat_timeout_s=heartbeat_timeout_s,
        progress=progress,
    )


def upload_items(
    items: list[MissionItemInt],
    connect: str,
    autopilot: str | None = None,
    sortie: int = 0,
    timeout_s: float = 5.0,
    retries: int = 3,
    heartbeat_timeout_s: float = 30,
    progress: Progress | None = None,
) -> UploadReport:
    """Upload MISSION_ITEM_INT ``items`` (seq 0 = home, as ``mission_items`` builds them) and verify them.

    ``autopilot`` ("ardupilot" or "px4"), when given, must match the vehicle's heartbeat.  The
    other parameters are those of ``upload_sortie``.
    """
    start = time.monotonic()
    link = _Link.open(connect)
    try:
        vehicle = link.wait_heartbeat(heartbeat_timeout_s)
        if autopilot is not None and vehicle.autopilot in AUTOPILOTS.values() and vehicle.autopilot != autopilot:
            raise UploadError(
                f"The vehicle at {connect} runs {vehicle.autopilot}, but the mission was written for {autopilot}: "
                f'set mission.autopilot = "{vehicle.autopilot}" and export the mission again.'
            )
        if vehicle.autopilot == "px4":
            items = [_renumbered(msg, seq) for seq, msg in enumerate(items[1:])]
        resends = _send_mission(link, items, timeout_s, retries, progress)
        resends += _verify_mission(link, items, vehicle.autopilot != "px4", timeout_s, retries, progress)
    finally:
        link.close()
    return UploadReport(
        sortie=sortie,
        items_sent=len(items),
        verified=True,
        seconds=time.monotonic() - start,
        vehicle_sysid=vehicle.sysid,
        vehicle_compid=vehicle.compid,
        autopilot=vehicle.autopilot,
        resends=resends,
    )


def parse_address(connect: str) -> tuple[str, int]:
    """The pymavlink device string and baud rate of a VOAR MAVLink address."""
    address = connect.strip()
    scheme, sep, rest = address.partition(":")
    if sep and scheme.lower() in NETWORK_SCHEMES:
        host, _, port = rest.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise UploadError(f"The MAVLink address {connect!r} needs a host and a port number: {ADDRESS_HELP}.")
        return f"{scheme.lower()}:{host}:{port}", DEFAULT_BAUD
    device, _, baud = address.partition(",")
    serial_like = device.startswith("/dev/") or device.upper().startswith("COM") or device.startswith("\\\\.\\")
    if not serial_like or (baud and not baud.isdigit()):
        raise UploadError(f"{connect!r} is not a MAVLink address: {ADDRESS_HELP}.")
    return device, int(baud) if baud else DEFAULT_BAUD


@dataclass(frozen=True)
class _Vehicle:
    sysid: int
    compid: int
    autopilot: str


class _Link:
    """A pymavlink connection to one vehicle: filtered receive, our heartbeat, errors as UploadError."""

    def __init__(self, conn: Any, address: str) -> None:
        self.conn = conn
        self.mav = conn.mav
        self.address = address
        self.sysid: int | None = None
        self.compid: int | None = None
        self._last_heartbeat = -math.inf

    @classmethod
    def open(cls, address: str) -> _Link:
        device, baud = parse_address(address)
        try:
            # retries=0: one TCP connect attempt (pymavlink would print and sleep between more).
            conn = mavutil.mavlink_connection(
                device, baud=baud, source_system=SOURCE_SYSTEM, source_component=SOURCE_COMPONENT, retries=0, autoreconnect=False
            )
        except ImportError as exc:
            raise UploadError(f"Opening the serial port {device} needs the pyserial package: pip install pyserial.") from exc
        except (OSError, ValueError) as exc:
            raise UploadError(
                f"Cannot open the MAVLink connection {address} ({exc}): check the address and that the "
                "vehicle or simulator is up and listening there."
            ) from exc
        link = cls(conn, address)
        link._speak_mavlink2()
        if isinstance(conn, mavutil.mavtcp):
            # pymavlink prints to stdout and keeps polling a closed TCP socket; stop instead.
            conn.handle_eof = conn.handle_disconnect = link._closed
        return link

    def _speak_mavlink2(self) -> None:
        # A MAVLink 2 encoder of this connection's own: pymavlink would otherwise start in
        # MAVLink 1 and switch every connection of the process over through an environment variable.
        mav = mavlink2.MAVLink(self.conn, srcSystem=SOURCE_SYSTEM, srcComponent=SOURCE_COMPONENT)
        mav.robust_parsing = True
        self.conn.mav = self.mav = mav
        self.conn.WIRE_PROTOCOL_VERSION = "2.0"

    def _closed(self) -> None:
        raise UploadError(
            f"The vehicle at {self.address} closed the connection: check that no other program holds that port and try again."
        )

    def close(self) -> None:
        try:
            self.conn.close()
        except OSError:
            pass  # already gone: nothing left to release

    def wait_heartbeat(self, timeout_s: float) -> _Vehicle:
        deadline = time.monotonic() + timeout_s
        while True:
            msg = self.recv(["HEARTBEAT"], deadline - time.monotonic())
            if msg is None:
                raise UploadError(
                    f"No MAVLink heartbeat from a vehicle at {self.address} within {timeout_s:g} s: check the address "
                    "(and the baud rate of a serial port) and that the autopilot is powered and sending MAVLink there."
                )
            if msg.autopilot != mavlink2.MAV_AUTOPILOT_INVALID and msg.type != mavlink2.MAV_TYPE_GCS:
                sysid, compid = int(msg.get_srcSystem()), int(msg.get_srcComponent())
                self.sysid, self.compid = sysid, compid
                return _Vehicle(sysid, compid, AUTOPILOTS.get(msg.autopilot, "other"))

    def recv(self, types: list[str], timeout_s: float) -> Any:
        """The next message of ``types`` from the vehicle to us, or None after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            self._heartbeat_if_due()
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            try:
                msg = self.conn.recv_match(type=types, blocking=True, timeout=min(left, 0.25))
            except OSError as exc:
                raise UploadError(f"The MAVLink connection {self.address} failed ({exc}): check the link and try again.") from exc
            if msg is not None and self._for_us(msg):
                return msg

    def _for_us(self, msg: Any) -> bool:
        if self.sysid is not None and (msg.get_srcSystem(), msg.get_srcComponent()) != (self.sysid, self.compid):
            return False
        if getattr(msg, "target_system", 0) not in (0, SOURCE_SYSTEM):
            return False
        if getattr(msg, "target_component", 0) not in (0, SOURCE_COMPONENT):
            return False
        return getattr(msg, "mission_type", 0) == mavlink2.MAV_MISSION_TYPE_MISSION

    def _heartbeat_if_due(self) -> None:
        now = time.monotonic()
        if now - self._last_heartbeat >= HEARTBEAT_PERIOD_S:
            self.mav.heartbeat_send(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, mavlink2.MAV_STATE_ACTIVE)
            self._last_heartbeat = now

    def send_item(self, msg: MissionItemInt) -> None:
        self.mav.mission_item_int_send(
            self.sysid,
            self.compid,
            msg.seq,
            msg.frame,
            msg.command,
            msg.current,
            msg.autocontinue,
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            msg.x,
            msg.y,
            msg.z,
            mavlink2.MAV_MISSION_TYPE_MISSION,
        )


def _send_mission(link: _Link, items: list[MissionItemInt], timeout_s: float, retries: int, progress: Progress | None) -> int:
    """Clear, then upload ``items``; returns the number of resends."""
    resends = _clear(link, timeout_s, retries)
    count = len(items)
    link.mav.mission_count_send(link.sysid, link.compid, count, mavlink2.MAV_MISSION_TYPE_MISSION)
    pending = None  # seq of the last item sent; None while only the COUNT is out
    highest = -1
    misses = 0
    while True:
        msg = link.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], timeout_s)
        if msg is None:
            misses += 1
            if misses > retries:
                what = "the item count" if pending is None else f"item {pending}"
                raise UploadError(
                    f"The vehicle at {link.address} stopped answering after {what} of the upload "
                    f"({retries} resends, {timeout_s:g} s apart): check the link and that no other program is uploading."
                )
            resends += 1
            if pending is None:
                link.mav.mission_count_send(link.sysid, link.compid, count, mavlink2.MAV_MISSION_TYPE_MISSION)
            else:
                link.send_item(items[pending])
            continue
        misses = 0
        if msg.get_type() == "MISSION_ACK":
            if msg.type == mavlink2.MAV_MISSION_ACCEPTED:
                if highest == count - 1:
                    return resends
                continue  # a late ACK of the clear, not of this transfer
            if msg.type == mavlink2.MAV_MISSION_INVALID_SEQUENCE:
                continue  # it got an item twice (a resend crossed its request) and waits for the next
            raise UploadError(_refusal(link, msg.type, items, pending))
        if msg.seq < count:
            link.send_item(items[msg.seq])
            pending = msg.seq
            highest = max(highest, msg.seq)
            if progress is not None:
                progress("upload", highest + 1, count)


def _clear(link: _Link, timeout_s: float, retries: int) -> int:
    for attempt in range(retries + 1):
        link.mav.mission_clear_all_send(link.sysid, link.compid, mavlink2.MAV_MISSION_TYPE_MISSION)
        msg = link.recv(["MISSION_ACK"], timeout_s)
        if msg is None:
            continue
        if msg.type == mavlink2.MAV_MISSION_ACCEPTED:
            return attempt
        raise UploadError(
            f"The vehicle at {link.address} refused to clear its mission with {_result_name(msg.type)}: "
            "land and disarm it, make sure no other program is uploading, and try again."
        )
    raise UploadError(
        f"The vehicle at {link.address} did not acknowledge MISSION_CLEAR_ALL in {retries + 1} tries of {timeout_s:g} s: "
        "check that the link carries MAVLink both ways."
    )


def _verify_mission(
    link: _Link, items: list[MissionItemInt], home_in_slot0: bool, timeout_s: float, retries: int, progress: Progress | None
) -> int:
    """Read the mission back and compare it with ``items``; returns the number of resends."""
    count_msg, resends = _ask(
        link,
        lambda: link.mav.mission_request_list_send(link.sysid, link.compid, mavlink2.MAV_MISSION_TYPE_MISSION),
        "MISSION_COUNT",
        timeout_s,
        retries,
        "the mission count",
    )
    if count_msg.count != len(items):
        raise UploadError(
            f"The vehicle at {link.address} holds {count_msg.count} mission items after the upload, "
            f"not the {len(items)} sent: upload again."
        )
    for seq, sent in enumerate(items):
        got, more = _ask(
            link,
            lambda seq=seq: link.mav.mission_request_int_send(link.sysid, link.compid, seq, mavlink2.MAV_MISSION_TYPE_MISSION),
            "MISSION_ITEM_INT",
            timeout_s,
            retries,
            f"item {seq}",
            seq=seq,
        )
        resends += more
        difference = _difference(sent, got, compare_position=not (home_in_slot0 and seq == 0))
        if difference is not None:
            raise UploadError(
                f"Item {seq} ({command_name(sent.command)}) read back from the vehicle at {link.address} differs from "
                f"the one sent ({difference}): upload again, and if it persists the firmware does not keep this command as written."
            )
        if progress is not None:
            progress("verify", seq + 1, len(items))
    link.mav.mission_ack_send(link.sysid, link.compid, mavlink2.MAV_MISSION_ACCEPTED, mavlink2.MAV_MISSION_TYPE_MISSION)
    return resends


def _ask(
    link: _Link, send: Callable[..., object], answer: str, timeout_s: float, retries: int, what: str, seq: int | None = None
) -> tuple[Any, int]:
    """Send a request until its ``answer`` message comes; returns (message, resends)."""
    for attempt in range(retries + 1):
        send()
        deadline = time.monotonic() + timeout_s
        while (msg := link.recv([answer, "MISSION_ACK"], deadline - time.monotonic())) is not None:
            if msg.get_type() == "MISSION_ACK":
                if msg.type != mavlink2.MAV_MISSION_ACCEPTED:
                    raise UploadError(
                        f"The vehicle at {link.address} refused to send {what} of its mission back with "
                        f"{_result_name(msg.type)}: wait until no other program is using it and try again."
                    )
            elif seq is None or msg.seq == seq:
                return msg, attempt
    raise UploadError(
        f"The vehicle at {link.address} did not send back {what} of its mission in {retries + 1} tries of {timeout_s:g} s: "
        "check the link and try again."
    )


def _difference(sent: MissionItemInt, got: MissionItemInt, compare_position: bool) -> str | None:
    """How ``got`` differs from ``sent`` beyond what storing it may change, or None."""
    if got.command != sent.command:
        return f"command {command_name(got.command)} instead of {command_name(sent.command)}"
    if has_position(sent) and PLAIN_FRAME.get(got.frame, got.frame) != PLAIN_FRAME.get(sent.frame, sent.frame):
        return f"frame {got.frame} instead of {sent.frame}"
    for name in ("param1", "param2", "param3", "param4"):
        if not _close(getattr(sent, name), getattr(got, name), PARAM_TOLERANCE):
            return f"{name} {getattr(got, name):g} instead of {getattr(sent, name):g}"
    if not compare_position:
        return None
    for name in ("x", "y"):
        if getattr(got, name) != getattr(sent, name):
            return f"{name} {getattr(got, name)} instead of {getattr(sent, name)}"
    if has_position(sent):
        ok = abs(got.z - sent.z) <= ALTITUDE_TOLERANCE_M
    else:
        ok = _close(sent.z, got.z, PARAM_TOLERANCE)
    return None if ok else f"z {got.z:g} instead of {sent.z:g}"


def _close(a: float, b: float, tolerance: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= tolerance * max(1.0, abs(a))


def _refusal(link: _Link, result: int, items: list[MissionItemInt], pending: int | None) -> str:
    if pending is None:
        where = f"its {len(items)} items"
    else:
        where = f"item {pending} ({command_name(items[pending].command)})"
    return (
        f"The vehicle at {link.address} refused the mission at {where} with {_result_name(result)}: check that "
        "mission.autopilot, mission.frame, mission.gimbal_command and mission.camera_command suit this aircraft and its firmware."
    )


def _result_name(result: int) -> str:
    entry = mavlink2.enums["MAV_MISSION_RESULT"].get(result)
    if entry is None:
        return f"MAV_MISSION_RESULT {result}"
    return f"{entry.name} ({entry.description.rstrip('.')})"


def _renumbered(msg: MissionItemInt, seq: int) -> MissionItemInt:
    return MissionItemInt(
        0,
        0,
        seq,
        msg.frame,
        msg.command,
        1 if seq == 0 else 0,
        msg.autocontinue,
        msg.param1,
        msg.param2,
        msg.param3,
        msg.param4,
        msg.x,
        msg.y,
        msg.z,
        msg.mission_type,
    )
