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
def rotor_step(
    rotor_thrust_n: np.ndarray,
    thrust_cmd_n: float,
    torque_cmd_frd_nm: np.ndarray,
    alloc: np.ndarray,
    alloc_inv: np.ndarray,
    max_thrust_n: float,
    lag_factor: float,
) -> tuple[np.ndarray, float, np.ndarray, int]:
    """Advance the four rotor thrusts by one step; returns (thrusts, T, Gamma, saturated flag).

    ``lag_factor = exp(-dt / tau)`` (0 for an ideal motor).
    """
    w = np.empty(4)
    w[0] = thrust_cmd_n
    w[1:] = torque_cmd_frd_nm
    f_cmd = alloc_inv @ w
    sat = 0
    for i in range(4):
        if f_cmd[i] < 0.0:
            f_cmd[i] = 0.0
            sat = 1
        elif f_cmd[i] > max_thrust_n:
            f_cmd[i] = max_thrust_n
            sat = 1
    f = f_cmd + (rotor_thrust_n - f_cmd) * lag_factor
    out = alloc @ f
    return f, out[0], out[1:].copy(), sat
