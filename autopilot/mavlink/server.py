"""The vehicle's MAVLink side: every message its links bring, each kind to its handler (a table,
not an if-chain); the command acknowledgements, STATUSTEXT in chunks, the telemetry streams sent
in one datagram per link and pass, MAVLink 2 signing, REQUEST_MESSAGE's replies and the offboard
setpoints (SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT, SET_ATTITUDE_TARGET: :mod:`.offboard`).

The server acts on the vehicle it serves (the state the streams encode, the commander the
commands reach): :class:`MavlinkServer` is built with it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from autopilot.dialect import vtol_formation as m
from autopilot.flight.manual import sticks_from_manual_control

from ..swarm.auth import write_key_file
from . import commands, offboard, streams
from .link import MavLink
from .px4_modes import custom_mode_parts, mode_from_px4
from .signing import SigningKey
from .streams import VehicleView

SIGNING_KEY_FILE = "signing.key"  # in the vehicle's state folder: a key set by SETUP_SIGNING


class MavlinkServer:
    """The MAVLink server of vehicle ``v``."""

    def __init__(self, v: VehicleView) -> None:
        self.v = v
        self._statustext_id = 0
        # message type -> handler(msg, link, now); MISSION_* and FORMATION_* go to their protocols
        self.handlers: dict[str, Callable] = {
            "COMMAND_LONG": self._command, "COMMAND_INT": self._command,
            "PARAM_REQUEST_LIST": self._param, "PARAM_REQUEST_READ": self._param, "PARAM_SET": self._param,
            "SET_POSITION_TARGET_LOCAL_NED": lambda msg, link, now: self._setpoint(msg),
            "SET_POSITION_TARGET_GLOBAL_INT": lambda msg, link, now: self._setpoint(msg),
            "SET_ATTITUDE_TARGET": lambda msg, link, now: self._setpoint(msg),
            "MANUAL_CONTROL": lambda msg, link, now: self._manual_control(msg),
            "SET_MODE": self._set_mode, "TIMESYNC": self._timesync,
            "SETUP_SIGNING": lambda msg, link, now: self._setup_signing(msg, link),
            "FILE_TRANSFER_PROTOCOL": self._ftp, "HEARTBEAT": self._heartbeat,
        }
        self.prefixes: dict[str, Callable] = {"MISSION_": self._mission, "FORMATION_": self._formation}

    def handle(self, msg, link: MavLink, now: float) -> None:
        """One message from ``link`` (for this system or all); a kind without a handler is ignored."""
        t = msg.get_type()
        if getattr(msg, "target_system", None) not in (None, 0, self.v.sysid):
            return
        handler = self.handlers.get(t)
        if handler is None:
            handler = next((h for p, h in self.prefixes.items() if t.startswith(p)), None)
        if handler is not None:
            handler(msg, link, now)

    # ------------------------------------------------------------------------------ handlers
    def _command(self, msg, link: MavLink, now: float) -> None:
        reply = commands.dispatch(self.v, msg, link)
        self.ack(link, msg, msg.command, reply.result, reply.text)
        for out in reply.then:
            link.send(out)

    def _param(self, msg, link: MavLink, now: float) -> None:
        self.v.param_protocol.handle(msg, link)

    def _mission(self, msg, link: MavLink, now: float) -> None:
        v = self.v
        for note in v.mission.handle(msg, link, now):
            if note == "current item changed":
                v.sync_mission()
                self.send_mission_current(link)  # seq, total and the mission state, as streamed
            else:
                v.say(m.MAV_SEVERITY_INFO, note)
        v.sync_mission()

    def _set_mode(self, msg, link: MavLink, now: float) -> None:
        mode = mode_from_px4(*custom_mode_parts(msg.custom_mode))
        if mode is not None:
            self.v.commander.request_mode(mode)

    def _timesync(self, msg, link: MavLink, now: float) -> None:
        if msg.tc1 == 0:
            link.send(link.mav.timesync_encode(int(time.monotonic() * 1e9), msg.ts1))

    def _ftp(self, msg, link: MavLink, now: float) -> None:
        if msg.target_network == 0:
            for out in self.v.ftp.handle(msg, link.mav):
                link.send(out)

    def _formation(self, msg, link: MavLink, now: float) -> None:
        self.v.formation_server.handle(msg, link, now)

    def _heartbeat(self, msg, link: MavLink, now: float) -> None:
        if msg.type == m.MAV_TYPE_GCS:
            self.v.gcs_heartbeat_s = now  # the data-link-loss failsafe's input

    # ------------------------------------------------------------------------------ the rest
    def send_streams(self, t: float | None = None) -> None:
        """What is due at sim time ``t`` (default: the vehicle's; before a swarm's epoch, when sim
        time has not begun, the clock gives the time since the process started)."""
        t = self.v.sim_t if t is None else t
        if not self.v.statustexts and t + 1e-9 < self.v.streams.next_due:
            return
        # what is due now leaves in one datagram per link (as PX4 packs its UDP links): one system
        # call, and one wake-up of each client, per loop pass
        for link in self.v.links:
            link.hold()
        try:
            while self.v.statustexts:
                sev, text = self.v.statustexts.pop(0)
                for msg in self._statustext_chunks(sev, text):
                    for ln in self.v.links:
                        ln.send(msg)
            if t + 1e-9 >= self.v.streams.next_due:
                made: dict[int, object] = {}  # a message due on both links is built once (same state)
                for link, msg_id, fn in self.v.streams.due(t, self.v.speed):
                    if msg_id in made:
                        msg = made[msg_id]
                    else:
                        msg = made[msg_id] = None if fn is None else fn(self.v, link.mav)
                    if msg is not None:
                        link.send(msg)
        finally:
            for link in self.v.links:
                link.flush()

    def _statustext_chunks(self, severity: int, text: str) -> list:
        """STATUSTEXT messages for ``text``: one with id 0 when it fits in 50 bytes, else chunks of 50
        bytes sharing an id, the last one shorter (a NUL ends it), as QGroundControl reassembles them."""
        raw = text.encode("utf-8", "replace")
        mav = self.v.links[0].mav
        if len(raw) <= 50:
            return [mav.statustext_encode(severity, raw)]
        self._statustext_id = self._statustext_id % 65535 + 1
        parts = [raw[k:k + 50] for k in range(0, len(raw), 50)]
        if len(parts[-1]) == 50:
            parts.append(b"")
        return [mav.statustext_encode(severity, part, self._statustext_id, k) for k, part in enumerate(parts)]

    def send_mission_current(self, link: MavLink) -> None:
        link.send(streams.encode(self.v, link.mav, m.MAVLINK_MSG_ID_MISSION_CURRENT))

    def ack(self, link: MavLink, msg, command: int, result: int, text: str = "") -> None:
        link.send(link.mav.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))
        if text:
            sev = m.MAV_SEVERITY_INFO if result == m.MAV_RESULT_ACCEPTED else m.MAV_SEVERITY_WARNING
            self.v.say(sev, text)

    def enable_signing(self, key: SigningKey | None, links: tuple[str, ...] = ("gcs", "api")) -> None:
        """Sign the named links with ``key`` (None: no signing); their link ids are their indices."""
        self.v.signing_key = key
        for k, link in enumerate(self.v.links):
            if key is not None and link.name in links:
                link.enable_signing(key, k)
            else:
                link.signing = None
                link.mav.signing.sign_outgoing = False
                link.mav.signing.secret_key = None
        self.v.signed_links = links

    def _setup_signing(self, msg, link: MavLink) -> None:
        """SETUP_SIGNING: a new key (or all zeros and timestamp 0: none) for every signed link. A signed
        vehicle takes it only signed with its current key; an unsigned one only while disarmed. The
        key is kept in the state folder (mode 0600), never said."""
        new = bytes(msg.secret_key)
        if self.v.signing_key is not None and link.signing is None:
            self.v.say(m.MAV_SEVERITY_WARNING, "SETUP_SIGNING refused: this link is not signed")
            return
        if self.v.signing_key is None and self.v.modes.armed:
            self.v.say(m.MAV_SEVERITY_WARNING, "SETUP_SIGNING refused while armed")
            return
        path = self.v.state_dir / SIGNING_KEY_FILE
        if new == bytes(32) and msg.initial_timestamp == 0:
            self.enable_signing(None)
            path.unlink(missing_ok=True)
            self.v.say(m.MAV_SEVERITY_NOTICE, "signing disabled")
            return
        key = SigningKey(new)
        write_key_file(path, "hex:" + new.hex())
        self.enable_signing(key, self.v.signed_links)
        for ln in self.v.links:
            if ln.signing is not None:
                ln.signing.local_timestamp = max(ln.signing.local_timestamp, int(msg.initial_timestamp))
        self.v.say(m.MAV_SEVERITY_NOTICE, "signing key set")

    def reply_message(self, link: MavLink, msg_id: int, args: tuple = ()):
        """REQUEST_MESSAGE: the message(s) ``msg_id`` now, ``args`` = param2..param7 (None: not one
        this vehicle sends). AVAILABLE_MODES takes the mode index in param2 (0: all)."""
        if msg_id == m.MAVLINK_MSG_ID_COMPONENT_METADATA:
            return self.v.metadata.message(link.mav, self.v.time_boot_ms())
        if msg_id == m.MAVLINK_MSG_ID_MESSAGE_INTERVAL:
            return self.message_interval(link, args[0] if args else math.nan)
        if msg_id == m.MAVLINK_MSG_ID_AVAILABLE_MODES:
            index = int(args[0]) if args and math.isfinite(args[0]) else 0
            return streams.available_modes(self.v, link.mav, index) or None
        return streams.encode(self.v, link.mav, msg_id)

    def message_interval(self, link: MavLink, msg_id: float):
        """MESSAGE_INTERVAL of ``msg_id`` on ``link`` (QGroundControl asks with REQUEST_MESSAGE 244):
        the interval in us, -1 for a message not streamed (as PX4 answers, for any id)."""
        mid = int(msg_id) if math.isfinite(msg_id) and 0 <= msg_id < 2 ** 24 else 0
        iv = self.v.streams.interval_s(link, mid)
        return link.mav.message_interval_encode(mid, int(round(iv * 1e6)) if iv >= 0 else -1)

    def _manual_control(self, msg) -> None:
        """MANUAL_CONTROL (a joystick, QGroundControl's virtual one, MAVSDK's ManualControl) to this
        vehicle or all, unless COM_RC_IN_MODE 4 disables manual control."""
        if msg.target not in (0, self.v.sysid) or int(self.v.params["COM_RC_IN_MODE"]) == 4:
            return
        self.v.commander.manual.sticks = sticks_from_manual_control(msg.x, msg.y, msg.z, msg.r, self.v.sim_t)

    def _setpoint(self, msg) -> None:
        """SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT, SET_ATTITUDE_TARGET (:mod:`.offboard`): a
        valid one is the offboard stream's proof of life whatever the mode and what OFFBOARD flies; a
        refused one is counted, reported at the 1st, 10th, 100th, 1000th, and changes nothing."""
        kind = msg.get_type()
        est = self.v.x
        if kind == "SET_ATTITUDE_TARGET":
            got = offboard.attitude_target(msg)
        elif kind == "SET_POSITION_TARGET_GLOBAL_INT":
            got = offboard.global_int(msg, self.v.home, self.v.modes.home_ned_m)
        else:
            got = offboard.local_ned(msg, est[0:3], est[6:10])
        if not isinstance(got, str):
            pos = got[1][0:3]
            if np.all(np.isnan(pos)):
                pass
            elif np.nan_to_num(pos[2], nan=-1.0) > self.v.modes.home_ned_m[2] + 0.5:
                got = "position below the ground"
            elif self.v.params["GF_ACTION"] > 1 and self.v.fence_breach(np.where(np.isnan(pos), est[0:3], pos)):
                got = "position beyond the fence"
        if isinstance(got, str):
            self.v.rejected_setpoints += 1
            if self.v.rejected_setpoints in (1, 10, 100, 1000):
                self.v.say(m.MAV_SEVERITY_WARNING, f"{kind} rejected: {got} ({self.v.rejected_setpoints} so far)")
            return
        self.v.modes.offboard_setpoint(self.v.sim_t, *got)
