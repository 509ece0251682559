"""The vehicle: flight software composed of its parts, over an injected plant and injected links.

Owns the loop and the controllers. Once per batch of control periods (``CTL_RATE_HZ``, sim time)
the flight-mode logic sets the target; then, each period, the controller
(:mod:`autopilot.control.controllers`: the estimate from the plant's sensor sample, the reference
generator, the law -- Theorem 4.1 or 4.2, or the formation law, the code the scenario runner
runs -- and the mixer) gives the actuators, and the plant advances under a zero-order hold (the
boundary of :mod:`autopilot.plant`). Between batches of periods it sleeps in ``select`` on its MAVLink
links, so commands are handled within one batch (10 ms).

The process entry point (the ``autopilot`` command, which builds the simulated plant and the UDP
links) is :mod:`sim.swarm.vehicle_process`; its clocks (real time, lockstep, an outside simulator's) are
:mod:`autopilot.clocks`, which drive a vehicle without it knowing them.
"""

from __future__ import annotations

import gc
import hashlib
import math
import os
import time
from pathlib import Path

import numpy as np

from autopilot.control import conditions as cond
from autopilot.control.controllers import TrackingController
from autopilot.control.laws import LAWS
from autopilot.control.mixer import Mixer, rotor_outputs_n
from autopilot.control.multicopter import pack_mc_gains
from autopilot.control.packed import AUX_ROWS, pack_gains
from autopilot.control.types import make_gains
from autopilot.dialect import vtol_formation as m
from autopilot.plant import Plant
from autopilot.scenario.physical import RigidBodyParams, initial_state

from .flight.commander import Commander
from .flight.failsafe import BatteryFailsafe, DataLinkLoss, GeofenceFailsafe, ManualControlLoss, OffboardLoss
from .flight.flight_log import FlightLog
from .flight.geofence import Fence
from .flight.member import FormationMember
from .flight.modes import MANUAL_MODES, FlightModes, Limits, Mode, target_arrays
from .flight.params import ParamStore, gain_param
from .flight.prearm import tracking_checks
from .formation_mode import FormationMode
from .loop_stats import LoopStats, loop_report, write_loop_stats
from .mavlink import streams
from .mavlink.formation import FormationServer
from .mavlink.ftp import FtpServer
from .mavlink.geodesy import Home
from .mavlink.link import MavLink
from .mavlink.metadata import ComponentMetadata
from .mavlink.params_protocol import ParamProtocol
from .mavlink.server import MavlinkServer
from .mavlink.signing import SigningKey
from .mavlink.streams import StreamScheduler
from .navigator import Navigator

PHYSICS_RATE_HZ = 1000.0
FAILSAFE_PERIOD_S = 0.05  # the failsafes are checked this often (sim s)

class Vehicle:
    """One simulated VTOL and its autopilot."""

    def __init__(
        self, instance: int, plant: Plant, links: list[MavLink], params: ParamStore, sysid: int | None = None,
        home: Home | None = None, speed: float = 1.0, state_dir: Path | None = None, log: bool = True,
    ) -> None:
        """``links``: the ground-station link first, then the API link; ``params`` loaded from
        ``vehicle_state_dir(state_dir, sysid)``; ``plant`` built from those parameters."""
        if not (speed > 0 and math.isfinite(speed)):
            raise ValueError(f"--speed must be > 0, got {speed}")
        self.instance = instance
        self.sysid = sysid if sysid is not None else instance + 1
        if not 1 <= self.sysid <= 250:
            raise ValueError(f"sysid must be in 1..250, got {self.sysid}")
        self.speed = speed
        self.state_dir = vehicle_state_dir(state_dir, self.sysid)
        self.params = params
        self.home = home or Home()
        self.plant = plant
        p = params.values
        self._body = RigidBodyParams(p["VEH_MASS"], np.diag([p["VEH_JXX"], p["VEH_JYY"], p["VEH_JZZ"]]))
        self.aux = np.zeros((AUX_ROWS, 3))
        self.ref = np.zeros((5, 3))
        self.commander = Commander(FlightModes(), self.params, self.pre_arm_ok, lambda: self.x[0:3],
                                   self._stop_point, self.begin_flight, self.engage_formation, self.leave_formation,
                                   lambda: self.sim_t)
        self.gcs_heartbeat_s: float | None = None  # monotonic time of the last ground-station heartbeat
        self.commander.failsafes += [
            DataLinkLoss(self.params, lambda: self.gcs_heartbeat_s, time.monotonic),
            BatteryFailsafe(self.params, self.battery_remaining),
            GeofenceFailsafe(self.params, lambda: self.fence_breach(self.x[0:3])),
            OffboardLoss(self.params, self._manual_fallback),
            ManualControlLoss(self.params, self.commander.manual.present),
        ]
        self.sim_t = 0.0
        self._crashes_seen = plant.crashes
        self._next_failsafe_t = 0.0
        self.cmd = np.zeros(4)
        self.actuators = np.zeros(4)  # the last actuator command sent (the plant's Airframe layout)
        self.margin = math.inf
        self.rotor_saturated = False
        self._airframe = None
        self.mixer = self.current_mixer()
        self.apply_control_params()
        self.links = links
        self.navigator = Navigator(self.links[0].mav, self.home, self.params, lambda: self.modes,
                                   lambda: self.x[0:3], self._mode_event)
        self.mission = self.navigator.mission
        self.started_s = time.monotonic()
        self.streams = StreamScheduler(self.links, instance, lambda: self.params["TEL_RATE_HZ"])
        self.metadata = ComponentMetadata()
        self.ftp = FtpServer(self.metadata.file, lambda: self.metadata.files)
        self.param_protocol = ParamProtocol(self.params, self.links, self._extra_param_check, self._param_changed,
                                            self.say)
        self.statustexts: list[tuple[int, str]] = []
        self.server = MavlinkServer(self)
        self.stats = LoopStats()
        self.rejected_setpoints = 0
        self.loop_faults = 0  # faults caught in the mode logic (each reported)
        self.stop_requested = False  # stop(): the clock's loop ends (one that came before it started, too)
        # why it cannot fly yet while it boots (clocks.run_initialising): a pre-arm failure, MAV_STATE_BOOT
        self.initialising: str | None = None
        self.signing_key: SigningKey | None = None
        self.signed_links: tuple[str, ...] = ("gcs", "api")
        self.scn = None  # the formation's scenario (None: not a formation member)
        self.member = FormationMember(self.sysid, _open_bus, lambda text: self.say(m.MAV_SEVERITY_WARNING, text),
                                      self.params)
        self.formation = FormationMode(self)
        self.formation_server = FormationServer(self)
        self._prearm: tuple = (None, (False, ""))
        self.epoch: float | None = None
        self.uid = int.from_bytes(hashlib.sha256(f"vtol-sitl/{self.sysid}/{instance}".encode()).digest()[:8], "little")
        self.flight_log = FlightLog.open(self.state_dir) if log else FlightLog()
        for e in self.params.load_errors:
            self.say(m.MAV_SEVERITY_WARNING, e)

    @property
    def log_path(self) -> Path | None:
        return self.flight_log.path

    # ------------------------------------------------------------------------------ parameters
    @property
    def rigid_body(self) -> bool:
        """A torque-actuated rigid body (Chapter 3's spacecraft) flies here: a rigid-body formation is
        loaded. It has no thrust, takeoff or landing; outside its law it drifts without torque."""
        return self.member.attitude is not None

    def use_body(self, body: RigidBodyParams) -> None:
        """The body the flight software models from now on (a formation's vehicle's)."""
        self._body = body

    @property
    def body(self) -> RigidBodyParams:
        """The body the flight software models (mass, inertia, gravity): the VEH_* parameters', or a
        formation's vehicle's. The simulator's own is its business (in SITL, built from the same)."""
        return self._body

    @property
    def x(self) -> np.ndarray:
        """The state estimate (13,) the flight software flies on and telemetry reports (PX4 reports its
        estimator's, not the simulator's truth): :attr:`est`."""
        return self.est

    @property
    def est(self) -> np.ndarray:
        """The estimate (13,) of the plant's latest sensor sample (the direct estimate: what the next
        period's law flies on)."""
        return self.plant.sample[0:13]

    def apply_control_params(self) -> None:
        p = self.params
        self.ctrl_rate = p["CTL_RATE_HZ"]
        self.dt_ctrl = 1.0 / self.ctrl_rate
        self.n_sub = max(1, int(round(PHYSICS_RATE_HZ / self.ctrl_rate)))
        self.law_id = LAWS["thm4.1" if int(p["CTL_LAW"]) == 1 else "thm4.2"].law_id
        j = np.diag(self.body.inertia_kg_m2)
        axis = (cond.matched_rate_gain(p["CTL_KOMEGA"], j, self.dt_ctrl) if p["CTL_DAMP_MATCH"] else
                np.full(3, p["CTL_KOMEGA"]))
        # every declared gain of either tracking law from its CTL_* parameter (the unused ones too:
        # the packed gain row is the same whichever law flies)
        self.gains = make_gains(self.body.mass_kg, self.body.inertia_kg_m2, self.body.gravity_m_s2, axis,
                                **{g.name: p[gain_param(g.name)] for g in LAWS["thm4.2"].gains})
        self.gain_row = pack_gains(self.gains)
        self.k_axis = np.asarray(self.gains.k_omega_axis, float)
        self.limits = Limits(p["MPC_XY_VEL_MAX"], p["MPC_Z_VEL_MAX_UP"], p["MPC_Z_VEL_MAX_DN"], p["MPC_ACC_MAX"],
                             p["MPC_JERK_MAX"])
        self.limits_arr = self._limits_array()
        b = self.body
        self.tracking = TrackingController(self.law_id, self.gain_row, b.inertia_kg_m2, b.inertia_inv, self.k_axis,
                                           self.limits_arr, self.current_mixer(), self.dt_ctrl,
                                           mc_gains=pack_mc_gains(p.values))

    def current_mixer(self) -> Mixer:
        """The mixer for the actuators the plant takes (its airframe; rebuilt when that changes)."""
        af = self.plant.airframe
        if af != self._airframe:
            self._airframe = af
            self.mixer = af.mixer()
        return self.mixer

    def _limits_array(self) -> np.ndarray:
        lim = self.limits
        return np.array([lim.vel_xy, lim.vel_up, lim.vel_down, lim.acc, lim.jerk])

    @property
    def modes(self) -> FlightModes:
        """The mode state machine (the commander's)."""
        return self.commander.modes

    def check_params(self, values: dict[str, float]) -> list[cond.Verdict]:
        """The conditions the tracking law needs, for a candidate set of parameter values."""
        return tracking_checks(values, self.body)

    def _extra_param_check(self, name: str, value: float) -> str | None:
        cand = dict(self.params.values)
        cand[name] = value
        bad = [v for v in self.check_params(cand) if not v.passed]
        if bad:
            return f"{name}={value:g} refused: {bad[0].equation}: {bad[0].detail}"
        if self.modes.armed and name in ("CTL_LAW", "CTL_RATE_HZ", "VEH_MASS"):
            return f"{name} cannot change while armed"
        return None

    def pre_arm_ok(self) -> tuple[bool, str]:
        if self.initialising:
            return False, self.initialising
        # the loop-rate check takes eigenvalues: evaluate once per set of parameter values, not at
        # every SYS_STATUS (a swarm sending those together stalled both cores for milliseconds)
        key = tuple(self.params.values.items())
        if self._prearm[0] != key:
            bad = [v for v in self.check_params(self.params.values) if not v.passed]
            self._prearm = (key, (False, f"{bad[0].equation}: {bad[0].detail}") if bad else (True, ""))
        return self._prearm[1]

    # ------------------------------------------------------------------------------ events
    def say(self, severity: int, text: str) -> None:
        """Report ``text`` to every link (STATUSTEXT; a long text in chunks, as MAVLink reassembles
        them) and to the events log."""
        self.statustexts.append((severity, text))
        self.flight_log.event(self.sim_t, severity, text)

    # ------------------------------------------------------------------------------ the loop
    def control_batch(self, n: int) -> None:
        """``n`` control periods: the mode logic once, then sensors, reference, law and physics n
        times in one compiled call (the target is held over the batch, at most a few ms)."""
        if n <= 0:
            return
        if self.rigid_body:
            self.plant.hold(np.zeros(4), n, self.dt_ctrl)
            self.cmd = np.zeros(4)
            self.actuators = np.zeros(4)
            self.after_periods(n, self.dt_ctrl)
            return
        self.mode_logic()
        fm = self.modes
        ctl = self.tracking
        ctl.target_pos, ctl.target_vel = target_arrays(fm.target_pos, fm.target_vel)
        ctl.flying = flying = fm.flying
        ctl.level, ctl.sp = fm.level, fm.setpoint
        ctl.idle_thrust_n = 0.1 * self.body.mass_kg * self.body.gravity_m_s2 if fm.armed else 0.0
        ctl.aux, ctl.ref, ctl.limits, ctl.mixer = self.aux, self.ref, self.limits_arr, self.current_mixer()
        self.plant.run(ctl, n)
        self.aux, self.ref, self.cmd, self.actuators = ctl.aux, ctl.ref, ctl.cmd, ctl.u
        if flying:
            self.margin = ctl.margin
        elif not fm.landed and not fm.armed and self.plant.landed:
            fm.landed = True  # a fall (motors stopped in the air) ends on the ground
            self.say(m.MAV_SEVERITY_CRITICAL, "fell to the ground")
        self.rotor_saturated = ctl.saturated
        self.after_periods(n, self.dt_ctrl)
        self.formation.after_tracking_batch()

    def after_periods(self, n: int, dt: float) -> None:
        """Bookkeeping after ``n`` periods of ``dt`` s (either law): crash check, battery, clock, log."""
        if self.plant.crashes != self._crashes_seen:
            self._crashes_seen = self.plant.crashes
            self._crashed(self.plant.crash_reason)
        elif not math.isfinite(float(self.est.sum())):  # NaN and inf propagate through a sum
            self._estimate_lost()
        self._battery()
        self.sim_t += n * dt
        self.stats.periods += n
        self._write_log_row()

    def mode_logic(self, formation: bool = False) -> None:
        """The mode machine (not in formation: the law owns the target) and the failsafes, once per
        batch. A fault in them must not stop the loop: it is reported and the vehicle holds (in the
        air) where the reference is."""
        fm = self.modes
        try:
            if not formation and (fm.flying or (fm.armed and (fm.touchdown_t is not None or fm.mode in MANUAL_MODES))):
                est = self.est
                for e in self.commander.update_modes(self.sim_t, est[0:3], est[3:6], est[6:10]):
                    self._mode_event(e)
            if self.sim_t >= self._next_failsafe_t:  # 20 Hz of sim time, as often as they need
                self._next_failsafe_t = self.sim_t + FAILSAFE_PERIOD_S
                for e in self.commander.tick(self.sim_t):
                    self._mode_event(e)
        except Exception as e:  # noqa: BLE001 - the loop flies on; the fault is reported
            self.loop_faults += 1
            self.say(m.MAV_SEVERITY_CRITICAL, f"mode logic fault ({type(e).__name__}: {e}); holding")
            if fm.flying:
                self.leave_formation()  # in formation: the reference restarts where the vehicle is
                fm.mode = Mode.HOLD
                fm.target_pos = np.array(self.ref[0], float)
                fm.target_vel = None

    def _manual_fallback(self, act: int) -> Mode | None:
        """COM_OBL_RC_ACT 0-2's manual mode, if the sticks are there (else None: NAV_RCL_ACT)."""
        if not self.commander.manual.present(self.sim_t):
            return None
        return (Mode.POSCTL, Mode.ALTCTL, Mode.STABILIZED)[act]

    def _write_log_row(self) -> None:
        fm = self.modes
        self.flight_log.row(self.sim_t, fm.mode.value, fm.armed, fm.landed, self.x, self.ref, self.cmd,
                            float(self.rotor_outputs_n().sum()), self.margin)

    def rotor_outputs_n(self) -> np.ndarray:
        """Each rotor's thrust (4,) N the last actuator command asked for (ACTUATOR_OUTPUT_STATUS)."""
        return rotor_outputs_n(self.current_mixer(), self.actuators)

    # -------------------------------------------------------------------- formation (the mode's: self.formation)
    def engage_formation(self, t0: float | None = None, aux: np.ndarray | None = None) -> tuple[bool, str]:
        return self.formation.engage(t0, aux)

    def leave_formation(self) -> None:
        self.formation.leave()

    def formation_batch(self, n: int, newest_s: float = math.inf) -> None:
        self.formation.batch(n, newest_s)

    def place_at_home(self, pos_ned_m: np.ndarray) -> None:
        """On the ground at ``pos_ned_m`` (the swarm's frame), which becomes home (RTL, HOME_POSITION)."""
        if not self.modes.landed:
            raise ValueError("the vehicle is flying")
        self.plant.reset(initial_state(np.asarray(pos_ned_m, float)))
        self.modes.home_ned_m = np.array(pos_ned_m, float)

    def begin_flight(self) -> None:
        """Lift-off: the reference starts at rest where the vehicle is, the law's states at zero."""
        self.ref = np.zeros((5, 3))
        self.ref[0] = self.x[0:3]
        self.aux[:] = 0.0

    def _crashed(self, why: str) -> None:
        """The simulator reset the body after a crash: the flight starts over, on the ground, disarmed."""
        self.say(m.MAV_SEVERITY_CRITICAL, f"crash: {why}; the simulator reset the vehicle")
        self.commander.modes = FlightModes(self.modes.home_ned_m.copy())
        self.member.leave()
        self.begin_flight()

    def _estimate_lost(self) -> None:
        """A non-finite estimate (an outside simulator's sensors): nothing can fly on it; the motors
        stop, once, and the reference restarts where the next finite sample puts the vehicle."""
        if self.modes.armed:
            ok, text = self.commander.disarm(force=True)
            self.say(m.MAV_SEVERITY_EMERGENCY, f"estimate non-finite (the simulator's sensors): motors stopped; {text}")
            self.member.leave()
        self.aux[:] = 0.0

    def _battery(self) -> None:
        """The plant drains its battery; an empty one stops the motors, whatever the failsafes said."""
        if self.modes.armed and self.plant.battery.remaining <= 0.0:
            ok, text = self.commander.disarm(force=True)
            self.say(m.MAV_SEVERITY_EMERGENCY, f"battery empty: motors stopped; {text}")

    def battery_remaining(self) -> float:
        """State of charge, 0..1 (the plant's battery)."""
        return self.plant.battery.remaining

    @property
    def battery_used_mah(self) -> float:
        return self.plant.battery.used_mah

    @property
    def fence(self) -> Fence:
        return self.navigator.fence

    def fence_breach(self, pos_ned_m: np.ndarray) -> str | None:
        """See :meth:`autopilot.navigator.Navigator.fence_breach`."""
        return self.navigator.fence_breach(pos_ned_m)

    def battery_state(self) -> tuple[float, float, int]:
        """(volts, amps, percent remaining) of the plant's battery."""
        b = self.plant.battery
        return b.volts, b.current_a, int(round(100 * b.remaining))

    def _mode_event(self, e) -> None:
        if e.kind == "item_reached":
            for link in self.links:
                link.send(link.mav.mission_item_reached_encode(e.seq))
        elif e.kind == "mission_current":
            self.mission.current = e.seq
            for link in self.links:
                self.server.send_mission_current(link)
        elif e.kind == "speed":
            ok, text = self.set_speed(e.speed_kind, e.value)
            self.say(m.MAV_SEVERITY_INFO, f"mission: {text}")
        elif e.text:
            sev = {"warning": m.MAV_SEVERITY_WARNING, "critical": m.MAV_SEVERITY_CRITICAL}.get(e.kind,
                                                                                                m.MAV_SEVERITY_INFO)
            self.say(sev, e.text)

    def serve(self, links: list, now: float) -> None:
        """The loop body both clocks share: the readable links' messages (a message never stops the
        vehicle: a handler that raises is counted and reported), the pending formation switch, the
        upload receiver's retries."""
        for link in links:
            for msg in link.receive(now):
                try:
                    self.handle(msg, link, now)
                except Exception as e:  # noqa: BLE001 - reported, the vehicle flies on
                    link.stats.rx_handler_errors += 1
                    self.say(m.MAV_SEVERITY_ERROR, f"bad {msg.get_type()}: {e}")
        for out in self.formation_server.tick(now):
            self.links[0].send(out)
        self.plant.idle()

    def warm_up(self) -> None:
        """Load the compiled kernel (from the disk cache) before the clock starts, on copies; then
        move every object made so far out of the garbage collector's reach: a full collection
        over the imported libraries holds the GIL for milliseconds, which the bus callbacks and
        the loop would otherwise wait out."""
        self.load_kernels()
        gc.collect()
        gc.freeze()

    def load_kernels(self) -> None:
        if self.member.config is not None:
            self.member.warm_up(self.plant, self.member.config.aux0 if self.rigid_body else self.aux, self.x,
                                self.body.inertia_kg_m2, self.current_mixer())
        if self.rigid_body:
            self.plant.hold(np.zeros(4), 0, self.dt_ctrl)
            return
        ctl = self.tracking
        ctl.target_pos, ctl.target_vel = target_arrays(None, None)
        ctl.aux, ctl.ref, ctl.mixer = self.aux, self.ref, self.current_mixer()
        for flying in (False, True):
            ctl.flying = flying
            self.plant.warm_up(ctl)

    def stop(self, *_: object) -> None:
        self.stop_requested = True

    def loop_report(self) -> dict:
        """Wall-clock behaviour of the loop so far (:func:`autopilot.loop_stats.loop_report`)."""
        return loop_report(self)

    def close(self) -> None:
        write_loop_stats(self.state_dir, self.loop_report())
        for link in self.links:
            link.close()
        self.plant.close()
        self.member.close()
        self.flight_log.close()
        self.params.save()

    # ------------------------------------------------------------------------------ telemetry
    def load_fraction(self) -> float:
        """Share of wall time the loop has been busy since the start (SYS_STATUS load)."""
        return self.stats.busy_s / max(1e-9, time.monotonic() - self.started_s)

    # ------------------------------------------------------------------------------ MAVLink (the server's)
    def send_streams(self, t: float | None = None) -> None:
        """See :meth:`autopilot.mavlink.server.MavlinkServer.send_streams`."""
        self.server.send_streams(t)

    def time_boot_ms(self) -> int:
        return streams.time_boot_ms(self)

    def encode(self, link: MavLink, msg_id: int):
        """Message ``msg_id`` for this vehicle's state as ``link`` would send it (None: none)."""
        return streams.encode(self, link.mav, msg_id)

    def handle(self, msg, link: MavLink, now: float) -> None:
        self.server.handle(msg, link, now)

    def _param_changed(self, name: str) -> None:
        """A parameter was set: apply it where it acts."""
        if name.startswith(("SIM_", "BAT_")):
            self.plant.apply_params(self.params.values)
        if name.startswith(("CTL_", "MPC_", "MC_", "VEH_", "SIM_")):
            self.apply_control_params()
        if name == "TEL_RATE_HZ":
            self.streams.reschedule()

    def _stop_point(self) -> np.ndarray:
        """Where the reference comes to rest if braked now (keeps hold entry smooth)."""
        v = self.ref[1]
        a = max(0.5, self.limits.acc)
        return self.ref[0] + v * np.linalg.norm(v) / (2 * a)

    def set_speed(self, kind: int, speed_m_s: float) -> tuple[bool, str]:
        """DO_CHANGE_SPEED: the reference's horizontal (kind 0, 1), climb (2) or descent (3) speed,
        up to its MPC_* parameter; the flight's setting, not persisted (as PX4)."""
        p = self.params
        cap, attr = {0: (p["MPC_XY_VEL_MAX"], "vel_xy"), 1: (p["MPC_XY_VEL_MAX"], "vel_xy"),
                     2: (p["MPC_Z_VEL_MAX_UP"], "vel_up"), 3: (p["MPC_Z_VEL_MAX_DN"], "vel_down")}[kind]
        v = min(speed_m_s, cap)
        setattr(self.limits, attr, v)
        self.limits_arr = self._limits_array()
        return True, f"speed {v:.1f} m/s" + (f" (limit {cap:g})" if speed_m_s > cap else "")

    def sync_mission(self, force: bool = False) -> None:
        """See :meth:`autopilot.navigator.Navigator.sync`."""
        self.navigator.sync(force)


def _open_bus(*args, **kwargs):
    """A formation bus session (zenoh is imported with the first formation, not with the vehicle)."""
    from .swarm.bus import FormationBus

    return FormationBus(*args, **kwargs)


def vehicle_state_dir(state_dir: Path | None, sysid: int) -> Path:
    """A vehicle's folder (parameters, flight logs, loop statistics) under the swarm's state folder
    (default ``$SITL_STATE_DIR`` or ``./sitl_state``)."""
    return Path(state_dir or os.environ.get("SITL_STATE_DIR", "sitl_state")) / f"vehicle-{sysid}"
