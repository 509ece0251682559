"""Motors: the rotors' thrusts following the actuator commands, and the wrench they make.

A rotor commanded u (0..1, normalised to its full thrust ``rotor_max_n``) is driven toward
``f_cmd = clip(u f_max, 0, f_max)`` (it can neither pull nor exceed full thrust) and follows it as
``f_dot = (f_cmd - f) / tau``, exactly discretised over a physics step. The wrench is
``[T, Gx, Gy, Gz] = A f`` with the airframe's allocation A (:func:`autopilot.control.mixer.quad_x_allocation`
is the quad-X one; the simulator's own copy, which need not be the flight software's).
"""

from __future__ import annotations

import numpy as np

from autopilot.control.jit import njit


@njit
def motors_update(rotor_thrust_n: np.ndarray, u, alloc: np.ndarray, rotor_max_n: float, lag_factor: float):
    """Advance the four rotor thrusts ``rotor_thrust_n`` (4,) N in place by one step toward the
    commands ``u`` (4 floats, 0..1); returns (T N, Gamma FRD N m as 3 floats). ``lag_factor =
    exp(-dt / tau)`` (0 for an ideal motor). No allocation (the plant step's inner loop)."""
    for i in range(4):
        f = u[i] * rotor_max_n
        if f < 0.0:
            f = 0.0
        elif f > rotor_max_n:
            f = rotor_max_n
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
    return t0, (t1, t2, t3)
