"""The commander: modes and arming with PX4's semantics, over the mode state machine.

What a command or a mode request does, whoever sent it (the MAVLink command table, SET_MODE, the
formation protocol, a failsafe): arming behind the pre-arm checks, takeoff and mission requested
on the ground before arming (as QGroundControl's Takeoff and Start Mission buttons do: PX4 switches
mode first and the climb starts when the vehicle arms), land, return, hold, reposition, offboard,
formation. Pure: time and the estimate come in as arguments or callables; the results are
``(accepted, text)`` and the vehicle turns them into COMMAND_ACK and STATUSTEXT.

Failsafes plug in at :attr:`Commander.failsafes`: each is called every loop pass with the
mode state and the sim time, and returns None or the mode to switch to with the reason.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .failsafe import FailsafeAction
from .manual import ManualFlight
from .modes import MANUAL_MODES, FlightModes, Mode, ModeEvent

FORCE_DISARM_MAGIC = 21196  # COMPONENT_ARM_DISARM param2: disarm in the air (the vehicle falls)
TAKEOFF_THROTTLE = 0.3  # a manual mode lifts off with the throttle stick above this (PX4's threshold)
LANDED_THROTTLE = -0.5  # ... and lands on the ground with the stick below this, still, for 0.5 s


Failsafe = Callable[[FlightModes, float], "FailsafeAction | None"]


class Commander:
    """Turns requests into mode changes. ``params`` is read for MIS_TAKEOFF_ALT, RTL_RETURN_ALT, RTL_TYPE,
    MPC_LAND_SPEED, NAV_ACC_RAD, COM_DISARM_LAND; ``pre_arm()`` -> (ok, why); ``position()`` -> the
    position estimate (NED m); ``stop_point()`` -> where the reference comes to rest if braked now;
    ``on_liftoff()`` is called when the vehicle leaves the ground (the reference restarts there);
    ``engage_formation()`` -> (ok, why) and ``leave_formation()`` switch the formation law in/out;
    ``sim_time()`` -> the vehicle's sim time (s)."""

    def __init__(self, modes: FlightModes, params, pre_arm: Callable[[], tuple[bool, str]],
                 position: Callable[[], np.ndarray], stop_point: Callable[[], np.ndarray],
                 on_liftoff: Callable[[], None], engage_formation: Callable[[], tuple[bool, str]],
                 leave_formation: Callable[[], None], sim_time: Callable[[], float]) -> None:
        self.modes = modes
        self.params = params
        self.pre_arm = pre_arm
        self.position = position
        self.stop_point = stop_point
        self.on_liftoff = on_liftoff
        self.engage_formation = engage_formation
        self.leave_formation = leave_formation
        self.sim_time = sim_time
        self.failsafes: list[Failsafe] = []
        self.manual = ManualFlight(params)  # the sticks and the manual modes' locks
        self._manual_t: float | None = None

    # ------------------------------------------------------------------------------ helpers
    def _lifting(self, was_landed: bool, result: tuple[bool, str]) -> tuple[bool, str]:
        if result[0] and was_landed and not self.modes.landed:
            self.on_liftoff()
        return result

    # ------------------------------------------------------------------------------ requests
    def arm(self) -> tuple[bool, str]:
        """Arm on the ground behind the pre-arm checks; a takeoff or mission requested before
        arming starts now."""
        fm = self.modes
        pre_ok, why = self.pre_arm()
        pending = fm.mode if fm.landed and not fm.armed else None
        ok, text = fm.arm(pre_ok)
        if not pre_ok:
            return False, f"arm refused: {why}"
        if not ok:
            return ok, text
        fm.touchdown_t = None  # a new flight: the auto-disarm timer of the last landing is gone
        if pending == Mode.TAKEOFF:
            return self._lifting(True, fm.takeoff(self.position(), fm.takeoff_alt_m))
        if pending == Mode.MISSION:
            if fm.mission:
                return self._lifting(True, fm.start_mission(self.position()))
            fm.mode = Mode.READY  # the mission was cleared since MISSION was selected
        return ok, text

    def disarm(self, force: bool = False) -> tuple[bool, str]:
        """Disarm on the ground; ``force`` in the air too: the motors stop and the vehicle falls
        (it is landed when the plant reports ground contact, not before)."""
        fm = self.modes
        flying = fm.flying
        ok, text = fm.disarm(force=force)
        if ok and flying:
            self.leave_formation()
            return ok, "disarmed in the air: falling"
        return ok, text

    def takeoff(self, alt_m: float) -> tuple[bool, str]:
        """Climb to ``alt_m`` above home. Disarmed on the ground: TAKEOFF is selected and the climb
        starts on arming (PX4; QGroundControl sends NAV_TAKEOFF first, then arms)."""
        fm = self.modes
        if not (math.isfinite(alt_m) and alt_m > 0):
            return False, f"takeoff refused: altitude {alt_m}"
        if not fm.armed:
            if not fm.landed:
                return False, "takeoff refused: disarmed in the air"
            self.leave_formation()
            fm.mode = Mode.TAKEOFF
            fm.takeoff_alt_m = alt_m
            return True, f"takeoff to {alt_m:.1f} m when armed"
        self.leave_formation()
        return self._lifting(fm.landed, fm.takeoff(self.position(), alt_m))

    def land(self) -> tuple[bool, str]:
        self.leave_formation()
        return self.modes.land(self.position())

    def rtl(self) -> tuple[bool, str]:
        self.leave_formation()
        self.modes.rtl_type = int(self.params["RTL_TYPE"])
        return self.modes.rtl(self.position(), self.params["RTL_RETURN_ALT"])

    def hold(self) -> tuple[bool, str]:
        """HOLD where the reference comes to rest; on the ground (PX4's Hold there) stay READY."""
        self.leave_formation()
        fm = self.modes
        if fm.landed:
            fm.mode = Mode.READY
            return True, "hold (on the ground)"
        return fm.hold(self.position(), self.stop_point())

    def goto(self, pos_ned_m: np.ndarray) -> tuple[bool, str]:
        self.leave_formation()
        return self.modes.goto(pos_ned_m)

    def start_mission(self) -> tuple[bool, str]:
        """MISSION: armed, fly the mission from the current item (lifting off if on the ground);
        disarmed on the ground, MISSION is selected and the mission starts on arming (PX4;
        QGroundControl's Start Mission switches mode, then arms)."""
        fm = self.modes
        if not fm.mission:
            return False, "no mission"
        self.leave_formation()
        if not fm.armed:
            if not fm.landed:
                return False, "mission refused: disarmed in the air"
            fm.mode = Mode.MISSION
            return True, "mission starts when armed"
        return self._lifting(fm.landed, fm.start_mission(self.position()))

    def request_mode(self, mode: Mode) -> tuple[bool, str]:
        """A mode change (DO_SET_MODE, SET_MODE, a failsafe)."""
        fm = self.modes
        if mode == fm.mode:
            return True, ""
        if mode == Mode.FORMATION:
            return self.engage_formation()
        if mode == Mode.HOLD:
            return self.hold()
        if mode == Mode.LAND:
            return self.land()
        if mode == Mode.RTL:
            return self.rtl()
        if mode == Mode.TAKEOFF:
            return self.takeoff(self.params["MIS_TAKEOFF_ALT"])
        if mode == Mode.MISSION:
            return self.start_mission()
        if mode == Mode.OFFBOARD:
            self.leave_formation()
            return self._lifting(fm.landed, fm.start_offboard(self.sim_time(), self.params["COM_OF_LOSS_T"]))
        if mode in MANUAL_MODES:
            if not self.manual.present(self.sim_time()):
                return False, f"{mode.value} refused: no manual control (MANUAL_CONTROL)"
            self.leave_formation()
            fm.mode = mode
            self.manual.reset()
            return True, mode.value
        if mode == Mode.READY:
            if not fm.landed:
                return False, "READY only on the ground"
            self.leave_formation()
            fm.mode = Mode.READY
            return True, "ready"
        return False, "unsupported"

    # ------------------------------------------------------------------------------ the loop
    def tick(self, t_s: float) -> list[ModeEvent]:
        """Run the failsafes at sim time ``t_s`` (every loop pass); returns the events to report."""
        events: list[ModeEvent] = []
        self.modes.rtl_type = int(self.params["RTL_TYPE"])  # a mission's RTL item goes where RTL would
        for check in self.failsafes:
            action = check(self.modes, t_s)
            if action is None:
                continue
            if action.disarm:
                ok, text = self.disarm(force=True)
                events.append(ModeEvent("critical", f"failsafe: {action.reason}: motors stopped"
                                        + ("" if self.modes.landed else " (falling)")))
            elif action.mode is None:
                events.append(ModeEvent("warning", action.reason))
            elif action.mode != self.modes.mode:
                ok, text = self.request_mode(action.mode)
                events.append(ModeEvent("critical", f"failsafe: {action.reason}: "
                                                    f"{action.mode.value if ok else 'refused: ' + text}"))
        return events

    def update_modes(self, t_s: float, est_pos: np.ndarray, est_vel: np.ndarray,
                     est_quat: np.ndarray | None = None) -> list[ModeEvent]:
        """The mode machine's own progress (takeoff done, waypoints, landing, auto-disarm); in a
        manual mode the sticks' setpoint (``est_quat`` the attitude estimate, xyzw)."""
        p = self.params
        if self.modes.mode in MANUAL_MODES:
            return self._manual_step(t_s, est_pos, est_vel, np.array([0.0, 0.0, 0.0, 1.0]) if est_quat is None
                                     else est_quat)
        self._manual_t = None
        return self.modes.update(t_s, est_pos, est_vel, p["MPC_LAND_SPEED"], p["NAV_ACC_RAD"], p["COM_DISARM_LAND"])

    def _manual_step(self, t_s: float, est_pos: np.ndarray, est_vel: np.ndarray,
                     est_quat: np.ndarray) -> list[ModeEvent]:
        """A manual mode's batch: lift-off on the throttle stick, PX4's land detection (on the ground,
        still, the stick low for 0.5 s) and auto-disarm, the sticks' setpoint."""
        fm, mf = self.modes, self.manual
        dt = 0.0 if self._manual_t is None else min(0.1, max(0.0, t_s - self._manual_t))
        self._manual_t = t_s
        ev: list[ModeEvent] = []
        throttle = mf.sticks.throttle
        if fm.landed:
            if fm.armed and throttle > TAKEOFF_THROTTLE:
                fm.landed = False
                fm.touchdown_t = None
                self.on_liftoff()
                mf.reset()
        elif est_pos[2] > fm.home_ned_m[2] - 0.08 and abs(est_vel[2]) < 0.15 and throttle < LANDED_THROTTLE:
            if fm.touchdown_t is None:
                fm.touchdown_t = t_s
            elif t_s - fm.touchdown_t > 0.5:
                fm.landed = True
                ev.append(ModeEvent("landed", "landed"))
        else:
            fm.touchdown_t = None
        delay = self.params["COM_DISARM_LAND"]
        if fm.landed and fm.armed and fm.touchdown_t is not None and delay > 0 and t_s - fm.touchdown_t > delay + 0.5:
            fm.disarm()
            fm.touchdown_t = None
            ev.append(ModeEvent("disarm", "disarmed after landing"))
        fm.manual_level, fm.manual_sp = mf.setpoint(fm.mode.value, t_s, dt, est_pos, est_vel, est_quat)
        return ev
