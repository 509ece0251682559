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

from .jit import njit
from .saturation import chi, h_diag, h_dot_diag
from .vec import axpy, mul, scale, sub


@njit
def theta_force(theta, theta_dot, acc_d, k_p: float, k_d: float) -> tuple[float, float, float]:
    """F of (5.4), NED m/s^2."""
    return sub(sub(acc_d, scale(k_p, chi(theta))), scale(k_d, chi(theta_dot)))


@njit
def theta_force_rate(theta, theta_dot, theta_ddot, jerk_d, k_p: float, k_d: float) -> tuple[float, float, float]:
    """F_dot of (5.11)."""
    return sub(sub(jerk_d, scale(k_p, mul(h_diag(theta), theta_dot))), scale(k_d, mul(h_diag(theta_dot), theta_ddot)))


@njit
def theta_force_accel(
    theta, theta_dot, theta_ddot, theta_dddot, snap_d, k_p: float, k_d: float
) -> tuple[float, float, float]:
    """F_ddot of (5.12) / (6.9) with erratum 6 (the last term carries h, not hdot)."""
    mid = axpy(k_p, h_diag(theta), scale(k_d, h_dot_diag(theta_dot, theta_ddot)))
    return sub(sub(sub(snap_d, scale(k_p, mul(h_dot_diag(theta, theta_dot), theta_dot))), mul(mid, theta_ddot)),
               scale(k_d, mul(h_diag(theta_dot), theta_dddot)))
