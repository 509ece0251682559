"""The bounded intermediary input built on the auxiliary system theta, and its exact derivatives.

(5.4)-(5.5) (also (4.27)-(4.28), (6.2)-(6.3), (6.38)-(6.39)):
``F = a_d - k_p chi(theta) - k_d chi(theta_dot)``, ``theta_ddot = F - u - a_d`` where a_d = dv_d/dt
(zero in Chapter 6). The derivatives (5.11)-(5.12) (with erratum 6 for (6.9)):
``F_dot  = j_d - k_p h(theta) theta_dot - k_d h(theta_dot) theta_ddot``
``F_ddot = s_d - k_p hdot(theta) theta_dot - (k_p h(theta) + k_d hdot(theta_dot)) theta_ddot
           - k_d h(theta_dot) theta_dddot``, ``theta_dddot = F_dot - u_dot - j_d``.

Everything that follows F (thrust, desired attitude, omega_d, omega_d_dot) is assembled here so
each law only supplies its auxiliary input u and u_dot.
"""

from __future__ import annotations

import numpy as np

from .jit import njit
from .saturation import chi, h_diag, h_dot_diag


@njit
def theta_force(theta: np.ndarray, theta_dot: np.ndarray, acc_d: np.ndarray, k_p: float, k_d: float) -> np.ndarray:
    """F of (5.4), NED m/s^2."""
    return acc_d - k_p * chi(theta) - k_d * chi(theta_dot)


@njit
def theta_force_rate(
    theta: np.ndarray, theta_dot: np.ndarray, theta_ddot: np.ndarray, jerk_d: np.ndarray, k_p: float, k_d: float
) -> np.ndarray:
    """F_dot of (5.11)."""
    return jerk_d - k_p * h_diag(theta) * theta_dot - k_d * h_diag(theta_dot) * theta_ddot


@njit
def theta_force_accel(
    theta: np.ndarray,
    theta_dot: np.ndarray,
    theta_ddot: np.ndarray,
    theta_dddot: np.ndarray,
    snap_d: np.ndarray,
    k_p: float,
    k_d: float,
) -> np.ndarray:
    """F_ddot of (5.12) / (6.9) with erratum 6 (the last term carries h, not hdot)."""
    return (
        snap_d
        - k_p * h_dot_diag(theta, theta_dot) * theta_dot
        - (k_p * h_diag(theta) + k_d * h_dot_diag(theta_dot, theta_ddot)) * theta_ddot
        - k_d * h_diag(theta_dot) * theta_dddot
    )
