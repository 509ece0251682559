"""Quad-X rotor model: allocation of (thrust, torque) to four rotors, thrust limits, motor lag.

Rotor layout (PX4 quad-X numbering, FRD body): 1 front-right, 2 rear-left, 3 front-left,
4 rear-right; rotors 1-2 spin counter-clockwise seen from above, 3-4 clockwise. Each rotor i
produces thrust f_i >= 0 along -z_body and a reaction yaw torque ``s_i * k_m * f_i``.

    [T, Gx, Gy, Gz]^T = A f,  A = [[1, 1, 1, 1],
                                   [-d, d, d, -d],      roll  (+x torque: left rotors push up)
                                   [d, -d, d, -d],      pitch (+y torque: front rotors push up)
                                   [k_m, k_m, -k_m, -k_m]]   yaw
with d = arm / sqrt(2). The commanded f = A^-1 [T, G] is clipped to [0, f_max] (thrust first is
not prioritised: a saturated command loses authority on all axes, as a real ESC mixer without
prioritisation would), then each rotor follows ``f_dot = (f_cmd - f) / tau`` exactly discretised.
"""

from __future__ import annotations

import numpy as np

from autopilot.control.jit import njit


@njit
def rotor_update(
    rotor_thrust_n: np.ndarray,
    thrust_cmd_n: float,
    torque_cmd_frd_nm,
    alloc: np.ndarray,
    alloc_inv: np.ndarray,
    max_thrust_n: float,
    lag_factor: float,
) -> tuple[float, tuple[float, float, float], int]:
    """Advance the four rotor thrusts ``rotor_thrust_n`` (4,) in place by one step; returns (T,
    Gamma (3 floats), saturated flag). ``lag_factor = exp(-dt / tau)`` (0 for an ideal motor).
    No allocation (the engine's inner loop)."""
    sat = 0
    w0 = thrust_cmd_n
    w1 = torque_cmd_frd_nm[0]
    w2 = torque_cmd_frd_nm[1]
    w3 = torque_cmd_frd_nm[2]
    for i in range(4):
        f = alloc_inv[i, 0] * w0 + alloc_inv[i, 1] * w1 + alloc_inv[i, 2] * w2 + alloc_inv[i, 3] * w3
        if f < 0.0:
            f = 0.0
            sat = 1
        elif f > max_thrust_n:
            f = max_thrust_n
            sat = 1
        rotor_thrust_n[i] = f + (rotor_thrust_n[i] - f) * lag_factor
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    t3 = 0.0
    for i in range(4):
        fi = rotor_thrust_n[i]
        t0 += alloc[0, i] * fi
        t1 += alloc[1, i] * fi
        t2 += alloc[2, i] * fi
        t3 += alloc[3, i] * fi
    return t0, (t1, t2, t3), sat


@njit
def rotor_step(
    rotor_thrust_n: np.ndarray,
    thrust_cmd_n: float,
    torque_cmd_frd_nm: np.ndarray,
    alloc: np.ndarray,
    alloc_inv: np.ndarray,
    max_thrust_n: float,
    lag_factor: float,
) -> tuple[np.ndarray, float, np.ndarray, int]:
    """:func:`rotor_update` on a copy: returns (thrusts (4,), T, Gamma (3,), saturated flag)."""
    f = rotor_thrust_n.copy()
    t, g, sat = rotor_update(f, thrust_cmd_n, torque_cmd_frd_nm, alloc, alloc_inv, max_thrust_n, lag_factor)
    return f, t, np.array([g[0], g[1], g[2]]), sat
