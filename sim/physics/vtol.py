"""A VTOL's plant step and its sensors: actuators in, the body advanced, sensor samples out.

:func:`vtol_period` advances the rigid body of :mod:`sim.physics.rigid_body` one control period (``n_sub`` RK4
steps) with the actuators held (zero-order hold), through the motors of :mod:`sim.physics.motors`
(or, for the ideal airframe, the thrust and torque as given) and the ground plane.
:func:`sense` samples the sensors of :mod:`autopilot.plant`'s layout from the true state.
"""

from __future__ import annotations

import numpy as np

from autopilot.control.jit import njit
from autopilot.control.quaternion import rot_ned_to_body
from autopilot.control.vec import v3

from .motors import motors_update
from .rigid_body import rk4_tuple
from .world import ground_contact13, noisy13


@njit
def as13(x):
    """The 13-state (array row or tuple) as a 13-tuple."""
    return (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11], x[12])


@njit
def store13(out: np.ndarray, t) -> None:
    for k in range(13):
        out[k] = t[k]


@njit
def drag_force(x, wind_ned_m_s, drag_n_per_m_s: float):
    """Linear drag on the airspeed (NED N, 3 floats) at state ``x``: -c (v - wind)."""
    return (-drag_n_per_m_s * (x[3] - wind_ned_m_s[0]), -drag_n_per_m_s * (x[4] - wind_ned_m_s[1]),
            -drag_n_per_m_s * (x[5] - wind_ned_m_s[2]))


@njit
def vtol_period(
    x,
    u,
    force_ext_ned_n,
    mass_kg: float,
    inertia,
    inertia_inv,
    gravity: float,
    dt_phys: float,
    n_sub: int,
    rotors_on: bool,
    rotor_thrust: np.ndarray,
    alloc: np.ndarray,
    rotor_max_n: float,
    rotor_lag: float,
    ground_on: bool,
    ground_down_m: float,
):
    """``n_sub`` RK4 steps of one body with the actuators ``u`` (4 floats) held. ``rotors_on``: u are
    the normalised rotor commands, through the motors (``rotor_thrust`` (4,) N updated in place);
    otherwise u = [T N, Gx, Gy, Gz N m] act as given (the ideal airframe). ``inertia``/``inertia_inv``:
    3x3 tuple matrices (vec.mat3). Returns (x as a 13-tuple, applied thrust N, applied torque (3
    floats), landed). No allocation."""
    xi = as13(x)
    thrust = u[0]
    torque = (u[1], u[2], u[3])
    weight = mass_kg * gravity
    landed = 0
    for _ in range(n_sub):
        if rotors_on:
            thrust, torque = motors_update(rotor_thrust, u, alloc, rotor_max_n, rotor_lag)
        xi = rk4_tuple(xi, dt_phys, thrust, v3(torque), force_ext_ned_n, mass_kg, inertia, inertia_inv, gravity)
        if ground_on:
            xi, landed = ground_contact13(xi, ground_down_m, thrust, weight)
    return xi, thrust, torque, landed


@njit
def sense(x, r: np.ndarray, scales: np.ndarray, gyro_bias: np.ndarray, thrust_n: float, force_ext_ned_n,
          mass_kg: float, gravity: float, landed: int):
    """The sensors at true state ``x`` (13,) as a 16-tuple in :mod:`autopilot.plant`'s layout:
    position and velocity of the navigation fix, the attitude sensor's quaternion, the gyro (body
    rate plus bias), each with the errors the standard normals ``r`` (12,) scale by ``scales`` =
    (pos m, vel m/s, att rad, rate rad/s); then the accelerometer's specific force (FRD, m/s^2)
    under the thrust ``thrust_n`` and the external force acting (on the ground: the support)."""
    s = noisy13(x, r, scales, gyro_bias)
    if landed:
        f = (0.0, 0.0, -gravity)
        fb = rot_ned_to_body((x[6], x[7], x[8], x[9]))
        ax = fb[0][2] * f[2]
        ay = fb[1][2] * f[2]
        az = fb[2][2] * f[2]
    else:
        rb = rot_ned_to_body((x[6], x[7], x[8], x[9]))
        fx = force_ext_ned_n[0] / mass_kg
        fy = force_ext_ned_n[1] / mass_kg
        fz = force_ext_ned_n[2] / mass_kg
        ax = rb[0][0] * fx + rb[0][1] * fy + rb[0][2] * fz
        ay = rb[1][0] * fx + rb[1][1] * fy + rb[1][2] * fz
        az = rb[2][0] * fx + rb[2][1] * fy + rb[2][2] * fz - thrust_n / mass_kg
    return (s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10], s[11], s[12], ax, ay, az)
