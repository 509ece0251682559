"""Telemetry streams: one small encoder per message, a default rate per link, and the scheduler.

As PX4's ``src/modules/mavlink/streams/``: each stream turns the vehicle's state into one MAVLink
message. The ground-station link streams at PX4's "normal" MAVLink mode rates (QGroundControl,
MAVProxy on 14550), the API link at the "onboard" rates (MAVSDK on 14540+N), as PX4 SITL configures
its two links; LOCAL_POSITION_NED is 10 Hz on both (PX4: 1 Hz) so that ``gcs watch``/``record``
see the formation, ACTUATOR_OUTPUT_STATUS 10 Hz for ``gcs plot``. SET_MESSAGE_INTERVAL changes
either link. An interval of 0 means TEL_RATE_HZ, < 0 off (requestable by REQUEST_MESSAGE).

An encoder reads the vehicle through the attributes named in :class:`VehicleView` and returns a
message or None (nothing to say); it never sends.
"""

from __future__ import annotations

import importlib.metadata
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from autopilot.control.quaternion import euler_from_quat
from autopilot.dialect import vtol_formation as m
from autopilot.flight.modes import Mode

from . import px4_modes
from .px4_modes import px4_custom_mode

VehicleView = Any  # autopilot.vehicle.Vehicle: x, modes, home, params, plant, links, sim_t, rigid_body, ...
Encoder = Callable[[VehicleView, m.MAVLink], "m.MAVLink_message | None"]

SENSORS_BITS = (
    m.MAV_SYS_STATUS_SENSOR_3D_GYRO | m.MAV_SYS_STATUS_SENSOR_3D_ACCEL | m.MAV_SYS_STATUS_SENSOR_3D_MAG
    | m.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | m.MAV_SYS_STATUS_SENSOR_GPS
    | m.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | m.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | m.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | m.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | m.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
)
CAPABILITIES = (
    m.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | m.MAV_PROTOCOL_CAPABILITY_MISSION_INT | m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE | m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | m.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | m.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | m.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY | m.MAV_PROTOCOL_CAPABILITY_FTP
)
# The PX4 release whose MAVLink interface this vehicle follows (modes, parameters, missions, commands):
# QGroundControl checks flight_sw_version against PX4's (>= 1.4.1) and MAVSDK picks its PX4 code paths
PX4_INTERFACE_VERSION = (1, 15, 0)


def _project_version() -> tuple[int, int, int]:
    try:
        parts = importlib.metadata.version("vtol-formation-sitl").split(".")
        return tuple(int("".join(c for c in x if c.isdigit()) or 0) for x in (parts + ["0", "0"])[:3])
    except importlib.metadata.PackageNotFoundError:  # a source tree that is not installed
        return (0, 0, 0)


PROJECT_VERSION = _project_version()  # in AUTOPILOT_VERSION's custom version (QGC: "Custom Fw. Ver.")


@dataclass(frozen=True)
class Stream:
    """One message: its encoder and default intervals (s) on the API (onboard) and GCS (normal) links."""

    msg_id: int
    onboard_s: float
    normal_s: float
    encode: Encoder


STREAMS: dict[int, Stream] = {}


def stream(msg_id: int, onboard_s: float = -1.0, normal_s: float | None = None) -> Callable[[Encoder], Encoder]:
    """Register an encoder (``normal_s`` defaults to ``onboard_s``)."""

    def register(fn: Encoder) -> Encoder:
        STREAMS[msg_id] = Stream(msg_id, onboard_s, onboard_s if normal_s is None else normal_s, fn)
        return fn

    return register


def encode(v: VehicleView, mav: m.MAVLink, msg_id: int) -> m.MAVLink_message | None:
    """The message ``msg_id`` for the vehicle's current state (None: not one of ours, or nothing to say)."""
    s = STREAMS.get(msg_id)
    return None if s is None else s.encode(v, mav)


def time_boot_ms(v: VehicleView) -> int:
    return int(v.sim_t * 1000) & 0xFFFFFFFF


@stream(m.MAVLINK_MSG_ID_HEARTBEAT, 1.0)
def heartbeat(v: VehicleView, mav: m.MAVLink):
    fm = v.modes
    base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m.MAV_MODE_FLAG_AUTO_ENABLED | m.MAV_MODE_FLAG_GUIDED_ENABLED
    base |= m.MAV_MODE_FLAG_STABILIZE_ENABLED
    if fm.armed:
        base |= m.MAV_MODE_FLAG_SAFETY_ARMED
    state = m.MAV_STATE_ACTIVE if fm.armed else m.MAV_STATE_BOOT if v.initialising else m.MAV_STATE_STANDBY
    kind = m.MAV_TYPE_SPACECRAFT_ORBITER if v.rigid_body else m.MAV_TYPE_QUADROTOR
    return mav.heartbeat_encode(kind, m.MAV_AUTOPILOT_PX4, base, px4_custom_mode(fm.mode), state)


@stream(m.MAVLINK_MSG_ID_SYS_STATUS, 0.5, 1.0)
def sys_status(v: VehicleView, mav: m.MAVLink):
    ok, _ = v.pre_arm_ok()
    # GEOFENCE healthy (no breach) although no fence is present yet: MAVProxy's fence module starts
    # from "healthy" and says "fence breach" on the first SYS_STATUS without the bit
    health = SENSORS_BITS | m.MAV_SYS_STATUS_GEOFENCE | (m.MAV_SYS_STATUS_PREARM_CHECK if ok else 0)
    volts, amps, pct = v.battery_state()
    load = int(min(1000, 1000 * v.load_fraction()))
    bad = sum(ln.stats.rx_bad + ln.stats.rx_unknown for ln in v.links)
    present = SENSORS_BITS | m.MAV_SYS_STATUS_PREARM_CHECK
    return mav.sys_status_encode(present, present, health, load, int(volts * 1000), int(amps * 100), pct, 0,
                                 min(bad, 65535), min(v.stats.slips, 65535), 0, 0, 0)


@stream(m.MAVLINK_MSG_ID_ATTITUDE, 0.0, 1.0 / 15.0)
def attitude(v: VehicleView, mav: m.MAVLink):
    x = v.x
    r, p, y = euler_from_quat(x[6:10])
    return mav.attitude_encode(time_boot_ms(v), r, p, y, x[10], x[11], x[12])


@stream(m.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, 0.0, 0.1)
def attitude_quaternion(v: VehicleView, mav: m.MAVLink):
    x = v.x
    q = x[6:10]  # xyzw (document order) -> MAVLink's w, x, y, z
    return mav.attitude_quaternion_encode(time_boot_ms(v), q[3], q[0], q[1], q[2], x[10], x[11], x[12])


@stream(m.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 0.0, 0.1)
def local_position_ned(v: VehicleView, mav: m.MAVLink):
    return mav.local_position_ned_encode(time_boot_ms(v), *v.x[0:6])


@stream(m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 0.0, 0.2)
def global_position_int(v: VehicleView, mav: m.MAVLink):
    x = v.x
    lat, lon, alt = v.home.to_geodetic(*x[0:3])
    hdg = math.degrees(euler_from_quat(x[6:10])[2]) % 360.0
    return mav.global_position_int_encode(time_boot_ms(v), int(round(lat * 1e7)), int(round(lon * 1e7)),
                                          int(round(alt * 1000)), int(round(-x[2] * 1000)), int(round(x[3] * 100)),
                                          int(round(x[4] * 100)), int(round(x[5] * 100)),
                                          int(round(hdg * 100)) % 36000)


@stream(m.MAVLINK_MSG_ID_GPS_RAW_INT, 0.2, 1.0)
def gps_raw_int(v: VehicleView, mav: m.MAVLink):
    x = v.x
    lat, lon, alt = v.home.to_geodetic(*x[0:3])
    vg = math.hypot(x[3], x[4])
    cog = math.degrees(math.atan2(x[4], x[3])) % 360.0
    return mav.gps_raw_int_encode(int(v.sim_t * 1e6), m.GPS_FIX_TYPE_3D_FIX, int(round(lat * 1e7)),
                                  int(round(lon * 1e7)), int(round(alt * 1000)), 80, 120, int(round(vg * 100)),
                                  int(round(cog * 100)), 12)


@stream(m.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 0.2, 1.0)
def extended_sys_state(v: VehicleView, mav: m.MAVLink):
    fm = v.modes
    if fm.landed:
        ls = m.MAV_LANDED_STATE_ON_GROUND
    elif fm.mode == Mode.TAKEOFF:
        ls = m.MAV_LANDED_STATE_TAKEOFF
    elif fm.mode == Mode.LAND or (fm.mode == Mode.RTL and fm.rtl_phase == 2):
        ls = m.MAV_LANDED_STATE_LANDING
    else:
        ls = m.MAV_LANDED_STATE_IN_AIR
    return mav.extended_sys_state_encode(m.MAV_VTOL_STATE_UNDEFINED, ls)


@stream(m.MAVLINK_MSG_ID_VFR_HUD, 0.1, 0.25)
def vfr_hud(v: VehicleView, mav: m.MAVLink):
    x = v.x
    _lat, _lon, alt = v.home.to_geodetic(*x[0:3])
    hdg = int(math.degrees(euler_from_quat(x[6:10])[2]) % 360.0)
    # throttle: the rotors' commanded thrust over their full thrust (0 disarmed, as PX4); airspeed:
    # no airspeed sensor, so the estimate's speed (PX4's ground-minus-wind source with no wind estimate)
    full = 4.0 * v.plant.airframe.rotor_max_n
    thr = int(min(100, max(0, round(100 * float(v.rotor_outputs_n().sum()) / full)))) if v.modes.armed else 0
    return mav.vfr_hud_encode(float(np.linalg.norm(x[3:6])), math.hypot(x[3], x[4]), hdg, thr, alt, -x[5])


@stream(m.MAVLINK_MSG_ID_BATTERY_STATUS, 1.0, 2.0)
def battery_status(v: VehicleView, mav: m.MAVLink):
    volts, amps, pct = v.battery_state()
    cells = [int(volts * 1000)] + [65535] * 9
    return mav.battery_status_encode(0, m.MAV_BATTERY_FUNCTION_ALL, m.MAV_BATTERY_TYPE_LIPO, 32767, cells,
                                     int(amps * 100), int(v.battery_used_mah), -1, pct)


@stream(m.MAVLINK_MSG_ID_HOME_POSITION, 2.0)
def home_position(v: VehicleView, mav: m.MAVLink):
    # where RTL returns (a swarm member's spawn point) in the swarm's common local frame
    hn = v.modes.home_ned_m
    lat, lon, alt = v.home.to_geodetic(*hn)
    return mav.home_position_encode(int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
                                    float(hn[0]), float(hn[1]), float(hn[2]), [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                    int(max(v.sim_t, 0.0) * 1e6))


@stream(m.MAVLINK_MSG_ID_MISSION_CURRENT, 1.0)
def mission_current(v: VehicleView, mav: m.MAVLink):
    """The current item, the item count, the mission state and whether MISSION runs it; once the
    last item is done, seq == total (as PX4 reports it, and MAVSDK's mission_progress reads it)."""
    fm = v.modes
    total = len(v.mission.items)
    if total == 0:
        return mav.mission_current_encode(0, 0xFFFF, m.MISSION_STATE_NO_MISSION, 0)
    in_mission = fm.mode == Mode.MISSION
    if fm.mission_finished:
        return mav.mission_current_encode(total, total, m.MISSION_STATE_COMPLETE, 1 if in_mission else 2)
    if in_mission:
        state = m.MISSION_STATE_ACTIVE
    else:
        state = m.MISSION_STATE_PAUSED if fm.mission_started else m.MISSION_STATE_NOT_STARTED
    return mav.mission_current_encode(v.mission.current, total, state, 1 if in_mission else 2)


@stream(m.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, 1.0)
def bus_latency(v: VehicleView, mav: m.MAVLink):
    """In a swarm: the formation bus's one-way transport latency over the last 500 samples, p99 (ms)."""
    if v.member.bus is None:
        return None
    lat = v.member.bus.latency_percentiles(recent=500)
    if not lat:
        return None
    return mav.named_value_float_encode(time_boot_ms(v), b"BUS_P99_MS", lat["p99_ms"])


@stream(m.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, 0.1)
def actuator_output_status(v: VehicleView, mav: m.MAVLink):
    # actuator[0..3]: the rotor thrusts (N) the flight software commands (the ideal airframe's thrust
    # shared by four), as PX4 reports its actuator outputs
    rot = v.rotor_outputs_n()
    return mav.actuator_output_status_encode(int(max(v.sim_t, 0.0) * 1e6), 0b1111, [float(r) for r in rot] + [0.0] * 28)


@stream(m.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
def autopilot_version(v: VehicleView, mav: m.MAVLink):
    major, minor, patch = PX4_INTERFACE_VERSION
    sw = (major << 24) | (minor << 16) | (patch << 8) | m.FIRMWARE_VERSION_TYPE_OFFICIAL
    pmaj, pmin, ppatch = PROJECT_VERSION
    custom = [ppatch, pmin, pmaj, 0, 0, 0, 0, 0]  # QGC shows [2].[1].[0]
    return mav.autopilot_version_encode(CAPABILITIES, sw, 0, 0, 0, custom, [0] * 8, [0] * 8, 0, 0, v.uid,
                                        list(v.uid.to_bytes(8, "little")) + [v.sysid] + [0] * 9)


@stream(m.MAVLINK_MSG_ID_PROTOCOL_VERSION)
def protocol_version(v: VehicleView, mav: m.MAVLink):
    """MAVLink 2 (200), back to 1 (100): a QGroundControl that gets no answer falls back to MAVLink 1."""
    return mav.protocol_version_encode(200, 100, 200, [0] * 8, [0] * 8)


def available_modes(v: VehicleView, mav: m.MAVLink, index: int) -> list:
    """AVAILABLE_MODES for mode ``index`` (1-based), or all of them for 0; [] if out of range."""
    n = len(px4_modes.AVAILABLE)
    picks = range(1, n + 1) if index == 0 else ([index] if 1 <= index <= n else [])
    out = []
    for k in picks:
        name, standard, mode = px4_modes.AVAILABLE[k - 1]
        out.append(mav.available_modes_encode(n, k, standard, px4_custom_mode(mode), 0, name.encode()))
    return out


@stream(m.MAVLINK_MSG_ID_CURRENT_MODE)
def current_mode(v: VehicleView, mav: m.MAVLink):
    cm = px4_custom_mode(v.modes.mode)
    standard = next((st for _n, st, mo in px4_modes.AVAILABLE if mo == v.modes.mode), 0)
    return mav.current_mode_encode(standard, cm, cm)


def default_interval_s(link_name: str, msg_id: int) -> float:
    """The link's default interval for ``msg_id`` (0: TEL_RATE_HZ, < 0: not streamed)."""
    s = STREAMS.get(msg_id)
    if s is None:
        return -1.0
    return s.normal_s if link_name == "gcs" else s.onboard_s


class StreamScheduler:
    """When each stream is due on each link (sim time; intervals are wall-clock, so they advance
    ``speed`` times faster in sim time). First sends are phased by vehicle and message, so that a
    swarm on a common clock does not send its low-rate streams all at once."""

    def __init__(self, links: list, instance: int, tel_rate_hz: Callable[[], float]) -> None:
        self.links = links
        self.instance = instance
        self.tel_rate_hz = tel_rate_hz
        self.next_send: dict[tuple[str, int], float] = {}
        self.next_due = 0.0
        self.reschedule()

    def interval_s(self, link, msg_id: int) -> float:
        """Current interval (s) of ``msg_id`` on ``link`` (< 0: off)."""
        d = link.intervals_s.get(msg_id, default_interval_s(link.name, msg_id))
        return (1.0 / self.tel_rate_hz()) if d == 0.0 else d

    def reschedule(self) -> None:
        """Recompute every link's (message id, interval) list after a rate change."""
        self.schedule = {
            link.name: [(mid, iv, STREAMS[mid].encode if mid in STREAMS else None)
                        for mid in sorted(set(STREAMS) | set(link.intervals_s))
                        if (iv := self.interval_s(link, mid)) >= 0]
            for link in self.links
        }
        # the shortest interval of any stream on any link (wall s; inf: nothing streams): the
        # vehicle's loop wakes at least this often
        self.fastest_s = min((iv for rows in self.schedule.values() for _, iv, _ in rows if iv > 0), default=math.inf)
        self.next_due = 0.0

    def restart(self) -> None:
        """Every stream from its phase again (the clock the times refer to has restarted)."""
        self.next_send.clear()
        self.next_due = 0.0

    def due(self, t: float, speed: float) -> list[tuple[Any, int, Encoder | None]]:
        """The (link, message id, encoder) triples to send at sim time ``t``; advances their next times."""
        out = []
        soonest = math.inf
        next_send = self.next_send
        for link in self.links:
            name = link.name
            for msg_id, iv, fn in self.schedule[name]:
                key = (name, msg_id)
                nxt = next_send.get(key)
                if nxt is None:
                    nxt = ((self.instance * 0.6180339887 + msg_id * 0.3819660113) % 1.0) * iv * speed
                if t + 1e-9 >= nxt:
                    nxt = max(nxt + iv * speed, t)
                    next_send[key] = nxt
                    out.append((link, msg_id, fn))
                if nxt < soonest:
                    soonest = nxt
        self.next_due = soonest
        return out
