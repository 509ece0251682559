"""PX4's offboard setpoint messages at the MAVLink boundary: SET_POSITION_TARGET_LOCAL_NED,
SET_POSITION_TARGET_GLOBAL_INT and SET_ATTITUDE_TARGET decoded as PX4's ``mavlink_receiver``
decodes them, into a control level and a setpoint row of :mod:`autopilot.control.multicopter`.

- LOCAL_NED in frame LOCAL_NED (1): per axis, a field whose ignore bit is set is not given (NaN).
  In BODY_NED (8), PX4's only body frame: no position; the velocity (all three or none) rotated
  by the heading, the acceleration (all three or none) by the whole attitude. Frames
  LOCAL_OFFSET_NED (7) and BODY_OFFSET_NED (9), which common.xml lists and MAVSDK does not send,
  are refused by PX4; here they are taken as offsets from the current position (LOCAL_OFFSET) and
  from the current position in the heading frame (BODY_OFFSET), which is what QGroundControl and
  MAVROS users mean by them. Any other frame, FORCE_SET with an acceleration, or no position,
  velocity or acceleration at all: refused (not a proof of life either, as in PX4).
- GLOBAL_INT: position only with all three axes (lat/lon projected about home, PX4's map
  projection), the altitude AMSL (frame 5) or above home (6); velocity and acceleration NED.
- ATTITUDE_TARGET: the quaternion (w, x, y, z on the wire) with the normalised thrust, or the body
  rates (roll and pitch both given) with the thrust; the yaw rate is the attitude's feed-forward.
  THROTTLE_IGNORE: zero thrust, as PX4 has it; THRUST_BODY_SET: ``-thrust_body[2]`` is the
  collective (a multicopter's).

Each decoder returns ``(level, sp)`` or a string saying why the message was refused.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control import multicopter as mc
from autopilot.control.quaternion import rot_ned_to_body

from .geodesy import Home

# POSITION_TARGET_TYPEMASK
X_IGN, Y_IGN, Z_IGN, VX_IGN, VY_IGN, VZ_IGN, AX_IGN, AY_IGN, AZ_IGN = (1 << k for k in range(9))
FORCE_SET, YAW_IGN, YAW_RATE_IGN = 512, 1024, 2048
# ATTITUDE_TARGET_TYPEMASK
ROLL_RATE_IGN, PITCH_RATE_IGN, YAW_RATE_IGN_ATT, THRUST_BODY_SET, THROTTLE_IGN, ATTITUDE_IGN = 1, 2, 4, 32, 64, 128
# MAV_FRAME
FRAME_GLOBAL_INT, FRAME_LOCAL_NED, FRAME_GLOBAL_RELATIVE_ALT_INT = 5, 1, 6
FRAME_LOCAL_OFFSET_NED, FRAME_BODY_NED, FRAME_BODY_OFFSET_NED = 7, 8, 9
MAX_POS_M = 10_000.0  # |setpoint| beyond this is refused (a unit mix-up)
MAX_VEL_M_S = 30.0
MAX_ACC_M_S2 = 20.0
MAX_RATE_RAD_S = 20.0


class _NotFinite(ValueError):
    pass


def _triple(msg, names: tuple[str, str, str], bits: tuple[int, int, int], mask: int, label: str) -> np.ndarray:
    """Three fields, NaN where the mask ignores one; a field not ignored must be finite (a NaN one
    is a sender's bug, not a way to leave an axis out: the message is refused)."""
    out = np.array([np.nan if mask & b else float(getattr(msg, n)) for n, b in zip(names, bits, strict=True)])
    if any(not mask & b and not math.isfinite(v) for v, b in zip(out, bits, strict=True)):
        raise _NotFinite(f"{label} not finite")
    return out


def _yaw(sp: np.ndarray, msg, mask: int) -> None:
    if not mask & YAW_IGN:
        sp[mc.SP_YAW] = float(msg.yaw)
    if not mask & YAW_RATE_IGN:
        sp[mc.SP_YAW_RATE] = float(msg.yaw_rate)


def _checked(sp: np.ndarray) -> tuple[int, np.ndarray] | str:
    pos, vel, acc = sp[0:3], sp[3:6], sp[6:9]
    if np.all(np.isnan(sp[0:9])):
        return "no position, velocity or acceleration"
    for name, v, lim in (("position", pos, MAX_POS_M), ("velocity", vel, MAX_VEL_M_S),
                         ("acceleration", acc, MAX_ACC_M_S2)):
        given = v[~np.isnan(v)]
        if np.any(~np.isfinite(given)) or np.any(np.abs(given) > lim):
            return f"{name} out of range"
    for k in (mc.SP_YAW, mc.SP_YAW_RATE):
        if np.isinf(sp[k]):
            return "yaw out of range"
    return mc.LEVEL_TRAJECTORY, sp


def _heading(quat_xyzw: np.ndarray) -> float:
    return mc.yaw_of(tuple(float(c) for c in quat_xyzw))


def local_ned(msg, pos_ned_m: np.ndarray, quat_xyzw: np.ndarray) -> tuple[int, np.ndarray] | str:
    """SET_POSITION_TARGET_LOCAL_NED with the estimate's position (3,) and attitude (4,) at reception."""
    try:
        return _local_ned(msg, pos_ned_m, quat_xyzw)
    except _NotFinite as e:
        return str(e)


def _local_ned(msg, pos_ned_m: np.ndarray, quat_xyzw: np.ndarray) -> tuple[int, np.ndarray] | str:
    mask = int(msg.type_mask)
    frame = int(msg.coordinate_frame)
    pos = _triple(msg, ("x", "y", "z"), (X_IGN, Y_IGN, Z_IGN), mask, "position")
    vel = _triple(msg, ("vx", "vy", "vz"), (VX_IGN, VY_IGN, VZ_IGN), mask, "velocity")
    acc = _triple(msg, ("afx", "afy", "afz"), (AX_IGN, AY_IGN, AZ_IGN), mask, "acceleration")
    if mask & FORCE_SET and not np.all(np.isnan(acc)):
        return "force setpoints not supported"
    psi = _heading(quat_xyzw)
    c, s = math.cos(psi), math.sin(psi)
    if frame == FRAME_LOCAL_NED:
        pass
    elif frame == FRAME_LOCAL_OFFSET_NED:
        pos = pos + np.asarray(pos_ned_m, float)
    elif frame in (FRAME_BODY_NED, FRAME_BODY_OFFSET_NED):
        if frame == FRAME_BODY_OFFSET_NED:  # an offset in the heading frame
            n, e = c * pos[0] - s * pos[1], s * pos[0] + c * pos[1]
            pos = np.array([n, e, pos[2]]) + np.asarray(pos_ned_m, float)
        else:
            pos = np.full(3, np.nan)  # PX4: no body position
        vel = np.full(3, np.nan) if np.any(np.isnan(vel)) else np.array(
            [c * vel[0] - s * vel[1], s * vel[0] + c * vel[1], vel[2]])
        if np.any(np.isnan(acc)):
            acc = np.full(3, np.nan)
        else:  # the whole attitude: R(Q)^T a_body
            r = np.array(rot_ned_to_body(tuple(float(q) for q in quat_xyzw)))
            acc = r.T @ acc
    else:
        return f"coordinate frame {frame} unsupported"
    sp = mc.empty_setpoint()
    sp[0:3], sp[3:6], sp[6:9] = pos, vel, acc
    _yaw(sp, msg, mask)
    return _checked(sp)


def global_int(msg, home: Home, home_ned_m: np.ndarray) -> tuple[int, np.ndarray] | str:
    """SET_POSITION_TARGET_GLOBAL_INT about the local frame's origin ``home`` (the home position at
    ``home_ned_m`` in it, for altitudes above home)."""
    try:
        return _global_int(msg, home, home_ned_m)
    except _NotFinite as e:
        return str(e)


def _global_int(msg, home: Home, home_ned_m: np.ndarray) -> tuple[int, np.ndarray] | str:
    mask = int(msg.type_mask)
    frame = int(msg.coordinate_frame)
    if frame not in (FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT):
        return f"coordinate frame {frame} unsupported"
    sp = mc.empty_setpoint()
    if not mask & (X_IGN | Y_IGN | Z_IGN):
        lat, lon = msg.lat_int / 1e7, msg.lon_int / 1e7
        if not (abs(lat) <= 90 and abs(lon) <= 180 and math.isfinite(msg.alt)):
            return "position out of range"
        n, e, _ = home.to_ned(lat, lon, home.alt_m)
        d = home.alt_m - msg.alt if frame == FRAME_GLOBAL_INT else float(home_ned_m[2]) - msg.alt
        sp[0:3] = (n, e, d)
    sp[3:6] = _triple(msg, ("vx", "vy", "vz"), (VX_IGN, VY_IGN, VZ_IGN), mask, "velocity")
    acc = _triple(msg, ("afx", "afy", "afz"), (AX_IGN, AY_IGN, AZ_IGN), mask, "acceleration")
    if mask & FORCE_SET and not np.all(np.isnan(acc)):
        return "force setpoints not supported"
    sp[6:9] = acc
    _yaw(sp, msg, mask)
    return _checked(sp)


def attitude_target(msg) -> tuple[int, np.ndarray] | str:
    """SET_ATTITUDE_TARGET: LEVEL_ATTITUDE (a quaternion given) or LEVEL_RATES (roll and pitch rates
    given, no quaternion)."""
    mask = int(msg.type_mask)
    attitude = not mask & ATTITUDE_IGN
    rates = not mask & ROLL_RATE_IGN and not mask & PITCH_RATE_IGN
    if not (attitude or rates):
        return "neither attitude nor body rates"
    sp = mc.empty_setpoint()
    if mask & THROTTLE_IGN:
        thrust = 0.0
    elif mask & THRUST_BODY_SET and attitude:
        body = getattr(msg, "thrust_body", None)  # a MAVLink 2 extension: absent from older dialects
        if body is None:
            return "THRUST_BODY_SET without thrust_body"
        thrust = -float(body[2])
    else:
        thrust = float(msg.thrust)
    if not (math.isfinite(thrust) and -1.0 <= thrust <= 1.0):
        return f"thrust {thrust} out of range"
    sp[mc.SP_THRUST] = max(0.0, thrust)
    if attitude:
        w, x, y, z = (float(v) for v in msg.q)
        n = math.sqrt(w * w + x * x + y * y + z * z)
        if not (math.isfinite(n) and abs(n - 1.0) < 0.01):
            return f"quaternion not unit (norm {n:.3g})"
        sp[mc.SP_QUAT:mc.SP_QUAT + 4] = (x / n, y / n, z / n, w / n)
        if not mask & YAW_RATE_IGN_ATT:
            sp[mc.SP_YAW_RATE] = float(msg.body_yaw_rate)
        level = mc.LEVEL_ATTITUDE
    else:
        sp[mc.SP_RATE:mc.SP_RATE + 3] = (float(msg.body_roll_rate), float(msg.body_pitch_rate),
                                         np.nan if mask & YAW_RATE_IGN_ATT else float(msg.body_yaw_rate))
        level = mc.LEVEL_RATES
    vals = sp[[mc.SP_YAW_RATE, mc.SP_RATE, mc.SP_RATE + 1, mc.SP_RATE + 2]]
    vals = vals[~np.isnan(vals)]
    if np.any(~np.isfinite(vals)) or np.any(np.abs(vals) > MAX_RATE_RAD_S):
        return "body rate out of range"
    return level, sp
