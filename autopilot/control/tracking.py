"""Single-vehicle trajectory tracking: Theorem 4.1 (full state) and Theorem 4.2 (no linear velocity).

Same signature as the formation laws; ``nb`` is ignored (pass an empty ``Neighbours``).

* ``thm4_1``: (4.12) ``F = a_d - k_p chi(p~) - k_d chi(v~)``, torque (4.19) with beta (4.21)
  (erratum 5: S(qbar)) and beta_dot (4.26) (errata 4, 5). F_ddot needs d/dt of the perturbation;
  we use its equivalent form ``v~_dot = g e3 - (T/m) R^T e3 - a_d`` (Property 2.1) and
  differentiate that, which uses the measured body rate.
* ``thm4_2``: auxiliary system (4.27)-(4.32), observer (4.39), torque (4.40) with beta (4.41),
  gains subject to (4.42). Here ``xi = p~ - theta`` and the observer estimates ``z = xi_dot``.
"""

from __future__ import annotations

import numpy as np

from .attitude import attitude_error, beta_and_rate, thrust_perturbation, tracking_torque
from .auxiliary import theta_force, theta_force_accel, theta_force_rate
from .extraction import extract, extraction_margin, thrust_rate_over_mass, xi_matrix, xi_matrix_dot
from .jit import njit
from .quaternion import cross, rot_ned_to_body
from .saturation import chi, h_diag, h_dot_diag
from .types import AuxState, Estimate, Gains, LawOutput, Neighbours, Reference


@njit
def exchange_none(aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> np.ndarray:
    """Single-vehicle laws exchange nothing."""
    return np.zeros(0)


@njit
def thm4_1(aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains) -> LawOutput:
    """Theorem 4.1: trajectory tracking with full state feedback."""
    g = gains.gravity_m_s2
    e3 = np.array([0.0, 0.0, 1.0])
    p_err = est.pos_ned_m - ref.pos_ned_m
    v_err = est.vel_ned_m_s - ref.vel_ned_m_s
    force = ref.acc_ned_m_s2 - gains.k_p * chi(p_err) - gains.k_d * chi(v_err)  # (4.12)
    margin = extraction_margin(force, g)
    thrust, quat_d = extract(force, gains.mass_kg, g)
    tom = thrust / gains.mass_kg
    r_body = rot_ned_to_body(est.quat_xyzw)
    v_err_dot = g * e3 - tom * (r_body.T @ e3) - ref.acc_ned_m_s2  # (4.11)
    force_dot = ref.jerk_ned_m_s3 - gains.k_p * h_diag(p_err) * v_err - gains.k_d * h_diag(v_err) * v_err_dot
    xi_m = xi_matrix(force, g)
    rate_d = xi_m @ force_dot
    err, r_err, rate_err = attitude_error(est.quat_xyzw, est.rate_frd_rad_s, quat_d, rate_d)
    tom_dot = thrust_rate_over_mass(force, force_dot, g)
    v_err_ddot = (
        -tom_dot * (r_body.T @ e3) - tom * (r_body.T @ cross(est.rate_frd_rad_s, e3)) - ref.jerk_ned_m_s3
    )
    force_ddot = (
        ref.snap_ned_m_s4
        - gains.k_p * h_dot_diag(p_err, v_err) * v_err
        - (gains.k_p * h_diag(p_err) + gains.k_d * h_dot_diag(v_err, v_err_dot)) * v_err_dot
        - gains.k_d * h_diag(v_err) * v_err_ddot
    )  # (4.16)
    rate_d_dot = xi_matrix_dot(force, force_dot, g) @ force_dot + xi_m @ force_ddot  # (4.17)
    beta, beta_dot = beta_and_rate(
        gains.k_beta, gains.k_q, tom, tom_dot, err, rate_err, r_body, est.rate_frd_rad_s, v_err, v_err_dot
    )
    torque = tracking_torque(
        gains.inertia_kg_m2, gains.k_q, gains.k_omega_axis, est.rate_frd_rad_s,
        err, r_err, rate_err, rate_d, rate_d_dot, beta, beta_dot,
    )
    rate = AuxState(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), aux.memo)
    return LawOutput(thrust, torque, force, quat_d, rate_d, rate_err - beta, rate, margin)


@njit
def thm4_2(aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains) -> LawOutput:
    """Theorem 4.2: trajectory tracking without linear-velocity measurement (est.vel is not read)."""
    g = gains.gravity_m_s2
    theta = aux.theta
    theta_dot = aux.theta_dot
    xi = est.pos_ned_m - ref.pos_ned_m - theta  # (4.29)
    u = -gains.k_r * xi - gains.k_v * (xi - aux.psi)  # (4.31)
    psi_rate = gains.k_psi * (xi - aux.psi)  # (4.32)
    force = theta_force(theta, theta_dot, ref.acc_ned_m_s2, gains.k_p, gains.k_d)  # (4.28)
    margin = extraction_margin(force, g)
    thrust, quat_d = extract(force, gains.mass_kg, g)
    tom = thrust / gains.mass_kg
    theta_ddot = force - u - ref.acc_ned_m_s2  # (4.27)
    force_dot = theta_force_rate(theta, theta_dot, theta_ddot, ref.jerk_ned_m_s3, gains.k_p, gains.k_d)
    xi_m = xi_matrix(force, g)
    rate_d = xi_m @ force_dot
    r_body = rot_ned_to_body(est.quat_xyzw)
    err, r_err, rate_err = attitude_error(est.quat_xyzw, est.rate_frd_rad_s, quat_d, rate_d)
    pert = thrust_perturbation(tom, r_body, err)
    xi_err = aux.xi_hat - xi
    z_hat = aux.nu - gains.l_p * xi_err  # (4.39)
    # u_dot = k_v psi_dot - (k_r + k_v) z: the z part is estimated by z_hat + L_v xi~ as in (4.40)
    k_rv = gains.k_r + gains.k_v
    theta_dddot_known = force_dot - gains.k_v * psi_rate - ref.jerk_ned_m_s3
    force_ddot_known = theta_force_accel(
        theta, theta_dot, theta_ddot, theta_dddot_known, ref.snap_ned_m_s4, gains.k_p, gains.k_d
    )
    psi1 = xi_m @ force_ddot_known + xi_matrix_dot(force, force_dot, g) @ force_dot  # (4.35)
    psi2 = (gains.k_d * k_rv) * xi_m * h_diag(theta_dot)  # (4.36)
    rate_d_dot_est = psi1 - psi2 @ (z_hat + gains.l_v * xi_err)
    upsilon = gains.inertia_kg_m2 @ (r_err @ psi2)
    tom_dot = thrust_rate_over_mass(force, force_dot, g)
    beta0, _ = beta_and_rate(
        gains.k_beta, gains.k_q, tom, tom_dot, err, rate_err, r_body, est.rate_frd_rad_s, aux.nu, np.zeros(3)
    )  # (4.41): z_hat + L_p xi~ = nu
    nu_dot = u - pert + upsilon.T @ (rate_err - beta0) - gains.l_v * gains.l_v * xi_err  # (4.39)
    beta, beta_dot = beta_and_rate(
        gains.k_beta, gains.k_q, tom, tom_dot, err, rate_err, r_body, est.rate_frd_rad_s, aux.nu, nu_dot
    )  # (4.45) with errata 4-5
    torque = tracking_torque(
        gains.inertia_kg_m2, gains.k_q, gains.k_omega_axis, est.rate_frd_rad_s,
        err, r_err, rate_err, rate_d, rate_d_dot_est, beta, beta_dot,
    )  # (4.40)
    rate = AuxState(theta_dot, theta_ddot, np.zeros(3), np.zeros(3), psi_rate, z_hat, nu_dot, aux.memo)
    return LawOutput(thrust, torque, force, quat_d, rate_d, rate_err - beta, rate, margin)
