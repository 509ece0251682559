"""PX4's multicopter cascade: the controller behind offboard setpoints and the manual modes.

Not the document's: the laws of Chapters 4-6 extract their attitude from a thrust vector (Lemma 4.1)
with no heading of their own, which is right for a formation and wrong for a joystick or for PX4's
offboard interface, whose setpoints carry a heading, an attitude or body rates. This is the
cascade of PX4's ``mc_pos_control`` (``PositionControl.cpp``), ``mc_att_control``
(``AttitudeControl.cpp``) and ``mc_rate_control``, in SI units:

* position -> velocity: ``v_sp = K_pos (p_sp - p) + v_ff``, limited to MPC_XY_VEL_MAX /
  MPC_Z_VEL_MAX_UP/DN (an axis with no position setpoint takes its velocity setpoint);
* velocity -> acceleration: ``a_sp = K_vel (v_sp - v) + K_i int (v_sp - v) + a_ff`` (an axis with
  neither position nor velocity setpoint takes the acceleration feed-forward alone);
* acceleration -> thrust and attitude: ``f = m (a_sp - g e3)``, body z along ``-f`` tilted at most
  MPC_TILTMAX_AIR, the collective thrust keeping the vertical component (``ControlMath::
  bodyzToAttitude`` for the heading);
* attitude -> body rates: PX4's reduced-attitude control with the yaw weighted by MC_YAW_WEIGHT,
  ``omega_sp = 2 P sign(eta_e) q_e`` plus the yaw-rate feed-forward, limited per axis;
* body rates -> torque: ``G = J W (omega_sp - omega) + omega x J omega`` with the rate loop's
  bandwidths ``W = diag(MC_RATE_BW_RP, MC_RATE_BW_RP, MC_RATE_BW_Y)`` (1/s), in place of PX4's
  normalised rate PID, whose gains have no meaning for another airframe.

Normalised thrust (SET_ATTITUDE_TARGET, the Stabilized and Acro sticks) is ``T = t m g /
MPC_THR_HOVER``: the vehicle hovers at MPC_THR_HOVER, as a PX4 vehicle whose hover thrust
parameter is tuned does.

Frames: positions and velocities NED (m, m/s), rates FRD (rad/s), quaternions ``quat_xyzw``
(body FRD to NED, :mod:`.quaternion`). Pure and compiled: no I/O, no clock.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import njit
from .quaternion import quat_inv, quat_mul, rot_ned_to_body
from .vec import cross, dot, matvec, norm, scale

# control levels of a flying vehicle (the tracking controller's ``level``)
LEVEL_LAW = 0  # the document's tracking law behind the reference generator (missions, hold, land)
LEVEL_TRAJECTORY = 1  # position / velocity / acceleration setpoints (PX4's trajectory_setpoint)
LEVEL_ATTITUDE = 2  # attitude and normalised thrust (vehicle_attitude_setpoint)
LEVEL_RATES = 3  # body rates and normalised thrust (vehicle_rates_setpoint)

# the setpoint row (SP_LEN,): NaN marks a component not given
SP_POS = 0  # [0:3] position NED m
SP_VEL = 3  # [3:6] velocity NED m/s
SP_ACC = 6  # [6:9] acceleration NED m/s^2
SP_YAW = 9  # heading rad (NaN: the current heading)
SP_YAW_RATE = 10  # heading rate rad/s, a feed-forward (NaN: 0)
SP_QUAT = 11  # [11:15] attitude quat_xyzw (LEVEL_ATTITUDE)
SP_RATE = 15  # [15:18] body rates FRD rad/s (LEVEL_RATES; NaN: the axis keeps its rate)
SP_THRUST = 18  # collective thrust, normalised 0..1 (LEVEL_ATTITUDE, LEVEL_RATES)
SP_LEN = 19

# the gain row (MC_LEN,), from the MPC_*/MC_* parameters (see pack_mc_gains)
MC_NAMES = ("MPC_XY_P", "MPC_Z_P", "MPC_XY_VEL_P_ACC", "MPC_Z_VEL_P_ACC", "MPC_XY_VEL_I_ACC", "MPC_Z_VEL_I_ACC",
            "MPC_TILTMAX_AIR", "MC_ROLL_P", "MC_PITCH_P", "MC_YAW_P", "MC_YAW_WEIGHT", "MC_ROLLRATE_MAX",
            "MC_PITCHRATE_MAX", "MC_YAWRATE_MAX", "MPC_THR_HOVER", "MPC_THR_MIN", "MPC_THR_MAX",
            "MPC_XY_VEL_MAX", "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN", "MC_RATE_BW_RP", "MC_RATE_BW_Y")
MC_LEN = len(MC_NAMES)
_DEG = ("MPC_TILTMAX_AIR", "MC_ROLLRATE_MAX", "MC_PITCHRATE_MAX", "MC_YAWRATE_MAX")
INTEGRAL_MAX_M_S2 = 5.0  # the velocity integral's bound (PX4 limits it to the thrust's margin)


def pack_mc_gains(values: dict[str, float]) -> np.ndarray:
    """The cascade's gains (MC_LEN,) in :data:`MC_NAMES` order from parameter values (degrees in,
    radians in the row)."""
    return np.array([math.radians(values[n]) if n in _DEG else float(values[n]) for n in MC_NAMES])


def empty_setpoint() -> np.ndarray:
    """A setpoint row with nothing given (SP_LEN,)."""
    return np.full(SP_LEN, np.nan)


@njit
def quat_from_body_axes(bx, by, bz) -> tuple[float, float, float, float]:
    """quat_xyzw of the rotation whose body FRD axes are ``bx``, ``by``, ``bz`` in NED (the columns of
    the body-to-NED matrix), by Shepperd's method."""
    m00, m01, m02 = bx[0], by[0], bz[0]
    m10, m11, m12 = bx[1], by[1], bz[1]
    m20, m21, m22 = bx[2], by[2], bz[2]
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        return ((m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s)
    if m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        return (0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s)
    if m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        return ((m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s)
    s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
    return ((m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s)


@njit
def bodyz_to_attitude(body_z, yaw_rad: float) -> tuple[float, float, float, float]:
    """PX4's ``ControlMath::bodyzToAttitude``: the attitude (quat_xyzw) whose body z axis is the unit
    vector ``body_z`` (NED) and whose heading is ``yaw_rad``."""
    y_c = (-math.sin(yaw_rad), math.cos(yaw_rad), 0.0)
    bx = cross(y_c, body_z)
    if body_z[2] < 0.0:  # upside down: keep the nose on the heading
        bx = scale(-1.0, bx)
    if abs(body_z[2]) < 1e-6:  # thrust horizontal: any nose-down axis
        bx = (0.0, 0.0, 1.0)
    bx = scale(1.0 / norm(bx), bx)
    by = cross(body_z, bx)
    return quat_from_body_axes(bx, by, body_z)


@njit
def yaw_of(quat_xyzw) -> float:
    """The heading (rad) of a body-to-NED attitude (ZYX Euler yaw)."""
    x, y, z, w = quat_xyzw[0], quat_xyzw[1], quat_xyzw[2], quat_xyzw[3]
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@njit
def _limit(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


@njit
def trajectory_to_acceleration(sp: np.ndarray, pos, vel, mc: np.ndarray, integral: np.ndarray, gravity: float,
                               dt: float) -> tuple[float, float, float]:
    """PX4's position and velocity control (``PositionControl::_positionControl``/``_velocityControl``)
    of a trajectory setpoint ``sp`` (SP_LEN,): the acceleration setpoint NED m/s^2. The velocity
    error's integral ``integral`` (3,) m/s^2 is stepped in place with PX4's horizontal anti-windup
    (the error less ``2 / K_vel`` times what the tilt limit cuts off), bounded by INTEGRAL_MAX_M_S2,
    and zeroed on an axis with no velocity control."""
    vel_sp = [0.0, 0.0, 0.0]
    has_vel = [False, False, False]
    for c in range(3):
        kp = mc[0] if c < 2 else mc[1]
        p_sp = sp[SP_POS + c]
        v_ff = sp[SP_VEL + c]
        if not math.isnan(p_sp):
            vel_sp[c] = kp * (p_sp - pos[c]) + (0.0 if math.isnan(v_ff) else v_ff)
            has_vel[c] = True
        elif not math.isnan(v_ff):
            vel_sp[c] = v_ff
            has_vel[c] = True
    # the velocity limits: horizontal by norm, vertical up and down
    vxy = math.sqrt(vel_sp[0] * vel_sp[0] + vel_sp[1] * vel_sp[1])
    if vxy > mc[17]:
        vel_sp[0] *= mc[17] / vxy
        vel_sp[1] *= mc[17] / vxy
    vel_sp[2] = _limit(vel_sp[2], -mc[18], mc[19])
    acc = [0.0, 0.0, 0.0]
    err = [0.0, 0.0, 0.0]
    for c in range(3):
        a_ff = sp[SP_ACC + c]
        acc[c] = 0.0 if math.isnan(a_ff) else a_ff
        if has_vel[c]:
            err[c] = vel_sp[c] - vel[c]
            acc[c] += (mc[2] if c < 2 else mc[3]) * err[c] + integral[c]
    # what the tilt limit lets through horizontally, for the anti-windup
    lift = gravity - acc[2]
    a_xy = math.sqrt(acc[0] * acc[0] + acc[1] * acc[1])
    a_xy_max = lift * math.tan(mc[6]) if lift > 0.0 else 0.0
    cut = 1.0 if a_xy <= a_xy_max or a_xy < 1e-12 else a_xy_max / a_xy
    for c in range(3):
        if not has_vel[c]:
            integral[c] = 0.0
            continue
        e = err[c]
        if c < 2:
            e -= 2.0 / mc[2] * acc[c] * (1.0 - cut)
        ki = mc[4] if c < 2 else mc[5]
        integral[c] = _limit(integral[c] + ki * e * dt, -INTEGRAL_MAX_M_S2, INTEGRAL_MAX_M_S2)
    return acc[0], acc[1], acc[2]


@njit
def acceleration_to_thrust(acc_ned, yaw_rad: float, mass_kg: float, gravity: float, mc: np.ndarray):
    """PX4's ``PositionControl::_accelerationControl`` in SI: the acceleration setpoint NED to the
    collective thrust N and the attitude (quat_xyzw) with heading ``yaw_rad``; the tilt limited to
    MPC_TILTMAX_AIR and the thrust to MPC_THR_MIN..MAX (normalised by MPC_THR_HOVER). Returns
    (thrust N, quat_xyzw, saturated)."""
    f = (acc_ned[0], acc_ned[1], acc_ned[2] - gravity)  # specific force wanted, NED
    n = norm(f)
    if n < 1e-9:
        bz = (0.0, 0.0, 1.0)
    else:
        bz = (-f[0] / n, -f[1] / n, -f[2] / n)
    # the tilt limit: body z (down in a hover) at most MPC_TILTMAX_AIR from NED down
    tilt_max = mc[6]
    if bz[2] < math.cos(tilt_max):
        h = math.sqrt(bz[0] * bz[0] + bz[1] * bz[1])
        s = math.sin(tilt_max) / h if h > 1e-12 else 0.0
        bz = (bz[0] * s, bz[1] * s, math.cos(tilt_max))
    # the collective keeps the vertical component asked for (PX4: thrust_z / body_z.z): the thrust
    # acts along -body z, so -T bz_z = m f_z
    t_per_norm = mass_kg * gravity / mc[14]
    thrust = -mass_kg * f[2] / bz[2] if bz[2] > 1e-6 else mass_kg * n
    lo = mc[15] * t_per_norm
    hi = mc[16] * t_per_norm
    sat = thrust < lo or thrust > hi
    thrust = _limit(thrust, lo, hi)
    return thrust, bodyz_to_attitude(bz, yaw_rad), sat


@njit
def _shortest_rotation(v1, v2) -> tuple[float, float, float, float]:
    """quat_xyzw rotating unit vector v1 onto unit vector v2 (PX4's ``Quatf(v1, v2)``)."""
    c = cross(v1, v2)
    d = dot(v1, v2)
    if d < -1.0 + 1e-12:  # opposite: half a turn about any axis normal to v1
        ax = cross(v1, (1.0, 0.0, 0.0))
        if norm(ax) < 1e-6:
            ax = cross(v1, (0.0, 1.0, 0.0))
        ax = scale(1.0 / norm(ax), ax)
        return (ax[0], ax[1], ax[2], 0.0)
    w = d + 1.0
    n = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2] + w * w)
    return (c[0] / n, c[1] / n, c[2] / n, w / n)


@njit
def attitude_to_rates(quat_xyzw, quat_sp_xyzw, yaw_rate_ff: float, mc: np.ndarray) -> tuple[float, float, float]:
    """PX4's ``AttitudeControl::update``: the body-rate setpoint FRD rad/s for the attitude setpoint.
    The thrust axis is corrected first and the heading with the weight MC_YAW_WEIGHT; the heading
    rate ``yaw_rate_ff`` (rad/s about NED down) is added; each axis limited to MC_*RATE_MAX."""
    r_q = rot_ned_to_body(quat_xyzw)  # rows: the body axes in NED; row 2 = body z
    r_d = rot_ned_to_body(quat_sp_xyzw)
    e_z = (r_q[2][0], r_q[2][1], r_q[2][2])
    e_zd = (r_d[2][0], r_d[2][1], r_d[2][2])
    q_red = _shortest_rotation(e_z, e_zd)
    if abs(q_red[0]) > 1.0 - 1e-5 or abs(q_red[1]) > 1.0 - 1e-5:
        qd_red = (quat_sp_xyzw[0], quat_sp_xyzw[1], quat_sp_xyzw[2], quat_sp_xyzw[3])  # half a turn of tilt
    else:
        qd_red = quat_mul(q_red, quat_xyzw)
    q_mix = quat_mul(quat_inv(qd_red), quat_sp_xyzw)
    if q_mix[3] < 0.0:
        q_mix = (-q_mix[0], -q_mix[1], -q_mix[2], -q_mix[3])
    w_m = _limit(q_mix[3], -1.0, 1.0)
    z_m = _limit(q_mix[2], -1.0, 1.0)
    yw = mc[10]
    half = (0.0, 0.0, math.sin(yw * math.asin(z_m)), math.cos(yw * math.acos(w_m)))
    qd = quat_mul(qd_red, half)
    qe = quat_mul(quat_inv(quat_xyzw), qd)
    sgn = 1.0 if qe[3] >= 0.0 else -1.0
    rate = [2.0 * sgn * qe[0] * mc[7], 2.0 * sgn * qe[1] * mc[8], 2.0 * sgn * qe[2] * mc[9]]
    if not math.isnan(yaw_rate_ff):
        down_body = matvec(r_q, (0.0, 0.0, 1.0))  # NED down in body axes
        for c in range(3):
            rate[c] += down_body[c] * yaw_rate_ff
    return (_limit(rate[0], -mc[11], mc[11]), _limit(rate[1], -mc[12], mc[12]), _limit(rate[2], -mc[13], mc[13]))


@njit
def rates_to_torque(rate_frd, rate_sp_frd, inertia, mc: np.ndarray) -> tuple[float, float, float]:
    """The rate loop: ``G = J W (omega_sp - omega) + omega x J omega`` (FRD N m), W the bandwidths
    MC_RATE_BW_RP/_Y; a NaN axis of the setpoint keeps its rate (PX4's ``mc_rate_control``)."""
    e = [0.0, 0.0, 0.0]
    for c in range(3):
        sp = rate_sp_frd[c]
        bw = mc[20] if c < 2 else mc[21]
        e[c] = 0.0 if math.isnan(sp) else bw * (sp - rate_frd[c])
    je = matvec(inertia, (e[0], e[1], e[2]))
    gyro = cross(rate_frd, matvec(inertia, rate_frd))
    return (je[0] + gyro[0], je[1] + gyro[1], je[2] + gyro[2])


@njit
def cascade(level: int, sp: np.ndarray, est, mass_kg: float, gravity: float, inertia, mc: np.ndarray,
            integral: np.ndarray, dt: float):
    """One period of the cascade from the control level ``level`` down: (thrust N, torque FRD N m,
    thrust saturated). ``est`` an Estimate; ``integral`` (3,) the velocity integral, stepped in place
    at LEVEL_TRAJECTORY and zeroed below it."""
    q = (est.quat_xyzw[0], est.quat_xyzw[1], est.quat_xyzw[2], est.quat_xyzw[3])
    sat = False
    if level == LEVEL_TRAJECTORY:
        acc = trajectory_to_acceleration(sp, est.pos_ned_m, est.vel_ned_m_s, mc, integral, gravity, dt)
        yaw = sp[SP_YAW]
        if math.isnan(yaw):
            yaw = yaw_of(q)
        thrust, q_sp, sat = acceleration_to_thrust(acc, yaw, mass_kg, gravity, mc)
        yaw_rate_ff = sp[SP_YAW_RATE]
        rate_sp = attitude_to_rates(q, q_sp, 0.0 if math.isnan(yaw_rate_ff) else yaw_rate_ff, mc)
    else:
        integral[:] = 0.0
        thrust = _limit(sp[SP_THRUST], 0.0, 1.0) * mass_kg * gravity / mc[14]
        if level == LEVEL_ATTITUDE:
            q_sp = (sp[SP_QUAT], sp[SP_QUAT + 1], sp[SP_QUAT + 2], sp[SP_QUAT + 3])
            rate_sp = attitude_to_rates(q, q_sp, sp[SP_YAW_RATE], mc)
        else:
            rate_sp = (sp[SP_RATE], sp[SP_RATE + 1], sp[SP_RATE + 2])
    torque = rates_to_torque(est.rate_frd_rad_s, rate_sp, inertia, mc)
    return thrust, torque, sat
