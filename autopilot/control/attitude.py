"""Attitude tracking torque of (4.19)-(4.20) / (5.13)-(5.15) and the auxiliary rate beta.

``Gamma = H + J beta_dot - k_q q~ - k_Omega (omega~ - beta)`` with
``H = S(omega) J omega - J S(omega~) R(Q~) omega_d + J R(Q~) omega_d_dot`` gives the closed loop
``J Omega_dot = -k_q q~ - k_Omega Omega`` (4.23), ``Omega = omega~ - beta``.

Two families of beta:

* compensating, (4.21)/(5.14)/(5.24)/(5.36)/(4.41): ``beta = -k_beta q~ + (2T/(k_q m)) S(qbar)^T R(Q) y``
  for a translational error ``y`` (z, v~, or the observer's nu); its derivative (4.26)/(5.22) with
  the GUIDE's errata 4 (sign of d/dt 2T/(k_q m)) and 5 (S(qbar), not S(q~));
* plain, (5.51)/(6.28): ``beta = -k_beta q~`` (erratum 3: the text prints +k_beta q~, the Lyapunov
  derivative (A.163) needs the minus sign). It is the compensating form with ``y = 0``.

For the velocity-free Theorems 4.2 and 5.2 the torques (4.40)/(5.35) equal this torque evaluated with
the estimated ``omega_d_dot = Psi1 - Psi2 w_hat``; the laws pass that estimate in.
"""

from __future__ import annotations

import numpy as np

from .jit import njit
from .quaternion import cross, q_bar, quat_inv, quat_mul, rot_ned_to_body, skew


@njit
def attitude_error(
    quat_xyzw: np.ndarray, rate_frd: np.ndarray, quat_d_xyzw: np.ndarray, rate_d_frd: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(2.13), (2.15), (2.17): error quaternion Q~ = Q_d^-1 (.) Q, R(Q~), and omega~ (FRD, rad/s)."""
    err = quat_mul(quat_inv(quat_d_xyzw), quat_xyzw)
    r_err = rot_ned_to_body(err)
    rate_err = rate_frd - r_err @ rate_d_frd
    return err, r_err, rate_err


@njit
def thrust_perturbation(thrust_over_mass: float, r_body: np.ndarray, err_xyzw: np.ndarray) -> np.ndarray:
    """(2T/m) R(Q)^T S(qbar) q~ (NED, m/s^2): the translational perturbation of (4.11)/(5.1)."""
    return 2.0 * thrust_over_mass * (r_body.T @ (skew(q_bar(err_xyzw)) @ err_xyzw[:3]))


@njit
def beta_and_rate(
    k_beta: float,
    k_q: float,
    thrust_over_mass: float,
    thrust_over_mass_dot: float,
    err_xyzw: np.ndarray,
    rate_err: np.ndarray,
    r_body: np.ndarray,
    rate_frd: np.ndarray,
    y: np.ndarray,
    y_dot: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """beta and d(beta)/dt of the compensating family; y = y_dot = 0 gives the plain beta.

    ``thrust_over_mass`` is T/m (m/s^2), ``y``/``y_dot`` a translational error in NED and its rate.
    """
    q = err_xyzw[:3]
    eta = err_xyzw[3]
    q_dot = 0.5 * (eta * rate_err + cross(q, rate_err))
    eta_dot = -0.5 * (q[0] * rate_err[0] + q[1] * rate_err[1] + q[2] * rate_err[2])
    qb = q_bar(err_xyzw)
    qb_dot = np.empty(3)
    qb_dot[0] = q_dot[1]
    qb_dot[1] = -q_dot[0]
    qb_dot[2] = -eta_dot
    c = 2.0 * thrust_over_mass / k_q
    c_dot = 2.0 * thrust_over_mass_dot / k_q  # erratum 4: = -(2m/(k_q T)) (g e3 - F)^T F_dot
    ry = r_body @ y
    s_t = skew(qb).T
    beta = -k_beta * q + c * (s_t @ ry)
    # d/dt (S(qbar)^T R) = S(qbar_dot)^T R - S(qbar)^T S(omega) R
    d_ry = skew(qb_dot).T @ ry - s_t @ cross(rate_frd, ry)
    beta_dot = -k_beta * q_dot + c_dot * (s_t @ ry) + c * (d_ry + s_t @ (r_body @ y_dot))
    return beta, beta_dot


@njit
def tracking_torque(
    inertia: np.ndarray,
    k_q: float,
    k_omega_axis: np.ndarray,
    rate_frd: np.ndarray,
    err_xyzw: np.ndarray,
    r_err: np.ndarray,
    rate_err: np.ndarray,
    rate_d_frd: np.ndarray,
    rate_d_dot_frd: np.ndarray,
    beta: np.ndarray,
    beta_dot: np.ndarray,
) -> np.ndarray:
    """Torque (5.13) with H of (5.15), FRD N m. ``k_omega_axis`` is the per-axis damping gain."""
    h = (
        cross(rate_frd, inertia @ rate_frd)
        - inertia @ cross(rate_err, r_err @ rate_d_frd)
        + inertia @ (r_err @ rate_d_dot_frd)
    )
    return h + inertia @ beta_dot - k_q * err_xyzw[:3] - k_omega_axis * (rate_err - beta)
