"""Failsafes with PX4's parameters and meanings (``commander/failsafe``): each one a small check of
the mode state at a sim time that the commander runs every loop pass
(:attr:`autopilot.flight.commander.Commander.failsafes`); none imports the commander.

- :class:`DataLinkLoss`: no ground-station heartbeat for COM_DL_LOSS_T, once one has been seen
  (NAV_DLL_ACT: hold, return, land, or terminate/disarm = the motors stop; COM_DLL_EXCEPT exempts
  missions, the auto modes, offboard).
- :class:`BatteryFailsafe`: the remaining charge below BAT_LOW_THR / BAT_CRIT_THR / BAT_EMERGEN_THR
  (strictly), the level only rising while armed; COM_LOW_BAT_ACT: 0 warn, 2 land at critical,
  3 return at critical and land at emergency. A level already reached when the vehicle armed only
  warns.
- :class:`OffboardLoss`: in OFFBOARD, no accepted setpoint for COM_OF_LOSS_T; COM_OBL_RC_ACT: 3
  return, 4 land, 5 hold, 6 terminate, 7 disarm; 0-2 (PX4's Position, Altitude, Stabilized) need
  manual control, so without it NAV_RCL_ACT acts, as PX4 falls back. The vehicle goes back to
  OFFBOARD when the setpoints resume and nobody has changed the mode meanwhile (PX4 keeps OFFBOARD
  as the user's intention).
- :class:`ManualControlLoss`: in a manual mode (which needs the sticks), no MANUAL_CONTROL for
  COM_RC_LOSS_T: NAV_RCL_ACT (1 hold, 2 return, 3 land, 5 terminate, 6 disarm).
- :class:`GeofenceFailsafe`: a breach of the fence (GF_MAX_HOR_DIST / GF_MAX_VER_DIST about home,
  and the uploaded polygons and circles, given as a predicate) acted on with GF_ACTION: 0 none,
  1 warn, 2 hold, 3 return, 4 terminate, 5 land.

As PX4: a failsafe acts when its condition starts (an edge); a user's mode change afterwards is a
takeover and the failsafe does not act again until its condition has cleared and come back; the
vehicle keeps the action when the condition clears (a regained link does not undo a return).
Disarmed, nothing acts. Pure: time and state come in through callables; nothing here does I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .modes import MANUAL_MODES, FlightModes, Mode

# NAV_DLL_ACT, GF_ACTION, COM_LOW_BAT_ACT values (PX4's enums)
DLL_ACTIONS = {0: None, 1: Mode.HOLD, 2: Mode.RTL, 3: Mode.LAND, 5: "terminate", 6: "disarm"}
GF_ACTIONS = {0: None, 1: "warn", 2: Mode.HOLD, 3: Mode.RTL, 4: "terminate", 5: Mode.LAND}
LOW_BAT_ACTIONS = {0, 2, 3}
# COM_DLL_EXCEPT bits: the modes in which a data link loss does not act
DLL_EXCEPT_MISSION, DLL_EXCEPT_AUTO, DLL_EXCEPT_OFFBOARD = 1, 2, 4
AUTO_MODES = (Mode.TAKEOFF, Mode.HOLD, Mode.RTL, Mode.LAND, Mode.MISSION)
# COM_OBL_RC_ACT (0-2: the manual modes Position, Altitude, Stabilized) and NAV_RCL_ACT values
OBL_ACTIONS = {3: Mode.RTL, 4: Mode.LAND, 5: Mode.HOLD, 6: "terminate", 7: "disarm"}
RCL_ACTIONS = {1: Mode.HOLD, 2: Mode.RTL, 3: Mode.LAND, 5: "terminate", 6: "disarm"}



@dataclass(frozen=True)
class FailsafeAction:
    """What a failsafe asks for: switch to ``mode`` (HOLD, RTL, LAND), or stop the motors
    (``disarm``: PX4's terminate and disarm actions; in the air the vehicle falls), or only say
    ``reason`` (``mode`` None)."""

    mode: Mode | None
    reason: str
    disarm: bool = False


def _action(kind, reason: str) -> FailsafeAction | None:
    if kind is None:
        return None
    if kind == "warn":
        return FailsafeAction(None, reason)
    if kind in ("terminate", "disarm"):
        return FailsafeAction(None, reason, disarm=True)
    return FailsafeAction(kind, reason)


class DataLinkLoss:
    """Ground-station link loss. ``last_gcs_heartbeat()`` -> the wall time (s) of the last heartbeat
    from a ground station (None: none yet); ``wall()`` -> wall time now (s, same clock)."""

    def __init__(self, params, last_gcs_heartbeat: Callable[[], float | None], wall: Callable[[], float]) -> None:
        self.params = params
        self.last_gcs_heartbeat = last_gcs_heartbeat
        self.wall = wall
        self.lost = False

    def __call__(self, modes: FlightModes, t_s: float) -> FailsafeAction | None:
        p = self.params
        last = self.last_gcs_heartbeat()
        if last is None:
            return None  # PX4: only once a ground station has been connected
        lost = self.wall() - last > p["COM_DL_LOSS_T"]
        if lost == self.lost:
            return None
        self.lost = lost
        if not lost:
            return FailsafeAction(None, "GCS connection regained")
        reason = "connection to GCS lost"
        fm = modes
        kind = DLL_ACTIONS.get(int(p["NAV_DLL_ACT"]))
        exempt = int(p["COM_DLL_EXCEPT"])
        if (kind is None or not fm.flying or fm.mode == Mode.LAND
                or (exempt & DLL_EXCEPT_MISSION and fm.mode == Mode.MISSION)
                or (exempt & DLL_EXCEPT_AUTO and fm.mode in AUTO_MODES)
                or (exempt & DLL_EXCEPT_OFFBOARD and fm.mode == Mode.OFFBOARD)):
            return FailsafeAction(None, reason)
        return _action(kind, reason)


class BatteryFailsafe:
    """Low, critical and emergency battery. ``remaining()`` -> the state of charge (0..1)."""

    def __init__(self, params, remaining: Callable[[], float]) -> None:
        self.params = params
        self.remaining = remaining
        self.level = 0  # index into BATTERY_LEVELS
        self.armed_level = 0  # the level when the vehicle armed (only warns)
        self.was_armed = False

    def level_now(self) -> int:
        p = self.params
        r = self.remaining()
        if r < p["BAT_EMERGEN_THR"]:
            return 3
        if r < p["BAT_CRIT_THR"]:
            return 2
        if r < p["BAT_LOW_THR"]:
            return 1
        return 0

    def __call__(self, modes: FlightModes, t_s: float) -> FailsafeAction | None:
        fm = modes
        now = self.level_now()
        if not fm.armed:
            self.was_armed = False
            self.level = now  # disarmed: follows the battery, never acts
            return None
        if not self.was_armed:
            self.was_armed = True
            self.armed_level = now
            self.level = now
        if now <= self.level:
            return None  # armed: the level only rises
        self.level = now
        pct = 100 * self.remaining()
        reason = {1: f"low battery ({pct:.0f} %), return advised", 2: f"critical battery ({pct:.0f} %), land now",
                  3: f"emergency battery ({pct:.0f} %), land immediately"}[now]
        act = int(self.params["COM_LOW_BAT_ACT"])
        if now <= self.armed_level or not fm.flying or now == 1 or act == 0:
            return FailsafeAction(None, reason)
        mode = Mode.LAND if act == 2 or now == 3 else Mode.RTL
        if mode == Mode.RTL and fm.mode in (Mode.RTL, Mode.LAND):
            return FailsafeAction(None, reason)  # already returning or landing
        return FailsafeAction(mode, reason)


class OffboardLoss:
    """The offboard stream's loss. ``manual_mode(k)`` -> the manual mode COM_OBL_RC_ACT ``k`` (0-2)
    falls back to, or None when there is no manual control (then NAV_RCL_ACT)."""

    def __init__(self, params, manual_mode: Callable[[int], Mode | None] = lambda k: None) -> None:
        self.params = params
        self.manual_mode = manual_mode
        self.fallback: Mode | None = None  # the mode the loss put the vehicle in (None: none pending)

    def __call__(self, modes: FlightModes, t_s: float) -> FailsafeAction | None:
        p = self.params
        fresh = t_s - modes.offboard_last_t <= p["COM_OF_LOSS_T"]
        if modes.mode == Mode.OFFBOARD:
            self.fallback = None
            if fresh or not modes.flying:
                return None
            act = int(p["COM_OBL_RC_ACT"])
            kind = OBL_ACTIONS.get(act) if act > 2 else self.manual_mode(act)
            if kind is None:
                kind = RCL_ACTIONS.get(int(p["NAV_RCL_ACT"]), Mode.HOLD)
            action = _action(kind, "offboard setpoints lost")
            if action is not None and action.mode is not None:
                self.fallback = action.mode
            return action
        if self.fallback is None:
            return None
        if modes.mode != self.fallback or not modes.flying:
            self.fallback = None  # a takeover (or the flight ended): OFFBOARD is no longer wanted
            return None
        if fresh:
            self.fallback = None
            return FailsafeAction(Mode.OFFBOARD, "offboard setpoints resumed")
        return None


class ManualControlLoss:
    """The sticks' loss in a manual mode. ``present(t_s)`` -> sticks came within COM_RC_LOSS_T."""

    def __init__(self, params, present: Callable[[float], bool]) -> None:
        self.params = params
        self.present = present

    def __call__(self, modes: FlightModes, t_s: float) -> FailsafeAction | None:
        if modes.mode not in MANUAL_MODES or not modes.armed or self.present(t_s):
            return None
        if modes.landed:  # on the ground in a manual mode with no sticks: stay there
            return FailsafeAction(None, "manual control lost", disarm=True)
        return _action(RCL_ACTIONS.get(int(self.params["NAV_RCL_ACT"]), Mode.RTL), "manual control lost")


class GeofenceFailsafe:
    """A breach of the geofence. ``breach()`` -> None inside the fence, else why (e.g. "5.2 m beyond
    GF_MAX_HOR_DIST"), for the current position."""

    def __init__(self, params, breach: Callable[[], str | None]) -> None:
        self.params = params
        self.breach = breach
        self.breached = False

    def __call__(self, modes: FlightModes, t_s: float) -> FailsafeAction | None:
        why = self.breach() if modes.flying else None
        if (why is not None) == self.breached:
            return None
        self.breached = why is not None
        if why is None:
            return FailsafeAction(None, "back inside the geofence")
        kind = GF_ACTIONS.get(int(self.params["GF_ACTION"]))
        if kind is None:
            return None
        if kind == Mode.RTL and modes.mode in (Mode.RTL, Mode.LAND):
            kind = "warn"
        return _action(kind, f"geofence breached: {why}")


def max_distance_breach(params, pos_ned_m: np.ndarray, home_ned_m: np.ndarray) -> str | None:
    """GF_MAX_HOR_DIST / GF_MAX_VER_DIST about home (0: off), as PX4: breached at >= the limit."""
    h_max, v_max = params["GF_MAX_HOR_DIST"], params["GF_MAX_VER_DIST"]
    if h_max <= 0 and v_max <= 0:
        return None
    hor = math.hypot(pos_ned_m[0] - home_ned_m[0], pos_ned_m[1] - home_ned_m[1])
    up = float(home_ned_m[2] - pos_ned_m[2])
    if h_max > 0 and hor >= h_max:
        return f"{hor:.1f} m from home, GF_MAX_HOR_DIST {h_max:g} m"
    if v_max > 0 and up >= v_max:
        return f"{up:.1f} m above home, GF_MAX_VER_DIST {v_max:g} m"
    return None
