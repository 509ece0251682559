"""The command table: MAV_CMD -> handler, as ArduPilot's ``handle_command_xxx``.

COMMAND_LONG and COMMAND_INT arrive as one :class:`CommandArgs` (param1..param7; for COMMAND_INT,
x and y in degrees E7 become degrees, INT32_MAX "not set" becomes NaN, and the frame is kept).
A handler returns a :class:`Reply`: the MAV_RESULT, a text for STATUSTEXT, and messages to send
after the ACK. A command without a handler is UNSUPPORTED; a handler that raises is FAILED and
reported, and the vehicle flies on. Every handler validates its numbers first (NaN only where
MAVLink gives it a meaning).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from autopilot.dialect import vtol_formation as m
from autopilot.flight.commander import FORCE_DISARM_MAGIC

from . import streams
from .px4_modes import mode_from_px4

VehicleView = Any  # autopilot.vehicle.Vehicle
INT32_MAX = 0x7FFFFFFF
MAX_RANGE_M = 10000.0  # a target further than this from home is refused
MAX_ALT_M = 1000.0  # above home
RELATIVE_FRAMES = (m.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)


@dataclass(frozen=True)
class CommandArgs:
    command: int
    p: tuple[float, ...]  # param1..param7 (index 0..6); lat/lon in degrees for COMMAND_INT
    is_int: bool = False
    frame: int = m.MAV_FRAME_GLOBAL


@dataclass
class Reply:
    result: int
    text: str = ""
    then: list = field(default_factory=list)


def accepted(ok_text: tuple[bool, str]) -> Reply:
    ok, text = ok_text
    return Reply(m.MAV_RESULT_ACCEPTED if ok else m.MAV_RESULT_TEMPORARILY_REJECTED, text)


Handler = Callable[[VehicleView, CommandArgs, Any], Reply]
COMMANDS: dict[int, Handler] = {}


def command(*ids: int) -> Callable[[Handler], Handler]:
    def register(fn: Handler) -> Handler:
        for i in ids:
            COMMANDS[i] = fn
        return fn

    return register


def args_of(msg) -> CommandArgs:
    """COMMAND_LONG / COMMAND_INT -> CommandArgs."""
    if msg.get_type() == "COMMAND_INT":
        lat = math.nan if msg.x == INT32_MAX else msg.x / 1e7
        lon = math.nan if msg.y == INT32_MAX else msg.y / 1e7
        return CommandArgs(msg.command, (msg.param1, msg.param2, msg.param3, msg.param4, lat, lon, msg.z), True,
                           msg.frame)
    return CommandArgs(msg.command, (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                                     msg.param7))


def dispatch(v: VehicleView, msg, link) -> Reply:
    """Run the command's handler; UNSUPPORTED without one, FAILED (with the reason) if it raises."""
    args = args_of(msg)
    handler = COMMANDS.get(args.command)
    if handler is None:
        return Reply(m.MAV_RESULT_UNSUPPORTED)
    try:
        return handler(v, args, link)
    except Exception as e:  # a command must never stop the vehicle
        return Reply(m.MAV_RESULT_FAILED, f"command {args.command} failed: {e}")


def _finite(*vals: float) -> bool:
    return all(math.isfinite(x) for x in vals)


def altitude_above_home(v: VehicleView, alt: float, frame: int, is_int: bool) -> float:
    """A command's altitude (AMSL, or above home in a relative frame of COMMAND_INT) -> metres above home."""
    if is_int and frame in RELATIVE_FRAMES:
        return alt
    return alt - v.home.alt_m


# ------------------------------------------------------------------------------------ handlers
@command(m.MAV_CMD_COMPONENT_ARM_DISARM)
def handle_arm_disarm(v: VehicleView, a: CommandArgs, link) -> Reply:
    if not math.isfinite(a.p[0]) or a.p[0] not in (0.0, 1.0):
        return Reply(m.MAV_RESULT_DENIED, "arm: param1 must be 0 or 1")
    if a.p[0] == 1.0:
        return accepted(v.commander.arm())
    return accepted(v.commander.disarm(force=a.p[1] == FORCE_DISARM_MAGIC))


@command(m.MAV_CMD_NAV_TAKEOFF)
def handle_takeoff(v: VehicleView, a: CommandArgs, link) -> Reply:
    alt_cmd = a.p[6]
    if math.isnan(alt_cmd):
        alt = v.params["MIS_TAKEOFF_ALT"]
    elif not math.isfinite(alt_cmd):
        return Reply(m.MAV_RESULT_DENIED, "takeoff: altitude not finite")
    elif not (a.is_int and a.frame in RELATIVE_FRAMES) and alt_cmd < v.home.alt_m:
        alt = alt_cmd  # below home as AMSL: a height above home, as ArduPilot/MAVProxy send it
    else:
        alt = altitude_above_home(v, alt_cmd, a.frame, a.is_int)
    if not (0.5 <= alt <= MAX_ALT_M):
        return Reply(m.MAV_RESULT_DENIED, f"takeoff: altitude {alt:.1f} m out of range")
    return accepted(v.commander.takeoff(alt))


@command(m.MAV_CMD_NAV_LAND)
def handle_land(v: VehicleView, a: CommandArgs, link) -> Reply:
    return accepted(v.commander.land())


@command(m.MAV_CMD_NAV_RETURN_TO_LAUNCH)
def handle_rtl(v: VehicleView, a: CommandArgs, link) -> Reply:
    return accepted(v.commander.rtl())


@command(m.MAV_CMD_DO_SET_MODE)
def handle_set_mode(v: VehicleView, a: CommandArgs, link) -> Reply:
    if not _finite(*a.p[:3]):
        return Reply(m.MAV_RESULT_DENIED, "set mode: non-finite parameter")
    mode = mode_from_px4(int(a.p[1]), int(a.p[2]))
    if mode is None:
        return Reply(m.MAV_RESULT_DENIED, f"mode {int(a.p[1])}/{int(a.p[2])} not supported")
    return accepted(v.commander.request_mode(mode))


@command(m.MAV_CMD_DO_REPOSITION)
def handle_reposition(v: VehicleView, a: CommandArgs, link) -> Reply:
    """Go to lat/lon/alt and hold there; a NaN (COMMAND_INT: INT32_MAX) field keeps the current
    value, as PX4 reads it: all NaN is QGroundControl's Pause, NaN lat/lon its Change Altitude."""
    lat, lon, alt = a.p[4], a.p[5], a.p[6]
    if any(math.isinf(x) for x in (lat, lon, alt)) or (math.isnan(lat) != math.isnan(lon)):
        return Reply(m.MAV_RESULT_DENIED, "reposition: position not finite")
    if not math.isnan(lat) and (abs(lat) > 90 or abs(lon) > 180):
        return Reply(m.MAV_RESULT_DENIED, "reposition: latitude/longitude out of range")
    here = v.commander.stop_point()  # holding from the braked point keeps the entry smooth
    n, e = (float(here[0]), float(here[1])) if math.isnan(lat) else v.home.to_ned(lat, lon, v.home.alt_m)[:2]
    d = float(v.x[2]) if math.isnan(alt) else -altitude_above_home(v, alt, a.frame, a.is_int)
    if math.hypot(n, e) > MAX_RANGE_M or not (-MAX_ALT_M < d < 0.5):
        return Reply(m.MAV_RESULT_DENIED, "reposition: target out of range")
    target = np.array([n, e, d])
    why = v.fence_breach(target) if v.params["GF_ACTION"] > 1 else None  # PX4: when the fence acts
    if why is not None:
        return Reply(m.MAV_RESULT_DENIED, f"reposition outside the geofence: {why}")
    return accepted(v.commander.goto(target))


@command(m.MAV_CMD_DO_CHANGE_SPEED)
def handle_change_speed(v: VehicleView, a: CommandArgs, link) -> Reply:
    """param1 speed type (0 air, 1 ground: horizontal; 2 climb, 3 descent), param2 speed (m/s,
    -1 = no change), up to the MPC_* limits; outside missions too (MAVSDK's set_current_speed)."""
    kind, speed = a.p[0], a.p[1]
    if not _finite(kind, speed) or int(kind) not in (0, 1, 2, 3):
        return Reply(m.MAV_RESULT_DENIED, "change speed: bad speed type or speed")
    if speed == -1:
        return Reply(m.MAV_RESULT_ACCEPTED)
    if speed <= 0:
        return Reply(m.MAV_RESULT_DENIED, f"change speed: {speed:g} m/s")
    ok, text = v.set_speed(int(kind), float(speed))
    return Reply(m.MAV_RESULT_ACCEPTED if ok else m.MAV_RESULT_DENIED, text)


@command(m.MAV_CMD_MISSION_START)
def handle_mission_start(v: VehicleView, a: CommandArgs, link) -> Reply:
    first = a.p[0]
    if math.isfinite(first) and 0 < first < len(v.mission.items):
        v.mission.current = int(first)
        v.sync_mission(force=True)
    return accepted(v.commander.start_mission())


@command(m.MAV_CMD_DO_SET_MISSION_CURRENT)
def handle_set_mission_current(v: VehicleView, a: CommandArgs, link) -> Reply:
    seq = int(a.p[0]) if math.isfinite(a.p[0]) else -1
    if not (0 <= seq < len(v.mission.items)):
        return Reply(m.MAV_RESULT_DENIED, f"no mission item {seq}")
    v.mission.current = seq
    v.sync_mission(force=True)
    return Reply(m.MAV_RESULT_ACCEPTED)


@command(m.MAV_CMD_SET_MESSAGE_INTERVAL)
def handle_message_interval(v: VehicleView, a: CommandArgs, link) -> Reply:
    msg_id, interval_us = a.p[0], a.p[1]
    if not _finite(msg_id, interval_us) or int(msg_id) not in m.mavlink_map:
        return Reply(m.MAV_RESULT_DENIED)
    mid = int(msg_id)
    if mid == m.MAVLINK_MSG_ID_HEARTBEAT and (interval_us < 0 or interval_us > 1e6):
        # every peer's link supervision depends on it: at least 1 Hz, never off
        return Reply(m.MAV_RESULT_DENIED, "the heartbeat cannot be slower than 1 Hz or off")
    if interval_us == 0:
        link.intervals_s.pop(mid, None)
    elif interval_us < 0:
        link.intervals_s[mid] = -1.0
    else:
        link.intervals_s[mid] = max(interval_us * 1e-6, 1.0 / 250.0)
    v.streams.reschedule()
    return Reply(m.MAV_RESULT_ACCEPTED)


@command(m.MAV_CMD_GET_MESSAGE_INTERVAL)
def handle_get_message_interval(v: VehicleView, a: CommandArgs, link) -> Reply:
    """The legacy form of REQUEST_MESSAGE(MESSAGE_INTERVAL): always answered, as PX4 does."""
    return Reply(m.MAV_RESULT_ACCEPTED, then=[v.server.message_interval(link, a.p[0])])


@command(m.MAV_CMD_REQUEST_MESSAGE)
def handle_request_message(v: VehicleView, a: CommandArgs, link) -> Reply:
    mid = int(a.p[0]) if math.isfinite(a.p[0]) else -1
    out = v.server.reply_message(link, mid, a.p[1:]) if mid >= 0 else None
    if out is None:
        return Reply(m.MAV_RESULT_DENIED)
    return Reply(m.MAV_RESULT_ACCEPTED, then=out if isinstance(out, list) else [out])


@command(m.MAV_CMD_REQUEST_PROTOCOL_VERSION)
def handle_request_protocol_version(v: VehicleView, a: CommandArgs, link) -> Reply:
    return Reply(m.MAV_RESULT_ACCEPTED, then=[streams.encode(v, link.mav, m.MAVLINK_MSG_ID_PROTOCOL_VERSION)])


@command(m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES)
def handle_request_capabilities(v: VehicleView, a: CommandArgs, link) -> Reply:
    return Reply(m.MAV_RESULT_ACCEPTED, then=[streams.encode(v, link.mav, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION)])
