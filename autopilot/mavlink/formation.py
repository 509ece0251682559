"""The formation protocol's vehicle side: FORMATION_UPLOAD / _CHUNK / _COMMAND.

The receiver (:mod:`autopilot.swarm.upload`) reassembles and checks an uploaded formation; this
server answers the ground station, loads a committed version into the vehicle, and enters or leaves
FORMATION at the common time a START / STOP gives (the ground station's two-phase start: a start
that not every vehicle accepted is called off by ABORT before it is due).
"""

from __future__ import annotations

import time

from autopilot.dialect import vtol_formation as m
from autopilot.flight.modes import Mode
from autopilot.swarm.upload import FormationReceiver, wall_to_sim

from .streams import VehicleView


class FormationServer:
    """The formation protocol for one vehicle ``v`` (its ``member``, ``modes``, ``sim_t``, ``speed``)."""

    def __init__(self, v: VehicleView) -> None:
        self.v = v
        self.receiver = FormationReceiver(v.sysid)
        self.pending: tuple[int, float, int] | None = None  # (stage, sim time, version) of a START/STOP

    def handle(self, msg, link, now: float) -> None:
        """One FORMATION_* message from ``link`` (``now``: monotonic s); the answers go back on it."""
        t = msg.get_type()
        rx = self.receiver
        out: list = []
        if t == "FORMATION_UPLOAD":
            out = rx.on_upload(msg, now)
        elif t == "FORMATION_CHUNK":
            out = rx.on_chunk(msg, now)
            while rx.refusals:
                self.v.say(m.MAV_SEVERITY_WARNING, f"formation upload refused: {rx.refusals.pop(0)}")
        elif t == "FORMATION_COMMAND":
            out = [self.command(msg)]
        for o in out:
            o.target_system = msg.get_srcSystem()
            o.target_component = msg.get_srcComponent()
            link.send(o)

    def command(self, msg) -> m.MAVLink_formation_ack_message:
        """COMMIT, ABORT, START or STOP of a version: the FORMATION_ACK to send."""
        v, rx = self.v, self.receiver
        member = v.member
        stage, version = msg.stage, msg.version
        result, why = m.FORMATION_RESULT_ACCEPTED, ""
        if stage == m.FORMATION_STAGE_COMMIT:
            if member.active:
                result, why = m.FORMATION_RESULT_DENIED, "in FORMATION: stop it before a new version"
            else:
                result, why = rx.commit(version)
                if result == m.FORMATION_RESULT_ACCEPTED and (member.config is None or member.version != version):
                    try:
                        v.formation.fly_uploaded(*rx.active)
                    except (ValueError, OSError) as e:
                        rx.active = None
                        result, why = m.FORMATION_RESULT_INVALID, str(e)
        elif stage == m.FORMATION_STAGE_ABORT:
            result, why = rx.abort(version)
            if self.pending is not None and self.pending[2] == version:
                self.pending = None  # a start that not every vehicle accepted is called off
        elif stage in (m.FORMATION_STAGE_START, m.FORMATION_STAGE_STOP):
            active = rx.active[0] if rx.active is not None else (member.version if member.config is not None else 0)
            if stage == m.FORMATION_STAGE_STOP and self.companion_flown():
                # a formation flown by a companion (autopilot-companion) in OFFBOARD: STOP hands the
                # vehicle to HOLD at the common time, and the companion yields to the mode change
                t_wall = msg.start_time_us * 1e-6 if msg.start_time_us else time.time()
                self.pending = (stage, max(wall_to_sim(t_wall, time.time(), v.sim_t, v.speed), v.sim_t), 0)
            elif version not in (0, active) or member.config is None:
                result, why = m.FORMATION_RESULT_NO_SUCH_VERSION, f"active version is {active}"
            elif stage == m.FORMATION_STAGE_START and not v.modes.flying:
                result, why = m.FORMATION_RESULT_DENIED, "not flying: take off first"
            else:
                t_wall = msg.start_time_us * 1e-6 if msg.start_time_us else time.time()
                t_sim = wall_to_sim(t_wall, time.time(), v.sim_t, v.speed)
                self.pending = (stage, max(t_sim, v.sim_t), active)
            version = active
        return m.MAVLink_formation_ack_message(0, 0, version, stage, result, why[:50].encode())

    def tick(self, now: float) -> list:
        """Once per loop pass: a pending START / STOP that is due, and the receiver's retries (the
        messages to send to the ground station)."""
        self.switch_due()
        return self.receiver.tick(now)

    def switch_due(self) -> None:
        """Enter or leave FORMATION at the common time a START / STOP gave."""
        if self.pending is None:
            return
        v = self.v
        stage, t_sim, _version = self.pending
        if v.sim_t + 1e-9 < t_sim:
            return
        self.pending = None
        if stage == m.FORMATION_STAGE_START:
            ok, why = v.engage_formation(t0=t_sim)
            v.say(m.MAV_SEVERITY_INFO if ok else m.MAV_SEVERITY_WARNING, why)
        elif v.modes.mode == Mode.FORMATION or self.companion_flown():
            v.commander.request_mode(Mode.HOLD)

    def companion_flown(self) -> bool:
        """OFFBOARD with no formation of the vehicle's own: a companion flies one through it."""
        return self.v.modes.mode == Mode.OFFBOARD and self.v.member.config is None
