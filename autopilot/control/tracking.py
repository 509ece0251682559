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

from .attitude import attitude_error, beta_and_rate, thrust_perturbation, tracking_torque
from .auxiliary import theta_force, theta_force_accel, theta_force_rate
from .extraction import extract, extraction_margin, thrust_rate_over_mass, xi_matrix, xi_matrix_dot
from .jit import njit
from .law_conditions import Translational
from .quaternion import rot_ned_to_body
from .registry import GainDecl, LawDecl, document_law
from .saturation import chi, h_diag, h_dot_diag
from .types import MSG_ZERO, AuxState, Estimate, Gains, LawOutput, Neighbours, Reference
from .vec import (
    E3,
    ZERO3,
    add,
    axpy,
    col_scale,
    cross,
    mat3,
    mat_scale,
    matmul,
    matTvec,
    matvec,
    mul,
    scale,
    sub,
    v3,
)


@njit
def exchange_none(aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> tuple:
    """Single-vehicle laws exchange nothing (the padded row of :func:`.laws.exchange_row`)."""
    return MSG_ZERO


@njit
def thm4_1(aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains) -> LawOutput:
    """Theorem 4.1: trajectory tracking with full state feedback."""
    g = gains.gravity_m_s2
    inertia = mat3(gains.inertia_kg_m2)
    p_err = sub(est.pos_ned_m, ref.pos_ned_m)
    v_err = sub(est.vel_ned_m_s, ref.vel_ned_m_s)
    force = sub(sub(ref.acc_ned_m_s2, scale(gains.k_p, chi(p_err))), scale(gains.k_d, chi(v_err)))  # (4.12)
    margin = extraction_margin(force, g)
    thrust, quat_d = extract(force, gains.mass_kg, g)
    tom = thrust / gains.mass_kg
    r_body = rot_ned_to_body(est.quat_xyzw)
    b3 = matTvec(r_body, E3)
    v_err_dot = sub(axpy(-tom, b3, scale(g, E3)), ref.acc_ned_m_s2)  # (4.11)
    force_dot = sub(sub(ref.jerk_ned_m_s3, scale(gains.k_p, mul(h_diag(p_err), v_err))),
                    scale(gains.k_d, mul(h_diag(v_err), v_err_dot)))
    xi_m = xi_matrix(force, g)
    rate_d = matvec(xi_m, force_dot)
    err, r_err, rate_err = attitude_error(est.quat_xyzw, est.rate_frd_rad_s, quat_d, rate_d)
    tom_dot = thrust_rate_over_mass(force, force_dot, g)
    v_err_ddot = sub(sub(scale(-tom_dot, b3), scale(tom, matTvec(r_body, cross(est.rate_frd_rad_s, E3)))),
                     ref.jerk_ned_m_s3)
    mid = axpy(gains.k_p, h_diag(p_err), scale(gains.k_d, h_dot_diag(v_err, v_err_dot)))
    force_ddot = sub(sub(sub(ref.snap_ned_m_s4, scale(gains.k_p, mul(h_dot_diag(p_err, v_err), v_err))),
                         mul(mid, v_err_dot)), scale(gains.k_d, mul(h_diag(v_err), v_err_ddot)))  # (4.16)
    rate_d_dot = add(matvec(xi_matrix_dot(force, force_dot, g), force_dot), matvec(xi_m, force_ddot))  # (4.17)
    beta, beta_dot = beta_and_rate(
        gains.k_beta, gains.k_q, tom, tom_dot, err, rate_err, r_body, est.rate_frd_rad_s, v_err, v_err_dot
    )
    torque = tracking_torque(
        inertia, gains.k_q, gains.k_omega_axis, est.rate_frd_rad_s,
        err, r_err, rate_err, rate_d, rate_d_dot, beta, beta_dot,
    )
    rate = AuxState(ZERO3, ZERO3, ZERO3, ZERO3, ZERO3, ZERO3, ZERO3, v3(aux.memo))
    return LawOutput(thrust, torque, force, quat_d, rate_d, sub(rate_err, beta), rate, margin)


@njit
def thm4_2(aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains) -> LawOutput:
    """Theorem 4.2: trajectory tracking without linear-velocity measurement (est.vel is not read)."""
    g = gains.gravity_m_s2
    inertia = mat3(gains.inertia_kg_m2)
    theta = v3(aux.theta)
    theta_dot = v3(aux.theta_dot)
    psi = v3(aux.psi)
    xi = sub(sub(est.pos_ned_m, ref.pos_ned_m), theta)  # (4.29)
    u = sub(scale(-gains.k_r, xi), scale(gains.k_v, sub(xi, psi)))  # (4.31)
    psi_rate = scale(gains.k_psi, sub(xi, psi))  # (4.32)
    force = theta_force(theta, theta_dot, ref.acc_ned_m_s2, gains.k_p, gains.k_d)  # (4.28)
    margin = extraction_margin(force, g)
    thrust, quat_d = extract(force, gains.mass_kg, g)
    tom = thrust / gains.mass_kg
    theta_ddot = sub(sub(force, u), ref.acc_ned_m_s2)  # (4.27)
    force_dot = theta_force_rate(theta, theta_dot, theta_ddot, ref.jerk_ned_m_s3, gains.k_p, gains.k_d)
    xi_m = xi_matrix(force, g)
    rate_d = matvec(xi_m, force_dot)
    r_body = rot_ned_to_body(est.quat_xyzw)
    err, r_err, rate_err = attitude_error(est.quat_xyzw, est.rate_frd_rad_s, quat_d, rate_d)
    pert = thrust_perturbation(tom, r_body, err)
    xi_err = sub(aux.xi_hat, xi)
    z_hat = axpy(-gains.l_p, xi_err, aux.nu)  # (4.39)
    # u_dot = k_v psi_dot - (k_r + k_v) z: the z part is estimated by z_hat + L_v xi~ as in (4.40)
    k_rv = gains.k_r + gains.k_v
    theta_dddot_known = sub(axpy(-gains.k_v, psi_rate, force_dot), ref.jerk_ned_m_s3)
    force_ddot_known = theta_force_accel(
        theta, theta_dot, theta_ddot, theta_dddot_known, ref.snap_ned_m_s4, gains.k_p, gains.k_d
    )
    psi1 = add(matvec(xi_m, force_ddot_known), matvec(xi_matrix_dot(force, force_dot, g), force_dot))  # (4.35)
    psi2 = mat_scale(gains.k_d * k_rv, col_scale(xi_m, h_diag(theta_dot)))  # (4.36)
    rate_d_dot_est = sub(psi1, matvec(psi2, axpy(gains.l_v, xi_err, z_hat)))
    upsilon = matmul(inertia, matmul(r_err, psi2))
    tom_dot = thrust_rate_over_mass(force, force_dot, g)
    nu = v3(aux.nu)
    beta0, _ = beta_and_rate(
        gains.k_beta, gains.k_q, tom, tom_dot, err, rate_err, r_body, est.rate_frd_rad_s, nu, ZERO3
    )  # (4.41): z_hat + L_p xi~ = nu
    nu_dot = sub(add(sub(u, pert), matTvec(upsilon, sub(rate_err, beta0))),
                 scale(gains.l_v * gains.l_v, xi_err))  # (4.39)
    beta, beta_dot = beta_and_rate(
        gains.k_beta, gains.k_q, tom, tom_dot, err, rate_err, r_body, est.rate_frd_rad_s, nu, nu_dot
    )  # (4.45) with errata 4-5
    torque = tracking_torque(
        inertia, gains.k_q, gains.k_omega_axis, est.rate_frd_rad_s,
        err, r_err, rate_err, rate_d, rate_d_dot_est, beta, beta_dot,
    )  # (4.40)
    rate = AuxState(theta_dot, theta_ddot, ZERO3, ZERO3, psi_rate, z_hat, nu_dot, v3(aux.memo))
    return LawOutput(thrust, torque, force, quat_d, rate_d, sub(rate_err, beta), rate, margin)


# ------------------------------------------------------------------------------------ declarations
# the gains (their defaults fly the vehicle's own tracking loop: the CTL_* parameters are these rows)
THM4_1_GAINS = (
    GainDecl("k_p", 1.2, 0.01, 20, "1/s^2", "k_p of (4.12)/(4.28)"),
    GainDecl("k_d", 1.8, 0.01, 20, "1/s", "k_d of (4.12)/(4.28)"),
    GainDecl("k_q", 6.0, 0.01, 500, "N m", "k_q of (4.19)"),
    GainDecl("k_omega", 1.5, 0.01, 500, "N m s", "k_Omega of (4.19)"),
    GainDecl("k_beta", 6.0, 0.01, 500, "1/s", "k_beta of (4.21)/(4.41)"),
)
THM4_2_GAINS = THM4_1_GAINS + (
    GainDecl("k_r", 0.3, 0.01, 20, "1/s^2", "k_r of (4.31) (Theorem 4.2)"),
    GainDecl("k_v", 0.5, 0.01, 20, "1/s^2", "k_v of (4.31) (Theorem 4.2)"),
    GainDecl("k_psi", 1.0, 0.01, 20, "1/s", "k_psi of (4.32) (Theorem 4.2)"),
    GainDecl("l_p", 4.0, 0.01, 50, "1/s", "observer L_p of (4.39) (Theorem 4.2)"),
    GainDecl("l_v", 2.0, 0.01, 50, "1/s", "observer L_v of (4.39) (Theorem 4.2)"),
)
THM4_1 = document_law(LawDecl(
    "thm4.1", "(4.12), (4.19)-(4.21), (4.26)", evaluate=thm4_1, exchange=exchange_none, formation=False,
    gains=THM4_1_GAINS, conditions=(Translational(),)))
THM4_2 = document_law(LawDecl(
    "thm4.2", "(4.27)-(4.41), (4.45)", evaluate=thm4_2, exchange=exchange_none, formation=False,
    uses_velocity=False, aux_states=("theta", "theta_dot", "psi", "xi_hat", "nu"),
    gains=THM4_2_GAINS, conditions=(Translational(observer="(4.42)"),)))
