"""Rigid-body VTOL of (2.9)-(2.12) in NED with fixed-step RK4 and quaternion renormalisation.

State vector ``x`` (13,) float64 in the layout of :mod:`autopilot.spec.plant` (``pos_ned_m[0:3],
vel_ned_m_s[3:6], quat_xyzw[6:10]`` body-to-NED in document order, ``rate_frd_rad_s[10:13]``); the
body's parameters are :class:`autopilot.spec.plant.RigidBodyParams`. Inputs held over a step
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
    """dx/dt of the 13-state model; written out in scalars for speed under numba."""
    dx = np.empty(13)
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
    dx[0] = x[3]
    dx[1] = x[4]
    dx[2] = x[5]
    dx[3] = -a * bx + force_ext_ned_n[0] / mass_kg
    dx[4] = -a * by + force_ext_ned_n[1] / mass_kg
    dx[5] = gravity - a * bz + force_ext_ned_n[2] / mass_kg
    # Q_dot = 1/2 [(eta I + S(q)) omega; -q^T omega]
    dx[6] = 0.5 * (qw * wx + qy * wz - qz * wy)
    dx[7] = 0.5 * (qw * wy + qz * wx - qx * wz)
    dx[8] = 0.5 * (qw * wz + qx * wy - qy * wx)
    dx[9] = -0.5 * (qx * wx + qy * wy + qz * wz)
    jw0 = inertia[0, 0] * wx + inertia[0, 1] * wy + inertia[0, 2] * wz
    jw1 = inertia[1, 0] * wx + inertia[1, 1] * wy + inertia[1, 2] * wz
    jw2 = inertia[2, 0] * wx + inertia[2, 1] * wy + inertia[2, 2] * wz
    m0 = torque_frd_nm[0] - (wy * jw2 - wz * jw1)
    m1 = torque_frd_nm[1] - (wz * jw0 - wx * jw2)
    m2 = torque_frd_nm[2] - (wx * jw1 - wy * jw0)
    dx[10] = inertia_inv[0, 0] * m0 + inertia_inv[0, 1] * m1 + inertia_inv[0, 2] * m2
    dx[11] = inertia_inv[1, 0] * m0 + inertia_inv[1, 1] * m1 + inertia_inv[1, 2] * m2
    dx[12] = inertia_inv[2, 0] * m0 + inertia_inv[2, 1] * m1 + inertia_inv[2, 2] * m2
    return dx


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
    """One classical RK4 step of length dt (s) with held inputs; the quaternion is renormalised."""
    k1 = state_derivative(x, thrust_n, torque_frd_nm, force_ext_ned_n, mass_kg, inertia, inertia_inv, gravity)
    k2 = state_derivative(
        x + 0.5 * dt * k1, thrust_n, torque_frd_nm, force_ext_ned_n, mass_kg, inertia, inertia_inv, gravity
    )
    k3 = state_derivative(
        x + 0.5 * dt * k2, thrust_n, torque_frd_nm, force_ext_ned_n, mass_kg, inertia, inertia_inv, gravity
    )
    k4 = state_derivative(
        x + dt * k3, thrust_n, torque_frd_nm, force_ext_ned_n, mass_kg, inertia, inertia_inv, gravity
    )
    out = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    n = math.sqrt(out[6] ** 2 + out[7] ** 2 + out[8] ** 2 + out[9] ** 2)
    out[6] /= n
    out[7] /= n
    out[8] /= n
    out[9] /= n
    return out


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
    for _ in range(n_steps):
        x = rk4_step(x, dt, thrust_n, torque_frd_nm, force_ext_ned_n, mass_kg, inertia, inertia_inv, gravity)
    return x
