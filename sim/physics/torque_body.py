"""The torque-actuated rigid body of Chapter 3 (spacecraft): attitude only, no thrust, no gravity.

    Q_dot = T(Q) omega                 (3.1)
    J omega_dot = Gamma - omega x J omega  (3.2)

It keeps the 13-state layout of :mod:`autopilot.scenario.physical` (position and velocity stay where they
start, at rest), so logs, telemetry and the vehicle process read it as they read a VTOL: the
attitude equations are those of :mod:`sim.physics.rigid_body` (the same RK4, with thrust, gravity
and external force zero). The applied torque is the commanded one with its norm limited to
``max_torque_nm`` (infinite: no limit), the actuator bound the a-priori bounds (3.27)/(3.37) are
checked against.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control.jit import njit
from autopilot.control.vec import ZERO3, mat3, scale

from .rigid_body import rk4_tuple


@njit
def limit_torque(torque_frd_nm, max_torque_nm: float):
    """The torque with its Euclidean norm limited to ``max_torque_nm`` (direction kept)."""
    n = math.sqrt(torque_frd_nm[0] ** 2 + torque_frd_nm[1] ** 2 + torque_frd_nm[2] ** 2)
    if n <= max_torque_nm:
        return (float(torque_frd_nm[0]), float(torque_frd_nm[1]), float(torque_frd_nm[2]))
    return scale(max_torque_nm / n, torque_frd_nm)


@njit
def spacecraft_period(x, torque_cmd_frd_nm, inertia, inertia_inv, dt_phys: float, n_sub: int, max_torque_nm: float):
    """``n_sub`` RK4 steps of (3.1)-(3.2) with the torque held: (x as a 13-tuple, applied torque).
    ``inertia``/``inertia_inv``: 3x3 tuple matrices."""
    tq = limit_torque(torque_cmd_frd_nm, max_torque_nm)
    xi = (x[0], x[1], x[2], 0.0, 0.0, 0.0, x[6], x[7], x[8], x[9], x[10], x[11], x[12])
    for _ in range(n_sub):
        xi = rk4_tuple(xi, dt_phys, 0.0, tq, ZERO3, 1.0, inertia, inertia_inv, 0.0)
    return xi, tq


@njit
def coast_periods(n: int, x: np.ndarray, inertia: np.ndarray, inertia_inv: np.ndarray, dt_ctrl: float,
                  n_sub: int) -> np.ndarray:
    """``n`` control periods without torque (a body outside its formation law drifts): x (13,)."""
    j = mat3(inertia)
    j_inv = mat3(inertia_inv)
    xt = (x[0], x[1], x[2], 0.0, 0.0, 0.0, x[6], x[7], x[8], x[9], x[10], x[11], x[12])
    for _ in range(n):
        xt, _tq = spacecraft_period(xt, ZERO3, j, j_inv, dt_ctrl / n_sub, n_sub, math.inf)
    out = np.empty(13)
    for c in range(13):
        out[c] = xt[c]
    return out


@njit
def torque_period(x: np.ndarray, u: np.ndarray, inertia: np.ndarray, inertia_inv: np.ndarray, dt_ctrl: float,
                  n_sub: int, max_torque_nm: float) -> tuple[np.ndarray, np.ndarray]:
    """One control period with the actuators ``u`` (4,) = [0, torque FRD N m] held: (x (13,),
    applied torque (3,))."""
    xt, tq = spacecraft_period(x, (u[1], u[2], u[3]), mat3(inertia), mat3(inertia_inv), dt_ctrl / n_sub, n_sub,
                               max_torque_nm)
    out = np.empty(13)
    for c in range(13):
        out[c] = xt[c]
    return out, np.array([tq[0], tq[1], tq[2]])
