"""Rigid-body VTOL of (2.9)-(2.12) in NED with fixed-step RK4 and quaternion renormalisation.

State vector ``x`` (13,) float64 in the layout of :mod:`autopilot.scenario.physical` (``pos_ned_m[0:3],
vel_ned_m_s[3:6], quat_xyzw[6:10]`` body-to-NED in document order, ``rate_frd_rad_s[10:13]``); the
body's parameters are :class:`autopilot.scenario.physical.RigidBodyParams`. Inputs held over a step
(zero-order hold): thrust T (N, along -body z), torque Gamma (FRD, N m), and an external force
(NED, N; wind drag, contact).

    p_dot = v
    v_dot = g e3 - (T/m) R(Q)^T e3 + f_ext/m                  (2.12)
    Q_dot = T(Q) omega                                        (2.9)-(2.10)
    J omega_dot = Gamma - omega x J omega                      (2.11)

Deterministic: the same inputs give bit-identical trajectories.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control.jit import njit
from autopilot.control.vec import mat3


@njit
def derivative13(x, thrust_n: float, torque_frd_nm, force_ext_ned_n, mass_kg: float, inertia, inertia_inv,
                 gravity: float):
    """dx/dt of the 13-state model as a 13-tuple (x: array or tuple; no allocation)."""
    qx = x[6]
    qy = x[7]
    qz = x[8]
    qw = x[9]
    wx = x[10]
    wy = x[11]
    wz = x[12]
    # R(Q)^T e3 = third column of the Hamilton body-to-NED matrix
    bx = 2.0 * (qx * qz + qw * qy)
    by = 2.0 * (qy * qz - qw * qx)
    bz = qw * qw - qx * qx - qy * qy + qz * qz
    a = thrust_n / mass_kg
    jw0 = inertia[0][0] * wx + inertia[0][1] * wy + inertia[0][2] * wz
    jw1 = inertia[1][0] * wx + inertia[1][1] * wy + inertia[1][2] * wz
    jw2 = inertia[2][0] * wx + inertia[2][1] * wy + inertia[2][2] * wz
    m0 = torque_frd_nm[0] - (wy * jw2 - wz * jw1)
    m1 = torque_frd_nm[1] - (wz * jw0 - wx * jw2)
    m2 = torque_frd_nm[2] - (wx * jw1 - wy * jw0)
    return (
        x[3], x[4], x[5],
        -a * bx + force_ext_ned_n[0] / mass_kg,
        -a * by + force_ext_ned_n[1] / mass_kg,
        gravity - a * bz + force_ext_ned_n[2] / mass_kg,
        # Q_dot = 1/2 [(eta I + S(q)) omega; -q^T omega]
        0.5 * (qw * wx + qy * wz - qz * wy),
        0.5 * (qw * wy + qz * wx - qx * wz),
        0.5 * (qw * wz + qx * wy - qy * wx),
        -0.5 * (qx * wx + qy * wy + qz * wz),
        inertia_inv[0][0] * m0 + inertia_inv[0][1] * m1 + inertia_inv[0][2] * m2,
        inertia_inv[1][0] * m0 + inertia_inv[1][1] * m1 + inertia_inv[1][2] * m2,
        inertia_inv[2][0] * m0 + inertia_inv[2][1] * m1 + inertia_inv[2][2] * m2,
    )


@njit
def _axpy13(h: float, k, x):
    """x + h k for 13-tuples (x may be an array)."""
    return (x[0] + h * k[0], x[1] + h * k[1], x[2] + h * k[2], x[3] + h * k[3], x[4] + h * k[4],
            x[5] + h * k[5], x[6] + h * k[6], x[7] + h * k[7], x[8] + h * k[8], x[9] + h * k[9],
            x[10] + h * k[10], x[11] + h * k[11], x[12] + h * k[12])


@njit
def _rk4_sum(x, h: float, k1, k2, k3, k4):
    """x + h (k1 + 2 k2 + 2 k3 + k4) / 6 with the quaternion renormalised."""
    c = h / 6.0
    y0 = x[0] + c * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
    y1 = x[1] + c * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
    y2 = x[2] + c * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
    y3 = x[3] + c * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
    y4 = x[4] + c * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
    y5 = x[5] + c * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5])
    y6 = x[6] + c * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6])
    y7 = x[7] + c * (k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7])
    y8 = x[8] + c * (k1[8] + 2.0 * k2[8] + 2.0 * k3[8] + k4[8])
    y9 = x[9] + c * (k1[9] + 2.0 * k2[9] + 2.0 * k3[9] + k4[9])
    y10 = x[10] + c * (k1[10] + 2.0 * k2[10] + 2.0 * k3[10] + k4[10])
    y11 = x[11] + c * (k1[11] + 2.0 * k2[11] + 2.0 * k3[11] + k4[11])
    y12 = x[12] + c * (k1[12] + 2.0 * k2[12] + 2.0 * k3[12] + k4[12])
    n = math.sqrt(y6 * y6 + y7 * y7 + y8 * y8 + y9 * y9)
    return (y0, y1, y2, y3, y4, y5, y6 / n, y7 / n, y8 / n, y9 / n, y10, y11, y12)


@njit
def rk4_tuple(x, dt: float, thrust_n: float, torque_frd_nm, force_ext_ned_n, mass_kg: float, inertia,
              inertia_inv, gravity: float):
    """One classical RK4 step of length dt (s) with held inputs, quaternion renormalised: the
    13-state as a tuple (``inertia``, ``inertia_inv``: 3x3 arrays or tuple matrices)."""
    k1 = derivative13(x, thrust_n, torque_frd_nm, force_ext_ned_n, mass_kg, inertia, inertia_inv, gravity)
    k2 = derivative13(_axpy13(0.5 * dt, k1, x), thrust_n, torque_frd_nm, force_ext_ned_n, mass_kg, inertia,
                      inertia_inv, gravity)
    k3 = derivative13(_axpy13(0.5 * dt, k2, x), thrust_n, torque_frd_nm, force_ext_ned_n, mass_kg, inertia,
                      inertia_inv, gravity)
    k4 = derivative13(_axpy13(dt, k3, x), thrust_n, torque_frd_nm, force_ext_ned_n, mass_kg, inertia,
                      inertia_inv, gravity)
    return _rk4_sum(x, dt, k1, k2, k3, k4)


@njit
def to_array13(t) -> np.ndarray:
    out = np.empty(13)
    for k in range(13):
        out[k] = t[k]
    return out


@njit
def state_derivative(
    x: np.ndarray,
    thrust_n: float,
    torque_frd_nm: np.ndarray,
    force_ext_ned_n: np.ndarray,
    mass_kg: float,
    inertia: np.ndarray,
    inertia_inv: np.ndarray,
    gravity: float,
) -> np.ndarray:
    """dx/dt of the 13-state model, (13,)."""
    return to_array13(derivative13(x, thrust_n, torque_frd_nm, force_ext_ned_n, mass_kg, mat3(inertia),
                                   mat3(inertia_inv), gravity))


@njit
def rk4_step(
    x: np.ndarray,
    dt: float,
    thrust_n: float,
    torque_frd_nm: np.ndarray,
    force_ext_ned_n: np.ndarray,
    mass_kg: float,
    inertia: np.ndarray,
    inertia_inv: np.ndarray,
    gravity: float,
) -> np.ndarray:
    """One classical RK4 step of length dt (s) with held inputs; the quaternion is renormalised. (13,)"""
    return to_array13(rk4_tuple(x, dt, thrust_n, torque_frd_nm, force_ext_ned_n, mass_kg, mat3(inertia),
                                mat3(inertia_inv), gravity))


@njit
def rk4_steps(
    x: np.ndarray,
    dt: float,
    n_steps: int,
    thrust_n: float,
    torque_frd_nm: np.ndarray,
    force_ext_ned_n: np.ndarray,
    mass_kg: float,
    inertia: np.ndarray,
    inertia_inv: np.ndarray,
    gravity: float,
) -> np.ndarray:
    """``n_steps`` RK4 steps with the same held inputs (the ZOH interval of one control period)."""
    j = mat3(inertia)
    j_inv = mat3(inertia_inv)
    xt = rk4_tuple(x, dt, thrust_n, torque_frd_nm, force_ext_ned_n, mass_kg, j, j_inv, gravity)
    for _ in range(n_steps - 1):
        xt = rk4_tuple(xt, dt, thrust_n, torque_frd_nm, force_ext_ned_n, mass_kg, j, j_inv, gravity)
    return to_array13(xt) if n_steps > 0 else x.copy()
