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

from .jit import njit
from .quaternion import q_bar, quat_inv, quat_mul, rot_ned_to_body
from .vec import add, axpy, cross, dot, matTvec, matvec, mul, scale, sub, v3


@njit
def attitude_error(quat_xyzw, rate_frd, quat_d_xyzw, rate_d_frd):
    """(2.13), (2.15), (2.17): error quaternion Q~ = Q_d^-1 (.) Q, R(Q~), and omega~ (FRD, rad/s)."""
    err = quat_mul(quat_inv(quat_d_xyzw), quat_xyzw)
    r_err = rot_ned_to_body(err)
    rate_err = sub(rate_frd, matvec(r_err, rate_d_frd))
    return err, r_err, rate_err


@njit
def thrust_perturbation(thrust_over_mass: float, r_body, err_xyzw) -> tuple[float, float, float]:
    """(2T/m) R(Q)^T S(qbar) q~ (NED, m/s^2): the translational perturbation of (4.11)/(5.1)."""
    return scale(2.0 * thrust_over_mass, matTvec(r_body, cross(q_bar(err_xyzw), err_xyzw)))


@njit
def beta_and_rate(
    k_beta: float,
    k_q: float,
    thrust_over_mass: float,
    thrust_over_mass_dot: float,
    err_xyzw,
    rate_err,
    r_body,
    rate_frd,
    y,
    y_dot,
):
    """beta and d(beta)/dt of the compensating family; y = y_dot = 0 gives the plain beta.

    ``thrust_over_mass`` is T/m (m/s^2), ``y``/``y_dot`` a translational error in NED and its rate.
    """
    q = v3(err_xyzw)
    eta = err_xyzw[3]
    q_dot = scale(0.5, axpy(eta, rate_err, cross(q, rate_err)))
    eta_dot = -0.5 * dot(q, rate_err)
    qb = q_bar(err_xyzw)
    qb_dot = (q_dot[1], -q_dot[0], -eta_dot)
    c = 2.0 * thrust_over_mass / k_q
    c_dot = 2.0 * thrust_over_mass_dot / k_q  # erratum 4: = -(2m/(k_q T)) (g e3 - F)^T F_dot
    ry = matvec(r_body, y)
    # S(qbar)^T v = -qbar x v
    s_t_ry = cross(ry, qb)
    beta = axpy(-k_beta, q, scale(c, s_t_ry))
    # d/dt (S(qbar)^T R) = S(qbar_dot)^T R - S(qbar)^T S(omega) R
    d_ry = sub(cross(ry, qb_dot), cross(cross(rate_frd, ry), qb))
    inner = add(d_ry, cross(matvec(r_body, y_dot), qb))
    beta_dot = add(axpy(-k_beta, q_dot, scale(c_dot, s_t_ry)), scale(c, inner))
    return beta, beta_dot


@njit
def tracking_torque(
    inertia,
    k_q: float,
    k_omega_axis,
    rate_frd,
    err_xyzw,
    r_err,
    rate_err,
    rate_d_frd,
    rate_d_dot_frd,
    beta,
    beta_dot,
) -> tuple[float, float, float]:
    """Torque (5.13) with H of (5.15), FRD N m. ``inertia``: a 3x3 tuple matrix (see vec.mat3);
    ``k_omega_axis`` the per-axis damping gain."""
    h = add(sub(cross(rate_frd, matvec(inertia, rate_frd)),
                matvec(inertia, cross(rate_err, matvec(r_err, rate_d_frd)))),
            matvec(inertia, matvec(r_err, rate_d_dot_frd)))
    return sub(sub(add(h, matvec(inertia, beta_dot)), scale(k_q, err_xyzw)), mul(k_omega_axis, sub(rate_err, beta)))
