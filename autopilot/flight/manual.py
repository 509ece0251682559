"""The manual modes as PX4 has them for a multicopter: MANUAL_CONTROL's sticks to a setpoint of PX4's
cascade (:mod:`autopilot.control.multicopter`). Pure: the caller passes the time and the estimate.

Sticks (PX4's ``mavlink_receiver``): ``x`` forward pitch, ``y`` right roll, ``r`` yaw, each in
-1000..1000, and the throttle ``z`` in 0..1000 read as ``z / 500 - 1``; an axis out of its range
is taken as centred. Per mode (PX4's ``mc_att_control``, ``FlightTaskManualAltitude``,
``FlightTaskManualPosition``, ``mc_rate_control``):

- Stabilized and Manual: roll and pitch sticks are a tilt vector, times MPC_MAN_TILT_MAX, at
  most that; the yaw stick (deadzone MAN_DEADZONE, expo 0.6) a heading rate up to MPC_MAN_Y_MAX,
  filtered with MPC_MAN_Y_TAU, the heading held when centred; the throttle the collective through
  PX4's curve (MPC_THR_CURVE 0): MPC_MANTHR_MIN at the bottom, MPC_THR_HOVER at the centre,
  MPC_THR_MAX at the top.
- Altitude: the throttle stick (deadzone, expo) a climb rate up to MPC_Z_VEL_MAX_UP, a descent
  up to MPC_Z_VEL_MAX_DN, the altitude held when centred; roll and pitch a horizontal
  acceleration in the heading frame up to g tan(MPC_MAN_TILT_MAX); the heading as Stabilized.
- Position: roll and pitch (deadzone, expo) a horizontal velocity in the heading frame up to
  MPC_VEL_MANUAL, reached at MPC_ACC_HOR (PX4's default acceleration-based MPC_POS_MODE 4 ramps the
  same way); released, the vehicle brakes at MPC_ACC_HOR and holds the position where it came under
  MPC_HOLD_MAX_XY; the vertical and the heading as Altitude.
- Acro: the sticks are body rates (MC_ACRO_R_MAX, MC_ACRO_P_MAX, MC_ACRO_Y_MAX with PX4's
  super-expo MC_ACRO_EXPO/SUPEXPO), the pitch stick forward pitching down; the throttle is the
  collective, linear from 0 to 1.

Sticks lost for COM_RC_LOSS_T in a mode that needs them: NAV_RCL_ACT
(:class:`autopilot.flight.failsafe.ManualControlLoss`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.control import multicopter as mc
from autopilot.control.quaternion import quat_mul

EXPO = 0.6  # PX4's stick expo (MPC_XY_MAN_EXPO, MPC_Z_MAN_EXPO, MPC_YAW_EXPO became this constant)


@dataclass
class Sticks:
    """Normalised sticks: ``pitch`` forward +, ``roll`` right +, ``yaw`` right +, each -1..1, and the
    ``throttle`` -1 (bottom) .. 1 (top); ``t_s`` the sim time they came."""

    pitch: float = 0.0
    roll: float = 0.0
    throttle: float = 0.0
    yaw: float = 0.0
    t_s: float = -math.inf


def sticks_from_manual_control(x: int, y: int, z: int, r: int, t_s: float) -> Sticks:
    """MANUAL_CONTROL's axes as PX4 reads them (an axis out of range: centred)."""

    def axis(v: int) -> float:
        return v / 1000.0 if -1000 <= v <= 1000 else 0.0

    throttle = z / 500.0 - 1.0 if 0 <= z <= 1000 else 0.0
    return Sticks(axis(x), axis(y), throttle, axis(r), t_s)


def deadzone(v: float, dz: float) -> float:
    """PX4's ``math::deadzone``: 0 inside ``dz``, then linear to +-1."""
    if abs(v) <= dz:
        return 0.0
    return (v - math.copysign(dz, v)) / (1.0 - dz)


def expo(v: float, e: float) -> float:
    """PX4's ``math::expo``: ``(1 - e) v + e v^3`` on v clipped to -1..1."""
    v = max(-1.0, min(1.0, v))
    return (1.0 - e) * v + e * v * v * v


def superexpo(v: float, e: float, g: float) -> float:
    """PX4's ``math::superexpo``: ``expo(v, e) (1 - g) / (1 - |v| g)``."""
    v = max(-1.0, min(1.0, v))
    return expo(v, e) * (1.0 - g) / (1.0 - abs(v) * g)


def throttle_curve(t: float, p) -> float:
    """PX4's Stabilized throttle (MPC_THR_CURVE 0): -1 -> MPC_MANTHR_MIN, 0 -> MPC_THR_HOVER,
    1 -> MPC_THR_MAX, linear between."""
    lo, mid, hi = p["MPC_MANTHR_MIN"], p["MPC_THR_HOVER"], p["MPC_THR_MAX"]
    return mid + t * (mid - lo) if t < 0 else mid + t * (hi - mid)


def _yaw_quat(psi: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(psi / 2), math.cos(psi / 2))


def _axis_angle_quat(ax: float, ay: float) -> tuple[float, float, float, float]:
    a = math.hypot(ax, ay)
    if a < 1e-12:
        return (0.0, 0.0, 0.0, 1.0)
    s = math.sin(a / 2) / a
    return (ax * s, ay * s, 0.0, math.cos(a / 2))


class ManualFlight:
    """The manual modes' state (the held heading, altitude and position) and their setpoints.
    ``params`` is read for the MPC_*/MC_ACRO_*/MAN_* parameters."""

    def __init__(self, params) -> None:
        self.params = params
        self.sticks = Sticks()
        self.heading: float | None = None  # the held heading, rad (None: lock the current one)
        self.alt_lock: float | None = None  # the held down position, m
        self.pos_lock: np.ndarray | None = None  # the held north/east, m
        self.yaw_rate = 0.0  # the filtered heading rate, rad/s
        self.vel_xy: np.ndarray | None = None  # Position's ramped velocity setpoint, NED m/s

    def reset(self) -> None:
        """Entering a manual mode: every lock taken afresh from where the vehicle is."""
        self.heading = self.alt_lock = None
        self.pos_lock = self.vel_xy = None
        self.yaw_rate = 0.0

    def present(self, t_s: float) -> bool:
        """Sticks came within COM_RC_LOSS_T."""
        return t_s - self.sticks.t_s <= self.params["COM_RC_LOSS_T"]

    def _heading_sp(self, yaw_now: float, dt: float) -> tuple[float, float]:
        p = self.params
        target = expo(deadzone(self.sticks.yaw, p["MAN_DEADZONE"]), EXPO) * math.radians(p["MPC_MAN_Y_MAX"])
        tau = p["MPC_MAN_Y_TAU"]
        self.yaw_rate += (target - self.yaw_rate) * (1.0 if tau <= dt else dt / tau)
        rate = self.yaw_rate
        if abs(rate) > 1e-3:  # turning: the heading follows the vehicle (PX4's StickYaw), no snap-back
            self.heading = math.remainder(yaw_now + rate * dt, math.tau)
        elif self.heading is None:  # the stick back at the centre: the heading locked where it is
            self.heading = yaw_now
        return self.heading, rate

    def _vertical(self, sp: np.ndarray, pos_d: float) -> None:
        p = self.params
        t = expo(deadzone(self.sticks.throttle, p["MAN_DEADZONE"]), EXPO)
        if t == 0.0:
            if self.alt_lock is None:
                self.alt_lock = pos_d
            sp[mc.SP_POS + 2] = self.alt_lock
            sp[mc.SP_VEL + 2] = 0.0
        else:
            self.alt_lock = None
            sp[mc.SP_VEL + 2] = -t * (p["MPC_Z_VEL_MAX_UP"] if t > 0 else p["MPC_Z_VEL_MAX_DN"])

    def setpoint(self, mode: str, t_s: float, dt: float, pos_ned_m: np.ndarray, vel_ned_m_s: np.ndarray,
                 quat_xyzw: np.ndarray) -> tuple[int, np.ndarray]:
        """The control level and setpoint row of manual mode ``mode`` (a Mode value) for this batch of
        ``dt`` s, from the sticks and the estimate."""
        p = self.params
        s = self.sticks
        sp = mc.empty_setpoint()
        yaw_now = mc.yaw_of(tuple(float(c) for c in quat_xyzw))
        if mode == "ACRO":
            e, g = p["MC_ACRO_EXPO"], p["MC_ACRO_SUPEXPO"]
            sp[mc.SP_RATE] = superexpo(s.roll, e, g) * math.radians(p["MC_ACRO_R_MAX"])
            sp[mc.SP_RATE + 1] = superexpo(-s.pitch, e, g) * math.radians(p["MC_ACRO_P_MAX"])
            sp[mc.SP_RATE + 2] = superexpo(s.yaw, p["MC_ACRO_EXPO_Y"], p["MC_ACRO_SUPEXPOY"]) * math.radians(
                p["MC_ACRO_Y_MAX"])
            sp[mc.SP_THRUST] = (s.throttle + 1.0) / 2.0
            self.heading = None
            return mc.LEVEL_RATES, sp
        psi, rate = self._heading_sp(yaw_now, dt)
        c, sn = math.cos(psi), math.sin(psi)
        tilt_max = math.radians(p["MPC_MAN_TILT_MAX"])
        if mode in ("STABILIZED", "MANUAL"):
            ax, ay = s.roll * tilt_max, -s.pitch * tilt_max
            n = math.hypot(ax, ay)
            if n > tilt_max:
                ax, ay = ax * tilt_max / n, ay * tilt_max / n
            sp[mc.SP_QUAT:mc.SP_QUAT + 4] = quat_mul(_yaw_quat(psi), _axis_angle_quat(ax, ay))
            sp[mc.SP_YAW_RATE] = rate
            sp[mc.SP_THRUST] = throttle_curve(s.throttle, p)
            return mc.LEVEL_ATTITUDE, sp
        sp[mc.SP_YAW] = psi
        sp[mc.SP_YAW_RATE] = rate
        self._vertical(sp, float(pos_ned_m[2]))
        if mode == "ALTCTL":
            a_max = 9.81 * math.tan(tilt_max)
            f, r = np.clip([s.pitch, s.roll], -1, 1) * a_max
            sp[mc.SP_ACC], sp[mc.SP_ACC + 1] = c * f - sn * r, sn * f + c * r
            self.pos_lock = None
            return mc.LEVEL_TRAJECTORY, sp
        dz = p["MAN_DEADZONE"]
        f = expo(deadzone(s.pitch, dz), EXPO)
        r = expo(deadzone(s.roll, dz), EXPO)
        k = math.hypot(f, r)
        if k > 1.0:
            f, r = f / k, r / k
        v_max = p["MPC_VEL_MANUAL"]
        target = np.array([c * f - sn * r, sn * f + c * r]) * v_max
        if self.vel_xy is None:
            self.vel_xy = np.array(vel_ned_m_s[0:2], float)
        step = target - self.vel_xy
        n = float(np.hypot(*step))
        dv = p["MPC_ACC_HOR"] * dt
        before = self.vel_xy
        self.vel_xy = target if n <= dv else self.vel_xy + step * (dv / n)
        if dt > 0:  # the ramp's acceleration, fed forward (PX4's StickAccelerationXY gives both)
            sp[mc.SP_ACC], sp[mc.SP_ACC + 1] = (self.vel_xy - before) / dt
        if f == 0.0 and r == 0.0 and not np.any(self.vel_xy):
            if self.pos_lock is None and math.hypot(vel_ned_m_s[0], vel_ned_m_s[1]) < p["MPC_HOLD_MAX_XY"]:
                self.pos_lock = np.array(pos_ned_m[0:2], float)
            if self.pos_lock is not None:
                sp[mc.SP_POS], sp[mc.SP_POS + 1] = self.pos_lock
        else:
            self.pos_lock = None
        sp[mc.SP_VEL], sp[mc.SP_VEL + 1] = self.vel_xy
        return mc.LEVEL_TRAJECTORY, sp
