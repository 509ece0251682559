"""Formation flight with a reference velocity: Theorems 5.1, 5.2, 5.3 and the classical law (5.23).

Each law is ``law(aux, est, ref, nb, gains) -> LawOutput`` and has an ``exchange_*`` function that
returns the variables the law needs its neighbours to receive (one row of ``Neighbours.msg``):

=========== ================================= ===================================================
law         equations                          exchanged (msg columns)
=========== ================================= ===================================================
thm5_1      (5.4)-(5.16); Thm 6.1 when v_d=0   xi (5.6), z (5.6)                       6
thm5_2      (5.27)-(5.37), condition (5.38)    xi, Upsilon^T Omega, z_hat + L_v xi~      9
thm5_3      (5.42)-(5.51)                      xi (5.45)                                 3
classical   (5.23)-(5.24)                      p, v, dv/dt                               9
=========== ================================= ===================================================

Theorem 6.1's law (6.2)-(6.12) is Theorem 5.1's with v_d = 0 and delayed neighbour data, so it is
the same kernel. ``second_aux_law`` is the shared core of every law with the second auxiliary
system alpha ((5.44), (6.24), (6.40)): Theorems 5.3, 6.2, 6.3 and 6.4.
"""

from __future__ import annotations

import numpy as np

from .attitude import attitude_error, beta_and_rate, thrust_perturbation, tracking_torque
from .auxiliary import theta_force, theta_force_accel, theta_force_rate
from .extraction import (
    extract,
    extraction_margin,
    thrust_rate_over_mass,
    xi_matrix,
    xi_matrix_dot,
)
from .jit import njit
from .quaternion import cross, rot_ned_to_body
from .saturation import chi, h_diag, h_dot_diag
from .types import AuxState, Estimate, Gains, LawOutput, Neighbours, Reference


@njit
def coupling(xi: np.ndarray, nb: Neighbours, col: int) -> np.ndarray:
    """sum_j k_ij (xi_i - x_j - delta_ij) over received rows, x_j = msg[:, col:col+3]."""
    acc = np.zeros(3)
    for k in range(nb.weight.shape[0]):
        acc += nb.weight[k] * (xi - nb.msg[k, col : col + 3] - nb.offset_ned_m[k])
    return acc


@njit
def rel_coupling(x: np.ndarray, nb: Neighbours, col: int) -> np.ndarray:
    """sum_j k_ij (x_i - x_j) for a rate-like variable in msg[:, col:col+3] (no offset)."""
    acc = np.zeros(3)
    for k in range(nb.weight.shape[0]):
        acc += nb.weight[k] * (x - nb.msg[k, col : col + 3])
    return acc


# --------------------------------------------------------------------------------------------- 5.1
@njit
def exchange_thm5_1(aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> np.ndarray:
    """(xi_i, z_i) of (5.6): xi = p - theta, z = v - v_d - theta_dot."""
    out = np.empty(6)
    out[:3] = est.pos_ned_m - aux.theta
    out[3:] = est.vel_ned_m_s - ref.vel_ned_m_s - aux.theta_dot
    return out


@njit
def thm5_1(aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains) -> LawOutput:
    """Theorem 5.1 (full state), equations (5.4)-(5.16); also Theorem 6.1 (6.2)-(6.12) with v_d = 0."""
    g = gains.gravity_m_s2
    theta = aux.theta
    theta_dot = aux.theta_dot
    xi = est.pos_ned_m - theta
    z = est.vel_ned_m_s - ref.vel_ned_m_s - theta_dot
    u = -gains.k_v * z - coupling(xi, nb, 0)  # (5.7) / (6.4)
    force = theta_force(theta, theta_dot, ref.acc_ned_m_s2, gains.k_p, gains.k_d)
    margin = extraction_margin(force, g)
    thrust, quat_d = extract(force, gains.mass_kg, g)
    tom = thrust / gains.mass_kg
    theta_ddot = force - u - ref.acc_ned_m_s2
    force_dot = theta_force_rate(theta, theta_dot, theta_ddot, ref.jerk_ned_m_s3, gains.k_p, gains.k_d)
    xi_m = xi_matrix(force, g)
    rate_d = xi_m @ force_dot
    r_body = rot_ned_to_body(est.quat_xyzw)
    err, r_err, rate_err = attitude_error(est.quat_xyzw, est.rate_frd_rad_s, quat_d, rate_d)
    pert = thrust_perturbation(tom, r_body, err)
    z_dot = u - pert  # (5.17)
    u_dot = -gains.k_v * z_dot - rel_coupling(z, nb, 3)  # (5.16) / (6.10)
    theta_dddot = force_dot - u_dot - ref.jerk_ned_m_s3
    force_ddot = theta_force_accel(
        theta, theta_dot, theta_ddot, theta_dddot, ref.snap_ned_m_s4, gains.k_p, gains.k_d
    )
    rate_d_dot = xi_matrix_dot(force, force_dot, g) @ force_dot + xi_m @ force_ddot  # (5.10)
    tom_dot = thrust_rate_over_mass(force, force_dot, g)
    beta, beta_dot = beta_and_rate(
        gains.k_beta, gains.k_q, tom, tom_dot, err, rate_err, r_body, est.rate_frd_rad_s, z, z_dot
    )  # (5.14), (5.22)
    torque = tracking_torque(
        gains.inertia_kg_m2, gains.k_q, gains.k_omega_axis, est.rate_frd_rad_s,
        err, r_err, rate_err, rate_d, rate_d_dot, beta, beta_dot,
    )
    rate = AuxState(theta_dot, theta_ddot, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), aux.memo)
    return LawOutput(thrust, torque, force, quat_d, rate_d, rate_err - beta, rate, margin)


# --------------------------------------------------------------------------------------------- 5.2
@njit
def exchange_thm5_2(aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> np.ndarray:
    """(xi_i, Upsilon_i^T Omega_i of the last step, z_hat_i + L_v xi~_i) for (5.35) and (5.37)."""
    out = np.empty(9)
    xi = est.pos_ned_m - aux.theta
    xi_err = aux.xi_hat - xi
    out[:3] = xi
    out[3:6] = aux.memo
    out[6:] = aux.nu - gains.l_p * xi_err + gains.l_v * xi_err
    return out


@njit
def thm5_2(aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains) -> LawOutput:
    """Theorem 5.2 (no linear velocity), equations (5.27)-(5.37).

    The observer estimates xi_dot = z + v_d (it integrates dv_d/dt), so ``z_hat`` below is its
    estimate of xi_dot, as in (5.35)-(5.36). ``est.vel_ned_m_s`` is never read.
    """
    g = gains.gravity_m_s2
    theta = aux.theta
    theta_dot = aux.theta_dot
    v_d = ref.vel_ned_m_s
    xi = est.pos_ned_m - theta
    u = -gains.k_v * (xi - aux.psi) - coupling(xi, nb, 0)  # (5.27)
    psi_rate = v_d + gains.k_psi * (xi - aux.psi)  # (5.28)
    force = theta_force(theta, theta_dot, ref.acc_ned_m_s2, gains.k_p, gains.k_d)
    margin = extraction_margin(force, g)
    thrust, quat_d = extract(force, gains.mass_kg, g)
    tom = thrust / gains.mass_kg
    theta_ddot = force - u - ref.acc_ned_m_s2
    force_dot = theta_force_rate(theta, theta_dot, theta_ddot, ref.jerk_ned_m_s3, gains.k_p, gains.k_d)
    xi_m = xi_matrix(force, g)
    rate_d = xi_m @ force_dot
    r_body = rot_ned_to_body(est.quat_xyzw)
    err, r_err, rate_err = attitude_error(est.quat_xyzw, est.rate_frd_rad_s, quat_d, rate_d)
    pert = thrust_perturbation(tom, r_body, err)
    xi_err = aux.xi_hat - xi
    z_hat = aux.nu - gains.l_p * xi_err  # estimate of xi_dot
    zeta = z_hat + gains.l_v * xi_err
    # u_dot = u_dot_known - w,  w = k_v z + sum k_ij (z_i - z_j)   (5.29)
    u_dot_known = -gains.k_v * (v_d - psi_rate)
    w_hat = gains.k_v * (zeta - v_d) + rel_coupling(zeta, nb, 6)
    theta_dddot_known = force_dot - u_dot_known - ref.jerk_ned_m_s3
    force_ddot_known = theta_force_accel(
        theta, theta_dot, theta_ddot, theta_dddot_known, ref.snap_ned_m_s4, gains.k_p, gains.k_d
    )
    psi1 = xi_matrix_dot(force, force_dot, g) @ force_dot + xi_m @ force_ddot_known  # (5.31)
    psi2 = gains.k_d * xi_m * h_diag(theta_dot)  # (5.32): Xi(F) h(theta_dot), column scaling
    rate_d_dot_est = psi1 - psi2 @ w_hat
    upsilon = gains.inertia_kg_m2 @ (r_err @ psi2)
    tom_dot = thrust_rate_over_mass(force, force_dot, g)
    y = aux.nu - v_d  # (5.36): z_hat + L_p xi~ - v_d = nu - v_d
    beta0, _ = beta_and_rate(
        gains.k_beta, gains.k_q, tom, tom_dot, err, rate_err, r_body, est.rate_frd_rad_s, y, np.zeros(3)
    )
    omega_err = rate_err - beta0
    ups_omega = upsilon.T @ omega_err
    # (5.37); neighbours' Upsilon_j^T Omega_j from msg columns 3:6
    nu_dot = (
        u + ref.acc_ned_m_s2 - pert + gains.k_v * ups_omega - gains.l_v * gains.l_v * xi_err
        + rel_coupling(ups_omega, nb, 3)
    )
    beta, beta_dot = beta_and_rate(
        gains.k_beta, gains.k_q, tom, tom_dot, err, rate_err, r_body, est.rate_frd_rad_s,
        y, nu_dot - ref.acc_ned_m_s2,
    )
    torque = tracking_torque(
        gains.inertia_kg_m2, gains.k_q, gains.k_omega_axis, est.rate_frd_rad_s,
        err, r_err, rate_err, rate_d, rate_d_dot_est, beta, beta_dot,
    )  # (5.35)
    rate = AuxState(theta_dot, theta_ddot, np.zeros(3), np.zeros(3), psi_rate, z_hat, nu_dot, ups_omega)
    return LawOutput(thrust, torque, force, quat_d, rate_d, rate_err - beta, rate, margin)


# ------------------------------------------------------------------ second auxiliary system core
@njit
def second_aux_law(
    aux: AuxState,
    est: Estimate,
    ref: Reference,
    gains: Gains,
    u: np.ndarray,
    phi: np.ndarray,
    u_dot_free: np.ndarray,
    u_dot_alpha_gain: float,
    psi_rate: np.ndarray,
) -> LawOutput:
    """Common core of the laws with alpha_ddot = u - phi - (2T/m) R^T S(qbar) q~ ((5.44)/(6.24)/(6.40)).

    The law gives its inputs u and phi, and u_dot as ``u_dot_free - u_dot_alpha_gain * alpha_ddot``
    ((5.49)/(6.27): free = -L_p alpha_dot, gain = L_d; (6.46): free = -sum k_ij (alpha_dot_i -
    alpha_dot_j(t - tau_ij)), gain = k_v). beta is the plain (5.51)/(6.28) with erratum 3.
    """
    g = gains.gravity_m_s2
    theta = aux.theta
    theta_dot = aux.theta_dot
    force = theta_force(theta, theta_dot, ref.acc_ned_m_s2, gains.k_p, gains.k_d)
    margin = extraction_margin(force, g)
    thrust, quat_d = extract(force, gains.mass_kg, g)
    tom = thrust / gains.mass_kg
    theta_ddot = force - u - ref.acc_ned_m_s2
    force_dot = theta_force_rate(theta, theta_dot, theta_ddot, ref.jerk_ned_m_s3, gains.k_p, gains.k_d)
    xi_m = xi_matrix(force, g)
    rate_d = xi_m @ force_dot
    r_body = rot_ned_to_body(est.quat_xyzw)
    err, r_err, rate_err = attitude_error(est.quat_xyzw, est.rate_frd_rad_s, quat_d, rate_d)
    pert = thrust_perturbation(tom, r_body, err)
    alpha_ddot = u - phi - pert
    u_dot = u_dot_free - u_dot_alpha_gain * alpha_ddot
    theta_dddot = force_dot - u_dot - ref.jerk_ned_m_s3
    force_ddot = theta_force_accel(
        theta, theta_dot, theta_ddot, theta_dddot, ref.snap_ned_m_s4, gains.k_p, gains.k_d
    )
    rate_d_dot = xi_matrix_dot(force, force_dot, g) @ force_dot + xi_m @ force_ddot
    beta, beta_dot = beta_and_rate(
        gains.k_beta, gains.k_q, tom, 0.0, err, rate_err, r_body, est.rate_frd_rad_s, np.zeros(3), np.zeros(3)
    )
    torque = tracking_torque(
        gains.inertia_kg_m2, gains.k_q, gains.k_omega_axis, est.rate_frd_rad_s,
        err, r_err, rate_err, rate_d, rate_d_dot, beta, beta_dot,
    )
    rate = AuxState(theta_dot, theta_ddot, aux.alpha_dot, alpha_ddot, psi_rate, np.zeros(3), np.zeros(3), aux.memo)
    return LawOutput(thrust, torque, force, quat_d, rate_d, rate_err - beta, rate, margin)


# --------------------------------------------------------------------------------------------- 5.3
@njit
def exchange_thm5_3(aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> np.ndarray:
    """xi_i of (5.45): p - theta - alpha."""
    return est.pos_ned_m - aux.theta - aux.alpha


@njit
def thm5_3(aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains) -> LawOutput:
    """Theorem 5.3 (no linear velocity, only xi exchanged), equations (5.42)-(5.51)."""
    xi = est.pos_ned_m - aux.theta - aux.alpha
    phi = -gains.k_v * (xi - aux.psi) - coupling(xi, nb, 0)  # (5.47)
    psi_rate = ref.vel_ned_m_s + gains.k_psi * (xi - aux.psi)  # (5.48)
    u = -gains.l_p * aux.alpha - gains.l_d * aux.alpha_dot  # (5.46)
    return second_aux_law(aux, est, ref, gains, u, phi, -gains.l_p * aux.alpha_dot, gains.l_d, psi_rate)


# --------------------------------------------------------------------------------------- classical
@njit
def exchange_classical(aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> np.ndarray:
    """(p_i, v_i, dv_i/dt): the classical law needs neighbours' accelerations (Section 5.3)."""
    out = np.empty(9)
    out[:3] = est.pos_ned_m
    out[3:6] = est.vel_ned_m_s
    out[6:] = aux.memo  # acceleration produced by the last command
    return out


@njit
def classical(aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains) -> LawOutput:
    """The classical saturated formation law (5.23)-(5.24), the document's baseline.

    ``F = a_d - k_v chi(v - v_d) - sum_j k_ij chi(p_i - p_j - delta_ij)``; its bound (5.25) grows
    with the number of neighbours.
    """
    g = gains.gravity_m_s2
    e3 = np.array([0.0, 0.0, 1.0])
    v_err = est.vel_ned_m_s - ref.vel_ned_m_s
    n = nb.weight.shape[0]
    force = ref.acc_ned_m_s2 - gains.k_v * chi(v_err)
    for k in range(n):
        force -= nb.weight[k] * chi(est.pos_ned_m - nb.msg[k, :3] - nb.offset_ned_m[k])
    margin = extraction_margin(force, g)
    thrust, quat_d = extract(force, gains.mass_kg, g)
    tom = thrust / gains.mass_kg
    r_body = rot_ned_to_body(est.quat_xyzw)
    acc = g * e3 - tom * (r_body.T @ e3)  # (2.12) with the extracted thrust
    v_err_dot = acc - ref.acc_ned_m_s2
    force_dot = ref.jerk_ned_m_s3 - gains.k_v * h_diag(v_err) * v_err_dot
    for k in range(n):
        p_ij = est.pos_ned_m - nb.msg[k, :3] - nb.offset_ned_m[k]
        force_dot -= nb.weight[k] * h_diag(p_ij) * (est.vel_ned_m_s - nb.msg[k, 3:6])
    xi_m = xi_matrix(force, g)
    rate_d = xi_m @ force_dot
    err, r_err, rate_err = attitude_error(est.quat_xyzw, est.rate_frd_rad_s, quat_d, rate_d)
    tom_dot = thrust_rate_over_mass(force, force_dot, g)
    acc_dot = -tom_dot * (r_body.T @ e3) - tom * (r_body.T @ cross(est.rate_frd_rad_s, e3))
    v_err_ddot = acc_dot - ref.jerk_ned_m_s3
    force_ddot = ref.snap_ned_m_s4 - gains.k_v * (
        h_dot_diag(v_err, v_err_dot) * v_err_dot + h_diag(v_err) * v_err_ddot
    )
    for k in range(n):
        p_ij = est.pos_ned_m - nb.msg[k, :3] - nb.offset_ned_m[k]
        v_ij = est.vel_ned_m_s - nb.msg[k, 3:6]
        force_ddot -= nb.weight[k] * (h_dot_diag(p_ij, v_ij) * v_ij + h_diag(p_ij) * (acc - nb.msg[k, 6:9]))
    rate_d_dot = xi_matrix_dot(force, force_dot, g) @ force_dot + xi_m @ force_ddot
    beta, beta_dot = beta_and_rate(
        gains.k_beta, gains.k_q, tom, tom_dot, err, rate_err, r_body, est.rate_frd_rad_s, v_err, v_err_dot
    )  # (5.24)
    torque = tracking_torque(
        gains.inertia_kg_m2, gains.k_q, gains.k_omega_axis, est.rate_frd_rad_s,
        err, r_err, rate_err, rate_d, rate_d_dot, beta, beta_dot,
    )
    rate = AuxState(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), acc)
    return LawOutput(thrust, torque, force, quat_d, rate_d, rate_err - beta, rate, margin)

