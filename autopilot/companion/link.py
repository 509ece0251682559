"""The companion's MAVLink connection to the vehicle it flies: what an onboard computer on a PX4
vehicle's telemetry port (or MAVSDK's 14540 in SITL) hears and says.

One vehicle (the first autopilot heard, or the system id given): its heartbeat (mode, armed), the
telemetry the law needs as a sensor sample in :mod:`autopilot.plant`'s layout (LOCAL_POSITION_NED,
ATTITUDE_QUATERNION: MAVLink's w, x, y, z turned to the document's x, y, z, w here, at the
boundary), its parameters (PARAM_VALUE), command acknowledgements and STATUSTEXT. Commands are sent
without waiting: :meth:`VehicleConnection.command` resends until the ack arrives or the attempts are
spent, while the caller's loop goes on streaming setpoints. Malformed bytes are counted and dropped.

The companion speaks as the vehicle's onboard computer: the vehicle's system id, component
MAV_COMP_ID_ONBOARD_COMPUTER (191), heartbeat MAV_TYPE_ONBOARD_CONTROLLER once a second.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from autopilot.dialect import vtol_formation as m
from autopilot.mavlink.connection import Transport, open_transport
from autopilot.mavlink.link import parse_frames
from autopilot.mavlink.px4_modes import mode_name
from autopilot.plant import SAMPLE_DIM

COMPANION_COMPID = m.MAV_COMP_ID_ONBOARD_COMPUTER
COMMAND_RETRY_S = 0.5  # a command without its COMMAND_ACK is sent again after this long


def level_sample() -> np.ndarray:
    """A sensor sample (SAMPLE_DIM,) at rest at the origin, level (before any telemetry)."""
    s = np.zeros(SAMPLE_DIM)
    s[9] = 1.0  # level attitude (w)
    return s


@dataclass
class PendingCommand:
    params: list[float]
    attempts_left: int
    next_send_s: float


@dataclass
class VehicleTelemetry:
    """What the companion knows of its vehicle. ``sample`` (SAMPLE_DIM,) in :mod:`autopilot.plant`'s
    layout (position, velocity NED; attitude x, y, z, w; body rates FRD; no accelerometer: zeros);
    ``pos_time_s``/``att_time_s`` the vehicle's time stamps (s since its boot) of the two halves."""

    sysid: int | None = None
    mode: str = ""
    armed: bool = False
    heartbeat_s: float = -math.inf  # monotonic time of the last heartbeat
    landed_state: int = m.MAV_LANDED_STATE_UNDEFINED
    sample: np.ndarray = field(default_factory=level_sample)
    pos_time_s: float = -math.inf
    att_time_s: float = -math.inf
    params: dict[str, float] = field(default_factory=dict)
    statustexts: list[str] = field(default_factory=list)

    @property
    def has_sample(self) -> bool:
        return math.isfinite(self.pos_time_s) and math.isfinite(self.att_time_s)


class VehicleConnection:
    """A MAVLink connection (a connection string, :mod:`autopilot.mavlink.connection`) to one
    vehicle. Built without I/O; :meth:`open` opens the transport."""

    def __init__(self, url: str, sysid: int | None = None) -> None:
        """``sysid``: the vehicle to fly (None: the first autopilot heard)."""
        self.url = url
        self.telemetry = VehicleTelemetry(sysid=sysid)
        self.transport: Transport | None = None
        self.peer: tuple | None = None  # where the vehicle speaks from (UDP in)
        self._parser = m.MAVLink(None)
        self._parser.robust_parsing = True
        self._out = m.MAVLink(None, srcSystem=sysid or 1, srcComponent=COMPANION_COMPID)
        self.bad_frames = 0
        self.sent = 0
        self.acks: dict[int, tuple[int, str]] = {}  # command -> (MAV_RESULT, the last STATUSTEXT before it)
        self._pending: dict[int, PendingCommand] = {}
        self._heartbeat_s = -math.inf

    def open(self, timeout_s: float = 10.0) -> None:
        self.transport = open_transport(self.url, timeout_s)

    def fileno(self) -> int:
        return -1 if self.transport is None else self.transport.fileno()

    # ------------------------------------------------------------------------------ receive
    def poll(self, now_s: float) -> list:
        """Read what has arrived (no waiting): the vehicle's messages, after updating
        :attr:`telemetry` and the acks; the heartbeat and the commands' resends are sent from here."""
        out: list = []
        if self.transport is None:
            return out
        for data, peer in self.transport.read():
            msgs, bad = parse_frames(self._parser, data, datagram=not self.transport.stream)
            self.bad_frames += bad
            for msg in msgs:
                if self._from_vehicle(msg):
                    self.peer = peer
                    self._update(msg, now_s)
                    out.append(msg)
        self._tick(now_s)
        return out

    def _from_vehicle(self, msg) -> bool:
        if msg.get_srcComponent() != m.MAV_COMP_ID_AUTOPILOT1:
            return False
        t = self.telemetry
        if t.sysid is None and msg.get_type() == "HEARTBEAT" and msg.autopilot != m.MAV_AUTOPILOT_INVALID:
            t.sysid = msg.get_srcSystem()
            self._out.srcSystem = t.sysid  # the onboard computer shares its vehicle's system id
        return msg.get_srcSystem() == t.sysid

    def _update(self, msg, now_s: float) -> None:
        t = self.telemetry
        kind = msg.get_type()
        s = t.sample
        if kind == "HEARTBEAT":
            t.mode = mode_name(msg.custom_mode)
            t.armed = bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
            t.heartbeat_s = now_s
        elif kind == "LOCAL_POSITION_NED":
            s[0:6] = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
            t.pos_time_s = msg.time_boot_ms / 1000.0
        elif kind == "ATTITUDE_QUATERNION":
            s[6:13] = (msg.q2, msg.q3, msg.q4, msg.q1, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
            t.att_time_s = msg.time_boot_ms / 1000.0
        elif kind == "EXTENDED_SYS_STATE":
            t.landed_state = msg.landed_state
        elif kind == "PARAM_VALUE":
            t.params[msg.param_id] = float(msg.param_value)
        elif kind == "STATUSTEXT":
            t.statustexts.append(msg.text)
            del t.statustexts[:-50]
        elif kind == "COMMAND_ACK" and msg.command in self._pending:
            if msg.result == m.MAV_RESULT_IN_PROGRESS:
                return
            del self._pending[msg.command]
            self.acks[msg.command] = (msg.result, t.statustexts[-1] if t.statustexts else "")

    def _tick(self, now_s: float) -> None:
        if now_s - self._heartbeat_s >= 1.0:
            self._heartbeat_s = now_s
            self.send(self._out.heartbeat_encode(m.MAV_TYPE_ONBOARD_CONTROLLER, m.MAV_AUTOPILOT_INVALID, 0, 0,
                                                 m.MAV_STATE_ACTIVE))
        if self.telemetry.sysid is None:
            return
        for cmd, p in list(self._pending.items()):
            if now_s < p.next_send_s:
                continue
            if p.attempts_left <= 0:
                del self._pending[cmd]
                self.acks[cmd] = (-1, "no COMMAND_ACK")
                continue
            p.attempts_left -= 1
            p.next_send_s = now_s + COMMAND_RETRY_S
            self.send(self._out.command_long_encode(self.telemetry.sysid, m.MAV_COMP_ID_AUTOPILOT1, cmd, 0, *p.params))

    # ------------------------------------------------------------------------------ send
    def send(self, msg) -> None:
        """Pack ``msg`` as the onboard computer and send it to the vehicle (dropped until it is heard
        on a transport that replies to whoever spoke)."""
        if self.transport is None or (self.transport.peer_fixed is None and self.peer is None):
            return
        frame = bytes(msg.pack(self._out))
        self._out.seq = (self._out.seq + 1) % 256
        self.transport.send(frame, self.peer)
        self.sent += 1

    @property
    def mav(self) -> m.MAVLink:
        """The encoder (``conn.mav.set_attitude_target_encode(...)``)."""
        return self._out

    def command(self, command: int, params: list[float], attempts: int = 5, now_s: float | None = None) -> None:
        """COMMAND_LONG ``command``, resent every COMMAND_RETRY_S until acknowledged (then in
        :attr:`acks`, or (-1, "no COMMAND_ACK") after ``attempts``)."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.acks.pop(command, None)
        self._pending[command] = PendingCommand(p, attempts, -math.inf)
        self._tick(time.monotonic() if now_s is None else now_s)

    def pending(self, command: int) -> bool:
        return command in self._pending

    def request_param(self, name: str) -> None:
        if self.telemetry.sysid is not None:
            self.send(self._out.param_request_read_encode(self.telemetry.sysid, m.MAV_COMP_ID_AUTOPILOT1,
                                                          name.encode(), -1))

    def set_param(self, name: str, value: float) -> None:
        if self.telemetry.sysid is not None:
            self.send(self._out.param_set_encode(self.telemetry.sysid, m.MAV_COMP_ID_AUTOPILOT1, name.encode(),
                                                 float(value), m.MAV_PARAM_TYPE_REAL32))

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()
            self.transport = None
