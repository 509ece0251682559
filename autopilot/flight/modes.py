"""Flight modes: the state machine that sets the targets of the reference generator. Pure: the
caller passes the time and the estimate.

The generator itself (``autopilot.control.reference.generator_step``, run inside the vehicle's
compiled loop) turns the target into ``p_d, v_d`` and the first three derivatives of ``v_d``,
each bounded by a parameter (``MPC_*``), so that Assumption 4.1 (d) holds whenever
sqrt(3) (k_p + k_d) <= g - 1.05 MPC_ACC_MAX, which the parameter checks enforce.

Modes follow PX4's so that MAVSDK and QGroundControl name them correctly (see ``mavlink_link``).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from autopilot.control.multicopter import LEVEL_LAW, LEVEL_TRAJECTORY, empty_setpoint


class Mode(enum.Enum):
    """Navigation modes (PX4 main/sub modes in ``autopilot.mavlink.px4_modes``)."""

    READY = "READY"  # on the ground (armed idle or disarmed)
    TAKEOFF = "TAKEOFF"
    HOLD = "HOLD"  # PX4 AUTO.LOITER
    MISSION = "MISSION"
    RTL = "RTL"
    LAND = "LAND"
    OFFBOARD = "OFFBOARD"
    FORMATION = "FORMATION"  # the document's formation law with the neighbours over the bus
    # the manual modes (autopilot.flight.manual): PX4's stick semantics
    POSCTL = "POSCTL"
    ALTCTL = "ALTCTL"
    STABILIZED = "STABILIZED"
    ACRO = "ACRO"
    MANUAL = "MANUAL"  # a multicopter's Manual is Stabilized


MANUAL_MODES = (Mode.POSCTL, Mode.ALTCTL, Mode.STABILIZED, Mode.ACRO, Mode.MANUAL)


@dataclass
class Limits:
    """Reference limits (from the parameters): speeds m/s, acceleration m/s^2, jerk m/s^3."""

    vel_xy: float = 5.0
    vel_up: float = 2.0
    vel_down: float = 1.5
    acc: float = 2.5
    jerk: float = 6.0


def target_arrays(target_pos: np.ndarray | None, target_vel: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Targets as the generator kernel takes them: NaN position = none, zero velocity = none."""
    tp = np.full(3, np.nan) if target_pos is None else np.asarray(target_pos, float)
    tv = np.zeros(3) if target_vel is None else np.asarray(target_vel, float)
    return tp, tv


MISSION_KINDS = ("takeoff", "waypoint", "loiter", "delay", "speed", "rtl", "land")


@dataclass
class MissionItem:
    """One mission item in local NED about home.

    kind: "takeoff" | "waypoint" (fly to ``pos_ned_m``, then wait ``hold_s``) | "loiter" (the same,
    NAV_LOITER_TIME) | "delay" (wait ``hold_s`` where the vehicle is) | "speed" (set the
    horizontal speed to ``speed_m_s``, at once) | "rtl" (return to launch and land) | "land"
    (descend at ``pos_ned_m``'s north/east). ``seq`` is the MAVLink item's sequence number."""

    kind: str
    pos_ned_m: np.ndarray
    seq: int = 0
    hold_s: float = 0.0
    speed_m_s: float = 0.0
    speed_kind: int = 1  # DO_CHANGE_SPEED param1: 0/1 horizontal, 2 climb, 3 descent


@dataclass
class ModeEvent:
    """Something the vehicle process should report (STATUSTEXT, MISSION_ITEM_REACHED)."""

    # "statustext" (info) | "warning" | "critical" | "item_reached" | "mission_current" | "landed" | "disarm" | "speed"
    kind: str
    text: str = ""
    seq: int = -1
    value: float = 0.0  # "speed": m/s
    speed_kind: int = 1


class FlightModes:
    """The state machine: armed state, mode, targets, the mission. Time comes in as ``t_s``.

    ``update`` returns the target for the reference generator and any events; the caller owns the
    reference generator and the law.
    """

    def __init__(self, home_ned_m: np.ndarray | None = None) -> None:
        self.armed = False
        self.mode = Mode.READY
        self.landed = True
        self.home_ned_m = np.zeros(3) if home_ned_m is None else np.asarray(home_ned_m, float)
        self.target_pos: np.ndarray | None = None
        self.target_vel: np.ndarray | None = None
        self.mission: list[MissionItem] = []
        self.mission_seq = 0
        self.mission_finished = False  # the last item is done (MISSION_CURRENT: seq == total)
        self.mission_started = False  # MISSION was flown since this mission was set (else: not started)
        self._hold_until: float | None = None  # end of a waypoint's hold time, delay or loiter (sim s)
        self._mission_rtl_phase = 0
        self.offboard_last_t = -math.inf
        self.touchdown_t: float | None = None
        self.rtl_phase = 0
        self.takeoff_alt_m = 2.5
        self._land_xy: np.ndarray | None = None
        self._rtl_alt = 0.0
        self.rally_ne_m = np.zeros((0, 2))  # rally points (K, 2), north/east m in the home frame
        self.rtl_type = 0  # PX4's RTL_TYPE: 0 the closest of home and the rally points, 1 a rally point
        self._rtl_dest = self.home_ned_m[:2].copy()  # where this RTL lands (north, east m)
        self.offboard_level = LEVEL_TRAJECTORY  # the last offboard setpoint's control level and row
        self.offboard_sp = empty_setpoint()
        self.manual_level = LEVEL_TRAJECTORY  # the manual mode's (the commander sets them each batch)
        self.manual_sp = empty_setpoint()

    # ------------------------------------------------------------------------------ commands
    def arm(self, pre_arm_ok: bool) -> tuple[bool, str]:
        if self.armed:
            return True, "already armed"
        if not pre_arm_ok:
            return False, "pre-arm checks fail"
        if not self.landed:
            return False, "not on the ground"
        self.armed = True
        self.mode = Mode.READY if self.mode in (Mode.READY, Mode.LAND, Mode.RTL, Mode.TAKEOFF) else self.mode
        return True, "armed"

    def disarm(self, force: bool = False) -> tuple[bool, str]:
        if not self.armed:
            return True, "already disarmed"
        if not self.landed and not force:
            return False, "in the air: disarm refused (force with param2 = 21196)"
        self.armed = False
        self.mode = self.mode if self.mode in MANUAL_MODES else Mode.READY  # PX4 keeps a manual mode selected
        self.target_pos = None
        self.target_vel = None
        return True, "disarmed"

    def takeoff(self, est_pos: np.ndarray, alt_m: float) -> tuple[bool, str]:
        if not self.armed:
            return False, "takeoff refused: disarmed"
        if not (math.isfinite(alt_m) and alt_m > 0):
            return False, f"takeoff refused: altitude {alt_m}"
        self.takeoff_alt_m = alt_m
        base = self.home_ned_m if self.landed else est_pos
        self.target_pos = np.array([base[0], base[1], self.home_ned_m[2] - alt_m])
        self.target_vel = None
        self.mode = Mode.TAKEOFF
        self.landed = False
        self.touchdown_t = None
        return True, f"takeoff to {alt_m:.1f} m"

    def hold(self, est_pos: np.ndarray, ref_stop: np.ndarray) -> tuple[bool, str]:
        if self.landed:
            return False, "hold refused: on the ground"
        self.mode = Mode.HOLD
        self.target_pos = np.array(ref_stop, float)
        self.target_vel = None
        return True, "hold"

    def land(self, est_pos: np.ndarray) -> tuple[bool, str]:
        if self.landed:
            return False, "land refused: on the ground"
        self.mode = Mode.LAND
        self.target_pos = None
        self.target_vel = None
        self._land_xy = np.array(est_pos[:2], float)
        return True, "landing"

    def return_point(self, est_pos: np.ndarray) -> tuple[np.ndarray, int | None]:
        """Where RTL goes from ``est_pos`` (PX4's RTL_TYPE 0/1): (north, east m, the rally point's
        index or None for home). Type 0: the closest of home and the rally points; type 1: the
        closest rally point, home only if there is none."""
        home = self.home_ned_m[:2]
        if len(self.rally_ne_m) == 0:
            return home.copy(), None
        d = np.linalg.norm(self.rally_ne_m - np.asarray(est_pos[:2]), axis=1)
        k = int(np.argmin(d))
        if self.rtl_type == 0 and np.linalg.norm(home - np.asarray(est_pos[:2])) <= d[k]:
            return home.copy(), None
        return self.rally_ne_m[k].copy(), k

    def rtl(self, est_pos: np.ndarray, return_alt_m: float) -> tuple[bool, str]:
        if self.landed:
            return False, "RTL refused: on the ground"
        self.mode = Mode.RTL
        self.rtl_phase = 0
        self._rtl_alt = min(est_pos[2], self.home_ned_m[2] - return_alt_m)
        self.target_pos = np.array([est_pos[0], est_pos[1], self._rtl_alt])
        self.target_vel = None
        self._rtl_dest, k = self.return_point(est_pos)
        if k is None:
            return True, "returning to launch"
        dist = float(np.linalg.norm(self._rtl_dest - np.asarray(est_pos[:2])))
        return True, f"returning to rally point {k + 1} ({dist:.0f} m)"

    def goto(self, pos_ned_m: np.ndarray) -> tuple[bool, str]:
        if self.landed or not self.armed:
            return False, "reposition refused: not flying"
        self.mode = Mode.HOLD
        self.target_pos = np.array(pos_ned_m, float)
        self.target_vel = None
        return True, "reposition"

    def start_mission(self, est_pos: np.ndarray) -> tuple[bool, str]:
        if not self.mission:
            return False, "no mission"
        if not self.armed:
            return False, "mission refused: disarmed"
        if self.mission_seq >= len(self.mission) or self.mission_finished:
            self.mission_seq = 0
        self.mission_finished = False
        self.mission_started = True
        self._hold_until = None
        self._mission_rtl_phase = 0
        self.mode = Mode.MISSION
        # started on the ground, the vehicle lifts off toward the current item (a takeoff item, or
        # straight to the first waypoint)
        self.landed = False
        self.touchdown_t = None
        self._mission_target(est_pos)
        return True, "mission started"

    def start_offboard(self, t_s: float, loss_s: float) -> tuple[bool, str]:
        """OFFBOARD, if a setpoint came within ``loss_s`` (COM_OF_LOSS_T: PX4 needs the stream first)."""
        if t_s - self.offboard_last_t > loss_s:
            return False, "offboard refused: no setpoint stream"
        if not self.armed:
            return False, "offboard refused: disarmed"
        self.mode = Mode.OFFBOARD
        self.landed = False
        self.touchdown_t = None
        return True, "offboard"

    def offboard_setpoint(self, t_s: float, level: int, sp: np.ndarray) -> None:
        """An accepted offboard setpoint (:mod:`autopilot.mavlink.offboard`): the proof of life in any
        mode, and what OFFBOARD flies."""
        self.offboard_last_t = t_s
        self.offboard_level = level
        self.offboard_sp = sp

    @property
    def level(self) -> int:
        """The control level the vehicle flies at (:mod:`autopilot.control.multicopter`)."""
        if self.mode == Mode.OFFBOARD:
            return self.offboard_level
        return self.manual_level if self.mode in MANUAL_MODES else LEVEL_LAW

    @property
    def setpoint(self) -> np.ndarray:
        """The setpoint row of :attr:`level` (unused at LEVEL_LAW, which flies the targets)."""
        return self.manual_sp if self.mode in MANUAL_MODES else self.offboard_sp

    # ------------------------------------------------------------------------------ the loop
    def _mission_target(self, est_pos: np.ndarray) -> None:
        item = self.mission[self.mission_seq]
        self._hold_until = None
        self._mission_rtl_phase = 0
        if item.kind == "land":
            self.target_pos = None
            xy = item.pos_ned_m[:2]
            self._land_xy = np.array(est_pos[:2] if not np.all(np.isfinite(xy)) else xy, float)  # no lat/lon: here
        elif item.kind == "rtl":
            self._rtl_alt = min(est_pos[2], item.pos_ned_m[2])  # climb first if below the return altitude
            self.target_pos = np.array([est_pos[0], est_pos[1], self._rtl_alt])
            self._rtl_dest = self.return_point(est_pos)[0]
        elif item.kind in ("delay", "speed"):
            if self.target_pos is None or not np.all(np.isfinite(self.target_pos)):
                self.target_pos = np.array(est_pos, float)
        elif item.kind == "takeoff" and not self.landed:
            # airborne: a takeoff item climbs (or holds) at the current position
            self.target_pos = np.array([est_pos[0], est_pos[1], min(est_pos[2], item.pos_ned_m[2])])
        else:
            self.target_pos = np.array(item.pos_ned_m, float)
        self.target_vel = None

    def set_mission(self, items: list[MissionItem], current: int, est_pos: np.ndarray) -> list[ModeEvent]:
        """A new or changed mission (upload, clear, set current). In MISSION the vehicle goes on
        with item ``current`` of the new list; with nothing left to fly it holds where it is."""
        self.mission = items
        self.mission_seq = max(0, min(current, len(items) - 1)) if items else 0
        self.mission_finished = False
        self.mission_started = self.mode == Mode.MISSION
        if self.mode != Mode.MISSION:
            return []
        if not items:
            if self.landed:  # selected on the ground, not flown: nothing to hold
                self.mode = Mode.READY
                return [ModeEvent("statustext", "mission cleared")]
            self.mode = Mode.HOLD
            self.target_pos = np.array(est_pos, float)
            self.target_vel = None
            return [ModeEvent("statustext", "mission cleared: holding")]
        self._mission_target(est_pos)
        return [ModeEvent("mission_current", seq=items[self.mission_seq].seq)]

    def _advance(self, t_s: float, est_pos: np.ndarray, ev: list[ModeEvent]) -> None:
        item = self.mission[self.mission_seq]
        ev.append(ModeEvent("item_reached", seq=item.seq))
        if self.mission_seq + 1 < len(self.mission):
            self.mission_seq += 1
            ev.append(ModeEvent("mission_current", seq=self.mission[self.mission_seq].seq))
            self._mission_target(est_pos)
        else:
            self.mission_finished = True
            self.mode = Mode.HOLD
            self.target_pos = np.array(est_pos, float) if self.target_pos is None else self.target_pos
            ev.append(ModeEvent("mission_current", seq=item.seq))
            ev.append(ModeEvent("statustext", "mission complete, holding"))

    def _mission_step(self, t_s: float, est_pos: np.ndarray, accept_radius: float, ev: list[ModeEvent]) -> None:
        """Progress through the items that are not landings (the landing logic handles those)."""
        for _ in range(len(self.mission) + 1):  # immediate items (speed) chain within one pass
            if self.mode != Mode.MISSION:
                return
            item = self.mission[self.mission_seq]
            if item.kind == "land" or (item.kind == "rtl" and self._mission_rtl_phase == 2):
                return
            if item.kind == "speed":
                ev.append(ModeEvent("speed", value=item.speed_m_s, speed_kind=item.speed_kind))
                self._advance(t_s, est_pos, ev)
                continue
            if item.kind == "rtl":
                if self._mission_rtl_phase == 0 and abs(est_pos[2] - self._rtl_alt) < accept_radius:
                    self._mission_rtl_phase = 1
                    self.target_pos = np.array([self._rtl_dest[0], self._rtl_dest[1], self._rtl_alt])
                elif self._mission_rtl_phase == 1 and np.linalg.norm(est_pos[:2] - self._rtl_dest) < accept_radius:
                    self._mission_rtl_phase = 2
                    self.target_pos = None
                    self._land_xy = self._rtl_dest.copy()
                return
            arrived = item.kind == "delay" or np.linalg.norm(est_pos - self.target_pos) < accept_radius
            if not arrived:
                return
            if self._hold_until is None:
                self._hold_until = t_s + item.hold_s
            if t_s + 1e-9 < self._hold_until:
                return
            self._advance(t_s, est_pos, ev)
            if self.mode != Mode.MISSION or self.mission[self.mission_seq].kind != "speed":
                return

    def update(
        self, t_s: float, est_pos: np.ndarray, est_vel: np.ndarray, land_speed: float, accept_radius: float,
        disarm_delay: float,
    ) -> list[ModeEvent]:
        """Advance the mode logic; sets target_pos / target_vel for the reference generator."""
        ev: list[ModeEvent] = []
        if not self.armed:
            return ev
        if self.mode == Mode.TAKEOFF and self.target_pos is not None:
            if np.linalg.norm(est_pos - self.target_pos) < accept_radius and np.linalg.norm(est_vel) < 0.3:
                self.mode = Mode.HOLD
                ev.append(ModeEvent("statustext", "takeoff complete, holding"))
        elif self.mode == Mode.RTL:
            if self.rtl_phase == 0 and abs(est_pos[2] - self._rtl_alt) < accept_radius:
                self.rtl_phase = 1
                self.target_pos = np.array([self._rtl_dest[0], self._rtl_dest[1], self._rtl_alt])
            elif self.rtl_phase == 1 and np.linalg.norm(est_pos[:2] - self._rtl_dest) < accept_radius:
                self.rtl_phase = 2
                self.land(est_pos)
                self.mode = Mode.RTL
                self._land_xy = self._rtl_dest.copy()
        elif self.mode == Mode.MISSION:
            if not self.mission or self.mission_seq >= len(self.mission):  # never index a mission gone
                self.mode = Mode.HOLD
                self.target_pos = est_pos.copy()
                self.target_vel = None
                ev.append(ModeEvent("statustext", "mission gone: holding"))
            else:
                self._mission_step(t_s, est_pos, accept_radius, ev)
        landing = self.mode == Mode.LAND or (self.mode == Mode.RTL and self.rtl_phase == 2) or (
            self.mode == Mode.MISSION and self._mission_landing()
        )
        if landing and not self.landed:
            xy = self._land_xy if self._land_xy is not None else est_pos[:2]
            self.target_pos = np.array([xy[0], xy[1], np.nan])
            self.target_vel = np.array([0.0, 0.0, land_speed])
            on_ground = est_pos[2] > self.home_ned_m[2] - 0.08 and abs(est_vel[2]) < 0.15
            if on_ground:
                if self.touchdown_t is None:
                    self.touchdown_t = t_s
                elif t_s - self.touchdown_t > 0.5:
                    self.landed = True
                    ev.append(ModeEvent("landed", "landed"))
                    if self.mode == Mode.MISSION:
                        ev.append(ModeEvent("item_reached", seq=self.mission[self.mission_seq].seq))
                        ev.append(ModeEvent("mission_current", seq=self.mission[self.mission_seq].seq))
                        self.mission_finished = self.mission_seq == len(self.mission) - 1
                    self.mode = Mode.READY
            else:
                self.touchdown_t = None
        if self.landed and self.armed and self.touchdown_t is not None and disarm_delay > 0:
            if t_s - self.touchdown_t > disarm_delay + 0.5:
                self.disarm()
                self.touchdown_t = None
                ev.append(ModeEvent("disarm", "disarmed after landing"))
        return ev

    def _mission_landing(self) -> bool:
        if not self.mission or self.mission_seq >= len(self.mission):
            return False
        item = self.mission[self.mission_seq]
        return item.kind == "land" or (item.kind == "rtl" and self._mission_rtl_phase == 2)

    @property
    def flying(self) -> bool:
        return self.armed and not self.landed
