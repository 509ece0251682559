"""The ground station's MAVLink link: one UDP socket on which every vehicle of a swarm is heard.

PX4 SITL vehicles (and ours) send to the ground-station port (14550). A plain pymavlink ``udpin``
connection answers whoever spoke last, which is wrong with several vehicles, so this link keeps
one parser per sender address, learns each vehicle's address from its packets, and sends each
command to the vehicle it is for. Everything heard is folded into a :class:`VehicleState` per
system id (mode, armed, landed state, position, battery, link quality); a recorder callback gets
every valid frame as received (``gcs record``).

No threads: :meth:`GroundLink.poll` reads what has arrived; the commands poll while they wait.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from autopilot.dialect import vtol_formation as m
from autopilot.mavlink.connection import Transport, open_transport
from autopilot.mavlink.link import parse_frames
from autopilot.mavlink.px4_modes import mode_by_name, mode_name  # noqa: F401 (gcs.link's API)
from autopilot.mavlink.signing import SigningKey, Verifier, advance, enable_outgoing, split_frames

GCS_SYSID = 255
GCS_COMPID = m.MAV_COMP_ID_MISSIONPLANNER
LANDED = {m.MAV_LANDED_STATE_UNDEFINED: "undefined", m.MAV_LANDED_STATE_ON_GROUND: "on ground",
          m.MAV_LANDED_STATE_IN_AIR: "in air", m.MAV_LANDED_STATE_TAKEOFF: "taking off",
          m.MAV_LANDED_STATE_LANDING: "landing"}
RESULTS = {v: k[len("MAV_RESULT_"):] for k, v in vars(m).items() if k.startswith("MAV_RESULT_") and isinstance(v, int)
           and k != "MAV_RESULT_ENUM_END"}


@dataclass
class VehicleState:
    """What the ground station knows of one vehicle (sysid), from its telemetry."""

    sysid: int
    addr: tuple[str, int]
    first_heard: float
    last_heard: float = 0.0
    mode: str = "?"
    armed: bool = False
    landed: str = "undefined"
    pos_ned_m: tuple[float, float, float] | None = None
    vel_ned_m_s: tuple[float, float, float] | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_m: float | None = None
    battery_pct: int | None = None
    battery_v: float | None = None
    mav_type: int | None = None  # HEARTBEAT type (MAV_TYPE_SPACECRAFT_ORBITER: a rigid body)
    quat_xyzw: tuple[float, float, float, float] | None = None  # from ATTITUDE_QUATERNION (document order)
    rate_frd_rad_s: tuple[float, float, float] | None = None
    attitude_time_s: float | None = None  # the vehicle's time of that attitude (time_boot_ms: sim time)
    received: int = 0
    lost: int = 0
    last_seq: int | None = None
    errors_comm: int = 0
    statustexts: list[str] = field(default_factory=list)

    @property
    def link_quality(self) -> float:
        """Fraction of this vehicle's packets that arrived (from the MAVLink sequence numbers)."""
        total = self.received + self.lost
        return 1.0 if total == 0 else self.received / total

    def as_dict(self) -> dict:
        return {"sysid": self.sysid, "address": f"{self.addr[0]}:{self.addr[1]}", "mode": self.mode,
                "armed": self.armed, "landed": self.landed, "pos_ned_m": self.pos_ned_m,
                "vel_ned_m_s": self.vel_ned_m_s, "lat_deg": self.lat_deg, "lon_deg": self.lon_deg,
                "alt_m": self.alt_m, "battery_pct": self.battery_pct, "battery_v": self.battery_v,
                "mav_type": self.mav_type, "quat_xyzw": self.quat_xyzw, "rate_frd_rad_s": self.rate_frd_rad_s,
                "received": self.received, "lost": self.lost, "link_quality": round(self.link_quality, 4),
                "age_s": round(time.monotonic() - self.last_heard, 3)}


def tlog_entry(t_wall_s: float, frame: bytes) -> bytes:
    """One .tlog record: the reception time (microseconds since 1970, big-endian u64), then the
    frame - the format MAVProxy writes and mavlogdump.py reads."""
    return struct.pack(">Q", int(t_wall_s * 1e6)) + frame


class GroundLink:
    """The ground station's MAVLink endpoint: ``connect`` a connection string
    (:mod:`autopilot.mavlink.connection`: ``udpin://``, ``udpout://``, ``tcp://``, ``tcpin://``,
    ``serial://``), by default ``udpin://host:port`` (127.0.0.1:14550)."""

    def __init__(self, port: int = 14550, host: str = "127.0.0.1", sysid: int = GCS_SYSID,
                 recorder: Callable[[float, bytes], None] | None = None, bind: bool = True,
                 signing_key: SigningKey | None = None, connect: str | None = None) -> None:
        """``bind=False``: no transport; datagrams come in through :meth:`ingest` (tests, replay).
        ``signing_key``: sign what is sent, and accept only frames signed with it (MAVLink 2 signing,
        verified by :mod:`autopilot.mavlink.signing`)."""
        self.conn: Transport | None = None
        self.port = port
        if bind:
            self.conn = open_transport(connect or f"udpin://{host}:{port}")
            self.port = self.conn.local[1] if hasattr(self.conn, "local") else 0
        self._out = m.MAVLink(None, srcSystem=sysid, srcComponent=GCS_COMPID)
        self.signing_key = signing_key
        if signing_key is not None:
            enable_outgoing(self._out, signing_key, 0)
        self._verifiers: dict[tuple[str, int], Verifier] = {}
        self.refused_signing = 0  # frames unsigned, badly signed or replayed (with a key)
        self._parsers: dict[tuple[str, int], m.MAVLink] = {}
        self.vehicles: dict[int, VehicleState] = {}
        self.recorder = recorder
        self.bad_packets = 0
        self._handlers: list[Callable[[object], None]] = []
        self.sent: list[tuple[tuple[str, int], bytes]] = []  # without a socket: what send() would have sent
        self._heartbeat_s = -math.inf

    # ------------------------------------------------------------------------------ receive
    def poll(self, timeout: float = 0.0) -> list:
        """Read every datagram that has arrived (waiting up to ``timeout`` s for the first);
        returns the messages, after updating the vehicle table."""
        import select

        out: list = []
        if self.conn is None:
            return out
        now = time.monotonic()
        if self.conn.peer_fixed is not None and now - self._heartbeat_s >= 1.0:
            # a peer we connect to (udpout, tcp, serial) learns where we are from what we send, as
            # MAVSDK's udpout always heartbeats
            self._heartbeat_s = now
            self.conn.send(self._frame(self._out.heartbeat_encode(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0,
                                                                  m.MAV_STATE_ACTIVE)))
        if self.conn.fileno() < 0 or not select.select([self.conn], [], [], max(0.0, timeout))[0]:
            return out
        t = time.time()
        for data, addr in self.conn.read():
            out += self.ingest(data, addr, t)
        return out

    def ingest(self, data: bytes, addr: tuple[str, int], t_rx: float) -> list:
        """One datagram from ``addr`` received at wall time ``t_rx``: its messages, after updating
        the vehicle table, the recorder and the handlers; malformed bytes are counted."""
        if self.signing_key is not None:
            ver = self._verifiers.get(addr)
            if ver is None:
                ver = self._verifiers[addr] = Verifier(self.signing_key)
            frames, junk = split_frames(data)
            kept = [f for f in frames if ver.check(f) is None]
            self.refused_signing += len(frames) - len(kept)
            self.bad_packets += 1 if junk else 0
            data = b"".join(kept)
        p = self._parsers.get(addr)
        if p is None:
            p = self._parsers[addr] = m.MAVLink(None)
            p.robust_parsing = True
        stream = self.conn is not None and self.conn.stream  # TCP, serial: a frame spans reads
        msgs, bad = parse_frames(p, data, datagram=not stream)  # (malformed bytes: counted, never fatal)
        self.bad_packets += bad
        out = []
        for msg in msgs:
            if self.recorder is not None:  # a frame at a time: a datagram may carry several (PX4 packs them)
                self.recorder(t_rx, bytes(msg.get_msgbuf()))
            self._update(msg, addr)
            for h in self._handlers:
                h(msg)
            out.append(msg)
        return out

    def _update(self, msg, addr: tuple[str, int]) -> None:
        sysid = msg.get_srcSystem()
        if msg.get_srcComponent() != m.MAV_COMP_ID_AUTOPILOT1 or sysid == GCS_SYSID:
            return
        now = time.monotonic()
        v = self.vehicles.get(sysid)
        if v is None:
            v = self.vehicles[sysid] = VehicleState(sysid, addr, now)
        v.addr = addr
        v.last_heard = now
        v.received += 1
        seq = msg.get_seq()
        if v.last_seq is not None:
            gap = (seq - v.last_seq - 1) % 256
            if gap < 128:  # a small forward jump: packets lost; a large one is a restart or reorder
                v.lost += gap
        v.last_seq = seq
        t = msg.get_type()
        if t == "HEARTBEAT":
            v.armed = bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
            v.mode = mode_name(msg.custom_mode)
            v.mav_type = msg.type
        elif t == "ATTITUDE_QUATERNION":
            # MAVLink's (w, x, y, z) -> the document's order (x, y, z, w)
            v.quat_xyzw = (msg.q2, msg.q3, msg.q4, msg.q1)
            v.rate_frd_rad_s = (msg.rollspeed, msg.pitchspeed, msg.yawspeed)
            v.attitude_time_s = msg.time_boot_ms / 1000.0
        elif t == "EXTENDED_SYS_STATE":
            v.landed = LANDED.get(msg.landed_state, str(msg.landed_state))
        elif t == "LOCAL_POSITION_NED":
            v.pos_ned_m = (msg.x, msg.y, msg.z)
            v.vel_ned_m_s = (msg.vx, msg.vy, msg.vz)
        elif t == "GLOBAL_POSITION_INT":
            v.lat_deg, v.lon_deg, v.alt_m = msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0
        elif t == "SYS_STATUS":
            v.battery_pct = None if msg.battery_remaining < 0 else msg.battery_remaining
            v.battery_v = msg.voltage_battery / 1000.0
            v.errors_comm = msg.errors_comm
        elif t == "STATUSTEXT":
            v.statustexts.append(msg.text)
            del v.statustexts[:-50]

    def add_handler(self, h: Callable[[object], None]) -> None:
        """Call ``h(msg)`` for every message :meth:`poll` reads, until :meth:`remove_handler`."""
        self._handlers.append(h)

    def remove_handler(self, h: Callable[[object], None]) -> None:
        self._handlers.remove(h)

    def discover(self, wait_s: float = 3.0, want: set[int] | None = None,
                 settle_s: float | None = None) -> dict[int, VehicleState]:
        """Listen for at most ``wait_s``: until every vehicle of ``want`` has been heard with a
        position or, with ``settle_s`` (and no ``want``), until ``settle_s`` has passed since a new
        vehicle was last heard and each one heard has a position (a vehicle in real time
        heartbeats once a second of wall time, so after a little more than that every live one has
        been heard; one still starting up extends the wait when it is)."""
        end = time.monotonic() + wait_s
        while time.monotonic() < end:
            self.poll(min(0.05, max(0.0, end - time.monotonic())))
            if want:
                if all(s in self.vehicles and self.vehicles[s].pos_ned_m is not None for s in want):
                    break
            elif settle_s is not None and self.vehicles:
                newest = max(v.first_heard for v in self.vehicles.values())
                if (time.monotonic() >= newest + settle_s
                        and all(v.pos_ned_m is not None for v in self.vehicles.values())):
                    break
        return self.vehicles

    # ------------------------------------------------------------------------------ send
    def send(self, sysid: int, msg) -> None:
        v = self.vehicles.get(sysid)
        if v is None:
            raise KeyError(f"vehicle {sysid} not heard")
        frame = self._frame(msg)
        if self.conn is not None:
            self.conn.send(frame, v.addr)
        else:
            self.sent.append((v.addr, bytes(frame)))

    def _frame(self, msg) -> bytes:
        """``msg`` packed with our ids and the next sequence number (signed with a key)."""
        if self.signing_key is not None:
            advance(self._out)
        frame = bytes(msg.pack(self._out))
        self._out.seq = (self._out.seq + 1) % 256
        return frame

    @property
    def mav(self) -> m.MAVLink:
        """Encoder for messages to send (``link.mav.param_set_encode(...)``)."""
        return self._out

    def commands(self, sysids: Iterable[int], command: int, params: list[float], retries: int = 3,
                 timeout_s: float = 1.0, use_int: bool = False) -> dict[int, tuple[int | None, str, int]]:
        """COMMAND_LONG (or COMMAND_INT) to each vehicle, resent up to ``retries`` times until its
        COMMAND_ACK arrives. Returns sysid -> (MAV_RESULT or None, the ack's text, attempts)."""
        p = list(params) + [0.0] * (7 - len(params))
        pending = {s: 0 for s in sysids}
        out: dict[int, tuple[int | None, str, int]] = {}
        texts: dict[int, str] = {}

        def on_msg(msg) -> None:
            s = msg.get_srcSystem()
            if msg.get_type() == "STATUSTEXT" and s in pending:
                texts[s] = msg.text
            elif msg.get_type() == "COMMAND_ACK" and msg.command == command and s in pending:
                if msg.result == m.MAV_RESULT_IN_PROGRESS:
                    return
                out[s] = (msg.result, texts.get(s, ""), pending.pop(s))

        self.add_handler(on_msg)
        try:
            for attempt in range(retries):
                for s in list(pending):
                    pending[s] = attempt + 1
                    if use_int:
                        # the altitude is AMSL (GLOBAL_INT); the vehicle reads a relative frame as above home
                        msg = self._out.command_int_encode(s, 1, m.MAV_FRAME_GLOBAL_INT, command, 0,
                                                           0, p[0], p[1], p[2], p[3], int(p[4]), int(p[5]), p[6])
                    else:
                        msg = self._out.command_long_encode(s, 1, command, attempt, *p)
                    self.send(s, msg)
                end = time.monotonic() + timeout_s
                while pending and time.monotonic() < end:
                    self.poll(min(0.02, max(0.0, end - time.monotonic())))
                if not pending:
                    break
        finally:
            self.remove_handler(on_msg)
        for s, attempts in pending.items():
            out[s] = (None, "no COMMAND_ACK", attempts)
        return out

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()


def result_name(result: int | None) -> str:
    return "NO ACK" if result is None else RESULTS.get(result, str(result))

