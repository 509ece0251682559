"""The companion: the document's formation law on an onboard computer, flying a PX4-style vehicle
through OFFBOARD attitude and thrust setpoints (Lemma 4.1's extraction is exactly what
SET_ATTITUDE_TARGET carries).

It is the same formation member a vehicle process runs (:class:`autopilot.flight.member.FormationMember`:
neighbours over the Zenoh bus, delay lines, link states, the law's compiled periods), on a plant
that is the vehicle's telemetry (:class:`TelemetryPlant`: the latest LOCAL_POSITION_NED and
ATTITUDE_QUATERNION, held over the periods between two samples). Each pass of its loop it runs the
law's periods due on the swarm's clock (wall time from the common epoch; the law at its own rate),
publishes its values to its neighbours and sends one SET_ATTITUDE_TARGET: q_d and the thrust T
normalised as PX4 takes it, ``T / (m g) * MPC_THR_HOVER`` (m and g the formation's model; the
vehicle's own hover thrust absorbs a different mass).

Phases, as a MAVSDK offboard script: wait for the vehicle, read MPC_THR_HOVER and ask for the two
streams at the law's rate, set MIS_TAKEOFF_ALT, arm, take off, wait for the start time, stream the
law's setpoints and ask for OFFBOARD, fly. It hands the vehicle back:

- to HOLD when no neighbour is fresh (FORM_NB_STALE_T, FORM_NB_LOST_T as on a vehicle) or when it
  is stopped (SIGTERM, Ctrl-C);
- to whatever took it when the vehicle leaves OFFBOARD (the pilot's mode change, ``gcs formation
  stop``, a failsafe): a companion never fights its pilot;
- by its silence when it dies: the vehicle's offboard-loss failsafe (COM_OF_LOSS_T, COM_OBL_RC_ACT).

No sockets or clocks of its own: the connection, the bus opener and the clock are handed in.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from autopilot.control.mixer import ideal
from autopilot.dialect import vtol_formation as m
from autopilot.flight.member import BusEndpoints, FormationMember, OpenBus
from autopilot.flight.modes import Mode
from autopilot.flight.params import BY_NAME
from autopilot.mavlink.px4_modes import PX4_MODES
from autopilot.plant import Airframe, Battery, PeriodByPeriod
from autopilot.scenario import air_start_offset, translated

from .link import VehicleConnection, level_sample

# the attitude setpoint's type mask: body rates ignored (PX4 uses them only without a quaternion)
ATTITUDE_ONLY_MASK = (m.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                      | m.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                      | m.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
STREAMS = (m.MAVLINK_MSG_ID_LOCAL_POSITION_NED, m.MAVLINK_MSG_ID_ATTITUDE_QUATERNION)
RETRY_S = 1.0  # a request without its answer (a parameter, a stream) is repeated this often
TELEMETRY_LOST_S = 1.0  # no new sample for this long while flying: the companion cannot fly the law
HEARTBEAT_LOST_S = 3.0
OFFBOARD_WAIT_S = 5.0  # OFFBOARD not entered this long after the first setpoint: given up
TAKEOFF_TIMEOUT_S = 60.0
MAX_CATCH_UP_S = 0.2  # periods further behind than this (a stalled companion) are dropped, counted
# the law runs when a new sample has come (the vehicle streams at most at its loop's rate), or after
# this long without one (its neighbours' values keep flowing)
FLY_PERIOD_S = 0.02
# the member's parameters, as a vehicle declares them
MEMBER_PARAMS = ("FORM_NB_STALE_T", "FORM_NB_LOST_T")


class Phase(StrEnum):
    CONNECT = "connect"  # waiting for the vehicle's heartbeat
    PREFLIGHT = "preflight"  # its hover thrust, the streams, the takeoff altitude
    ARM = "arm"
    TAKEOFF = "takeoff"
    WAIT_START = "wait start"  # in the air, waiting for the formation's start time
    OFFBOARD = "offboard"  # flying the law, OFFBOARD asked for (or entered)
    RELEASED = "released"  # handed back; the loop ends


@dataclass
class CompanionSetup:
    """What a companion flies: ``scn`` the formation (a Scenario) and its ``vehicle_id``; the swarm's
    clock ``epoch_s`` (time.time() at sim time 0); ``start_at_s`` the formation's start on that clock
    (the law's reference time 0; a companion ready later starts then); ``takeoff_alt_m`` above home
    (None: already flying, no takeoff); ``local_offset_ned_m`` (3,) the vehicle's local origin in the
    formation's frame (PX4 SITL's multi-vehicle instances each have their own); ``hover_thrust``
    (None: the vehicle's MPC_THR_HOVER); ``params`` the member's FORM_NB_* values."""

    scn: object
    vehicle_id: int
    epoch_s: float
    start_at_s: float = 0.0
    takeoff_alt_m: float | None = 5.0
    local_offset_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    hover_thrust: float | None = None
    params: dict[str, float] | None = None
    endpoints: BusEndpoints | None = None


class TelemetryPlant(PeriodByPeriod):
    """The plant the companion's law flies on: the vehicle's latest telemetry sample, held over the
    periods between two samples (a zero-order hold of the sensors); what the law commands goes out
    as a setpoint after the batch, not here."""

    airframe = Airframe.ideal()

    def __init__(self) -> None:
        self.sample = level_sample()
        self.landed = 0
        self.battery = Battery()
        self.crashes = 0
        self.crash_reason = ""

    def actuate(self, u: np.ndarray, dt_ctrl: float) -> None:
        pass

    def idle(self) -> None:
        pass

    def close(self) -> None:
        pass


def takeoff_altitude(scn, vehicle_id: int) -> float:
    """The height above a ground at D = 0 of the vehicle's initial position in the document's flight,
    lifted as ``sitl up`` lifts an air start (:func:`autopilot.scenario.air_start_offset`)."""
    lifted = translated(scn, air_start_offset(scn))
    v = next(v for v in lifted.vehicles if v.vid == vehicle_id)
    return round(-float(v.x0[2]), 2)


def mode_command(mode: Mode) -> list[float]:
    """MAV_CMD_DO_SET_MODE's parameters for ``mode`` (PX4's custom main and sub mode)."""
    main, sub = PX4_MODES[mode]
    return [m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub]


def member_params(overrides: dict[str, float] | None = None) -> dict[str, float]:
    """FORM_NB_STALE_T, FORM_NB_LOST_T: the table's defaults, ``overrides`` checked against its ranges."""
    values = {name: float(BY_NAME[name].default) for name in MEMBER_PARAMS}
    for name, value in (overrides or {}).items():
        d = BY_NAME.get(name)
        if name not in MEMBER_PARAMS or d is None:
            raise ValueError(f"--param {name}: the companion takes {', '.join(MEMBER_PARAMS)}")
        if not (d.min <= value <= d.max):
            raise ValueError(f"--param {name}={value:g}: out of range {d.min:g}..{d.max:g} {d.unit}")
        values[name] = float(value)
    return values


class Companion:
    """One companion over ``conn`` (a :class:`VehicleConnection`, not yet open), its bus sessions
    opened by ``open_bus``; ``clock()`` the wall clock (time.time), ``mono()`` a monotonic one;
    ``say(text)`` reports progress."""

    def __init__(self, conn: VehicleConnection, setup: CompanionSetup, open_bus: OpenBus,
                 clock: Callable[[], float], mono: Callable[[], float], say: Callable[[str], None]) -> None:
        self.conn = conn
        self.setup = setup
        self.clock = clock
        self.mono = mono
        self.say = say
        self.member = FormationMember(setup.vehicle_id, open_bus, lambda text: say(f"bus: {text}"),
                                      member_params(setup.params))
        self.plant = TelemetryPlant()
        self.phase = Phase.CONNECT
        self.reason = ""  # why it was released
        self.ok = True  # released as planned (stop, a mode change), not for a failure
        self.aux: np.ndarray | None = None
        self.law_t = 0.0  # swarm time of the law's next period
        self.mass_kg = 1.0
        self.gravity_m_s2 = 9.81
        self.hover: float | None = setup.hover_thrust
        self.periods = 0
        self.setpoints = 0
        self.dropped_periods = 0
        self.offboard_since: float | None = None  # monotonic time OFFBOARD was first asked for
        self.offboard_seen = False
        self._phase_since = 0.0
        self._next_retry = -math.inf
        self._sample_rx_s = -math.inf
        self._sample_stamp = (-math.inf, -math.inf)
        self._flown_rx_s = -math.inf  # the sample the law last ran on (its arrival time)
        self._flown_s = -math.inf
        self._thrust_norm = 0.0
        self._quat_wxyz = (1.0, 0.0, 0.0, 0.0)

    # ------------------------------------------------------------------------------ set-up
    def start(self) -> None:
        """Open the connection, load the formation (its bus session) and its compiled kernels."""
        s = self.setup
        self.conn.open()
        me = self.member.load(s.scn, s.vehicle_id, s.endpoints)
        self.mass_kg, self.gravity_m_s2 = me.body.mass_kg, me.body.gravity_m_s2
        f = self.member.config
        self.member.warm_up(self.plant, f.aux0.copy(), self.plant.sample[0:13].copy(), me.body.inertia_kg_m2, ideal())
        self._enter(Phase.CONNECT)

    @property
    def swarm_t(self) -> float:
        """The swarm's clock: wall seconds since the epoch."""
        return self.clock() - self.setup.epoch_s

    @property
    def done(self) -> bool:
        return self.phase == Phase.RELEASED

    def _enter(self, phase: Phase) -> None:
        self.phase = phase
        self._phase_since = self.mono()
        self._next_retry = -math.inf

    # ------------------------------------------------------------------------------ the loop
    def tick(self) -> None:
        """One pass: read the vehicle, advance the phase (flying: the law's periods due and one setpoint)."""
        now = self.mono()
        for msg in self.conn.poll(now):
            if msg.get_type() == "STATUSTEXT":
                self.say(f"vehicle: {msg.text}")
        t = self.conn.telemetry
        if t.pos_time_s < self._sample_stamp[0] - 1.0:
            self._sample_stamp = (-math.inf, -math.inf)  # the vehicle's clock restarted (a reboot)
        if t.pos_time_s > self._sample_stamp[0] and t.att_time_s > self._sample_stamp[1]:
            # a whole new sample (both halves: the vehicle sends them as two messages)
            self._sample_stamp = (t.pos_time_s, t.att_time_s)
            self._sample_rx_s = now
            self.plant.sample[:] = t.sample
            self.plant.sample[0:3] += self.setup.local_offset_ned_m
        if self.phase not in (Phase.CONNECT, Phase.RELEASED) and now - t.heartbeat_s > HEARTBEAT_LOST_S:
            self.release(f"vehicle {t.sysid} lost: no heartbeat for {HEARTBEAT_LOST_S:g} s", ok=False)
            return
        getattr(self, "_" + self.phase.name.lower())(now)

    def _connect(self, now: float) -> None:
        t = self.conn.telemetry
        if t.sysid is not None and math.isfinite(t.heartbeat_s):
            self.say(f"vehicle {t.sysid} heard on {self.conn.url} ({t.mode}, {'armed' if t.armed else 'disarmed'})")
            self._enter(Phase.PREFLIGHT)

    def _preflight(self, now: float) -> None:
        t = self.conn.telemetry
        want_alt = self.setup.takeoff_alt_m
        if now >= self._next_retry:
            self._next_retry = now + RETRY_S
            if self.hover is None:
                self.conn.request_param("MPC_THR_HOVER")
            interval_us = 1e6 / self.member.scn.control_rate_hz
            for msg_id in STREAMS:  # at the law's rate (the vehicle streams as often as it can)
                self.conn.send(self.conn.mav.command_long_encode(t.sysid, m.MAV_COMP_ID_AUTOPILOT1,
                                                                 m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id,
                                                                 interval_us, 0, 0, 0, 0, 0))
            if want_alt is not None and t.params.get("MIS_TAKEOFF_ALT") != want_alt:
                self.conn.set_param("MIS_TAKEOFF_ALT", want_alt)
            if now - self._phase_since > 10.0 and int(now - self._phase_since) % 10 == 0:
                self.say("waiting for " + ", ".join(w for w, missing in (
                    ("MPC_THR_HOVER", self.hover is None and "MPC_THR_HOVER" not in t.params),
                    ("telemetry", not t.has_sample),
                    ("MIS_TAKEOFF_ALT", want_alt is not None and t.params.get("MIS_TAKEOFF_ALT") != want_alt))
                    if missing))
        if self.hover is None and "MPC_THR_HOVER" in t.params:
            self.hover = t.params["MPC_THR_HOVER"]
            self.say(f"hover thrust {self.hover:.3f} (MPC_THR_HOVER)")
        if self.hover is None or not t.has_sample:
            return
        if want_alt is None or (t.armed and -self.plant.sample[2] > 0.5):
            self.say(f"in the air at {-self.plant.sample[2]:.1f} m: no takeoff")
            self._enter(Phase.WAIT_START)
        elif abs(t.params.get("MIS_TAKEOFF_ALT", math.nan) - want_alt) < 1e-3:
            self._enter(Phase.ARM)

    def _arm(self, now: float) -> None:
        t = self.conn.telemetry
        if t.armed:
            self.say("armed")
            self.conn.command(m.MAV_CMD_NAV_TAKEOFF, [0, 0, 0, math.nan, math.nan, math.nan, math.nan], now_s=now)
            self._enter(Phase.TAKEOFF)
            return
        ack = self.conn.acks.pop(m.MAV_CMD_COMPONENT_ARM_DISARM, None)
        if ack is not None and ack[0] != m.MAV_RESULT_ACCEPTED:
            # (a vehicle still starting up refuses with its pre-arm reason: asked again)
            self.say(f"arming refused ({ack[0]}): {ack[1]}")
        if now >= self._next_retry and not self.conn.pending(m.MAV_CMD_COMPONENT_ARM_DISARM):
            self._next_retry = now + 2.0
            self.conn.command(m.MAV_CMD_COMPONENT_ARM_DISARM, [1], now_s=now)

    def _takeoff(self, now: float) -> None:
        t = self.conn.telemetry
        ack = self.conn.acks.pop(m.MAV_CMD_NAV_TAKEOFF, None)
        if ack is not None and ack[0] != m.MAV_RESULT_ACCEPTED:
            self.release(f"takeoff refused ({ack[0]}): {ack[1]}", ok=False)
            return
        alt = -self.plant.sample[2]
        if alt >= self.setup.takeoff_alt_m - 0.3 and t.mode not in (Mode.TAKEOFF.value, ""):
            self.say(f"took off to {alt:.1f} m ({t.mode})")
            self._enter(Phase.WAIT_START)
        elif now - self._phase_since > TAKEOFF_TIMEOUT_S:
            self.release(f"takeoff not done in {TAKEOFF_TIMEOUT_S:g} s (at {alt:.1f} m, {t.mode})", ok=False)
        elif not t.armed and now - self._phase_since > 2.0:
            self.release("disarmed during takeoff", ok=False)

    def _wait_start(self, now: float) -> None:
        if self.swarm_t < self.setup.start_at_s:
            return
        # the law's reference time 0 is the formation's start, common to every companion
        t0 = self.setup.start_at_s
        self.aux = self.member.engage(self.plant.sample[0:3].copy(), self.swarm_t, t0, None, self.clock())
        self.law_t = self.swarm_t - self.member.config.dt_ctrl  # one period now: the first setpoint is the law's
        self.say(f"formation {self.member.scn.law.name} engaged at t = {self.law_t:.2f} s; asking for OFFBOARD")
        self._enter(Phase.OFFBOARD)
        self.offboard_since = now
        self._fly(now)  # the first setpoint goes before the mode request: PX4 needs the stream first
        self._request_offboard(now)

    def _request_offboard(self, now: float) -> None:
        self.conn.command(m.MAV_CMD_DO_SET_MODE, mode_command(Mode.OFFBOARD), now_s=now)

    def _offboard(self, now: float) -> None:
        t = self.conn.telemetry
        if now - self._sample_rx_s > TELEMETRY_LOST_S:
            self.release(f"no telemetry for {TELEMETRY_LOST_S:g} s: the law cannot fly", ok=False, hold=True)
            return
        if t.mode == Mode.OFFBOARD.value:
            if not self.offboard_seen:
                self.offboard_seen = True
                self.say("OFFBOARD: the law flies the vehicle")
        elif self.offboard_seen:
            self.release(f"the vehicle left OFFBOARD for {t.mode}: handed back")
            return
        else:
            ack = self.conn.acks.pop(m.MAV_CMD_DO_SET_MODE, None)
            if ack is not None and ack[0] != m.MAV_RESULT_ACCEPTED:
                self.say(f"OFFBOARD refused ({ack[0]}): {ack[1]}")
            if now - self.offboard_since > OFFBOARD_WAIT_S:
                self.release(f"OFFBOARD not entered in {OFFBOARD_WAIT_S:g} s", ok=False, hold=True)
                return
            if not self.conn.pending(m.MAV_CMD_DO_SET_MODE) and now >= self._next_retry:
                self._next_retry = now + RETRY_S
                self._request_offboard(now)
        self._fly(now)
        if self.member.abandoned():
            self.release("no fresh neighbour: HOLD", ok=False, hold=True)

    def _fly(self, now: float) -> None:
        """The law's periods due on the swarm clock, then one attitude and thrust setpoint: on each new
        sample, or FLY_PERIOD_S after the last pass."""
        if self._sample_rx_s == self._flown_rx_s and now - self._flown_s < FLY_PERIOD_S:
            return
        self._flown_rx_s, self._flown_s = self._sample_rx_s, now
        f = self.member.config
        dt = f.dt_ctrl
        due = int((self.swarm_t - self.law_t) / dt)
        if due * dt > MAX_CATCH_UP_S:  # a stall (the machine, the scheduler): the law jumps to now
            skip = due - int(MAX_CATCH_UP_S / dt)
            self.dropped_periods += skip
            self.law_t += skip * dt
            due -= skip
        if due > 0:
            step = self.member.periods(self.plant, due, self.law_t, self.aux, 1.0, self.clock(), math.inf, ideal())
            self.aux = step.aux
            self.law_t += due * dt
            self.periods += due
            q = self.member.controller.quat_d_xyzw
            self._quat_wxyz = (float(q[3]), float(q[0]), float(q[1]), float(q[2]))
            self._thrust_norm = min(1.0, max(0.0, float(step.cmd[0]) / (self.mass_kg * self.gravity_m_s2) * self.hover))
        self.send_setpoint()

    def send_setpoint(self) -> None:
        t = self.conn.telemetry
        self.conn.send(self.conn.mav.set_attitude_target_encode(
            int(self.mono() * 1000) & 0xFFFFFFFF, t.sysid, m.MAV_COMP_ID_AUTOPILOT1, ATTITUDE_ONLY_MASK,
            self._quat_wxyz, 0.0, 0.0, 0.0, self._thrust_norm))
        self.setpoints += 1

    def _released(self, now: float) -> None:
        pass

    # ------------------------------------------------------------------------------ hand-back
    def release(self, reason: str, ok: bool = True, hold: bool = False) -> None:
        """Stop flying the law (its setpoints stop); with ``hold`` ask the vehicle for HOLD first."""
        if self.phase == Phase.RELEASED:
            return
        if hold and self.conn.telemetry.sysid is not None and self.phase == Phase.OFFBOARD:
            # once: the loop ends, and a lost request leaves it to the vehicle's offboard-loss failsafe
            self.conn.send(self.conn.mav.command_long_encode(
                self.conn.telemetry.sysid, m.MAV_COMP_ID_AUTOPILOT1, m.MAV_CMD_DO_SET_MODE, 0,
                *mode_command(Mode.HOLD), 0, 0, 0, 0))
        self.member.leave()
        self.reason = reason
        self.ok = ok
        self._enter(Phase.RELEASED)
        self.say(f"released: {reason}")

    def stop(self) -> None:
        """Asked to stop (SIGTERM, Ctrl-C): the vehicle handed back to HOLD if the law flies it."""
        self.release("companion stopped: HOLD", hold=True)

    def report(self) -> dict:
        """What it did: phase, release reason, periods flown, setpoints sent, the bus's counters."""
        return {"phase": self.phase.value, "reason": self.reason, "ok": self.ok, "periods": self.periods,
                "setpoints": self.setpoints, "dropped_periods": self.dropped_periods,
                "bad_frames": self.conn.bad_frames, "links": dict(self.member.links), "bus": self.member.report()}

    def close(self) -> None:
        self.member.close()
        self.conn.close()
