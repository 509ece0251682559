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
from .law_conditions import Translational
from .quaternion import rot_ned_to_body
from .registry import LawDecl, Var, document_gains, document_law
from .saturation import chi, h_diag, h_dot_diag
from .types import AuxState, Estimate, Gains, LawOutput, Neighbours, Reference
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
    row3,
    scale,
    sub,
    v3,
)


@njit
def coupling(xi, nb: Neighbours, col: int) -> tuple[float, float, float]:
    """sum_j k_ij (xi_i - x_j - delta_ij) over received rows, x_j = msg[:, col:col+3]."""
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    for k in range(nb.weight.shape[0]):
        w = nb.weight[k]
        a0 += w * (xi[0] - nb.msg[k, col] - nb.offset_ned_m[k, 0])
        a1 += w * (xi[1] - nb.msg[k, col + 1] - nb.offset_ned_m[k, 1])
        a2 += w * (xi[2] - nb.msg[k, col + 2] - nb.offset_ned_m[k, 2])
    return (a0, a1, a2)


@njit
def rel_coupling(x, nb: Neighbours, col: int) -> tuple[float, float, float]:
    """sum_j k_ij (x_i - x_j) for a rate-like variable in msg[:, col:col+3] (no offset)."""
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    for k in range(nb.weight.shape[0]):
        w = nb.weight[k]
        a0 += w * (x[0] - nb.msg[k, col])
        a1 += w * (x[1] - nb.msg[k, col + 1])
        a2 += w * (x[2] - nb.msg[k, col + 2])
    return (a0, a1, a2)


@njit
def msg6(a, b) -> tuple:
    """Two exchanged 3-vectors as a padded message row (see types.MSG_DIM_MAX)."""
    return (a[0], a[1], a[2], b[0], b[1], b[2], 0.0, 0.0, 0.0)


@njit
def msg3(a) -> tuple:
    return (float(a[0]), float(a[1]), float(a[2]), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@njit
def msg9(a, b, c) -> tuple:
    return (a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2])


# --------------------------------------------------------------------------------------------- 5.1
@njit
def exchange_thm5_1(aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> tuple:
    """(xi_i, z_i) of (5.6): xi = p - theta, z = v - v_d - theta_dot."""
    return msg6(sub(est.pos_ned_m, aux.theta), sub(sub(est.vel_ned_m_s, ref.vel_ned_m_s), aux.theta_dot))


@njit
def thm5_1(aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains) -> LawOutput:
    """Theorem 5.1 (full state), equations (5.4)-(5.16); also Theorem 6.1 (6.2)-(6.12) with v_d = 0."""
    g = gains.gravity_m_s2
    inertia = mat3(gains.inertia_kg_m2)
    theta = v3(aux.theta)
    theta_dot = v3(aux.theta_dot)
    xi = sub(est.pos_ned_m, theta)
    z = sub(sub(est.vel_ned_m_s, ref.vel_ned_m_s), theta_dot)
    u = sub(scale(-gains.k_v, z), coupling(xi, nb, 0))  # (5.7) / (6.4)
    force = theta_force(theta, theta_dot, ref.acc_ned_m_s2, gains.k_p, gains.k_d)
    margin = extraction_margin(force, g)
    thrust, quat_d = extract(force, gains.mass_kg, g)
    tom = thrust / gains.mass_kg
    theta_ddot = sub(sub(force, u), ref.acc_ned_m_s2)
    force_dot = theta_force_rate(theta, theta_dot, theta_ddot, ref.jerk_ned_m_s3, gains.k_p, gains.k_d)
    xi_m = xi_matrix(force, g)
    rate_d = matvec(xi_m, force_dot)
    r_body = rot_ned_to_body(est.quat_xyzw)
    err, r_err, rate_err = attitude_error(est.quat_xyzw, est.rate_frd_rad_s, quat_d, rate_d)
    pert = thrust_perturbation(tom, r_body, err)
    z_dot = sub(u, pert)  # (5.17)
    u_dot = sub(scale(-gains.k_v, z_dot), rel_coupling(z, nb, 3))  # (5.16) / (6.10)
    theta_dddot = sub(sub(force_dot, u_dot), ref.jerk_ned_m_s3)
    force_ddot = theta_force_accel(
        theta, theta_dot, theta_ddot, theta_dddot, ref.snap_ned_m_s4, gains.k_p, gains.k_d
    )
    rate_d_dot = add(matvec(xi_matrix_dot(force, force_dot, g), force_dot), matvec(xi_m, force_ddot))  # (5.10)
    tom_dot = thrust_rate_over_mass(force, force_dot, g)
    beta, beta_dot = beta_and_rate(
        gains.k_beta, gains.k_q, tom, tom_dot, err, rate_err, r_body, est.rate_frd_rad_s, z, z_dot
    )  # (5.14), (5.22)
    torque = tracking_torque(
        inertia, gains.k_q, gains.k_omega_axis, est.rate_frd_rad_s,
        err, r_err, rate_err, rate_d, rate_d_dot, beta, beta_dot,
    )
    rate = AuxState(theta_dot, theta_ddot, ZERO3, ZERO3, ZERO3, ZERO3, ZERO3, v3(aux.memo))
    return LawOutput(thrust, torque, force, quat_d, rate_d, sub(rate_err, beta), rate, margin)


# --------------------------------------------------------------------------------------------- 5.2
@njit
def exchange_thm5_2(aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> tuple:
    """(xi_i, Upsilon_i^T Omega_i of the last step, z_hat_i + L_v xi~_i) for (5.35) and (5.37)."""
    xi = sub(est.pos_ned_m, aux.theta)
    xi_err = sub(aux.xi_hat, xi)
    return msg9(xi, aux.memo, axpy(gains.l_v, xi_err, axpy(-gains.l_p, xi_err, aux.nu)))


@njit
def thm5_2(aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains) -> LawOutput:
    """Theorem 5.2 (no linear velocity), equations (5.27)-(5.37).

    The observer estimates xi_dot = z + v_d (it integrates dv_d/dt), so ``z_hat`` below is its
    estimate of xi_dot, as in (5.35)-(5.36). ``est.vel_ned_m_s`` is never read.
    """
    g = gains.gravity_m_s2
    inertia = mat3(gains.inertia_kg_m2)
    theta = v3(aux.theta)
    theta_dot = v3(aux.theta_dot)
    psi = v3(aux.psi)
    v_d = v3(ref.vel_ned_m_s)
    xi = sub(est.pos_ned_m, theta)
    u = sub(scale(-gains.k_v, sub(xi, psi)), coupling(xi, nb, 0))  # (5.27)
    psi_rate = axpy(gains.k_psi, sub(xi, psi), v_d)  # (5.28)
    force = theta_force(theta, theta_dot, ref.acc_ned_m_s2, gains.k_p, gains.k_d)
    margin = extraction_margin(force, g)
    thrust, quat_d = extract(force, gains.mass_kg, g)
    tom = thrust / gains.mass_kg
    theta_ddot = sub(sub(force, u), ref.acc_ned_m_s2)
    force_dot = theta_force_rate(theta, theta_dot, theta_ddot, ref.jerk_ned_m_s3, gains.k_p, gains.k_d)
    xi_m = xi_matrix(force, g)
    rate_d = matvec(xi_m, force_dot)
    r_body = rot_ned_to_body(est.quat_xyzw)
    err, r_err, rate_err = attitude_error(est.quat_xyzw, est.rate_frd_rad_s, quat_d, rate_d)
    pert = thrust_perturbation(tom, r_body, err)
    xi_err = sub(aux.xi_hat, xi)
    z_hat = axpy(-gains.l_p, xi_err, aux.nu)  # estimate of xi_dot
    zeta = axpy(gains.l_v, xi_err, z_hat)
    # u_dot = u_dot_known - w,  w = k_v z + sum k_ij (z_i - z_j)   (5.29)
    u_dot_known = scale(-gains.k_v, sub(v_d, psi_rate))
    w_hat = add(scale(gains.k_v, sub(zeta, v_d)), rel_coupling(zeta, nb, 6))
    theta_dddot_known = sub(sub(force_dot, u_dot_known), ref.jerk_ned_m_s3)
    force_ddot_known = theta_force_accel(
        theta, theta_dot, theta_ddot, theta_dddot_known, ref.snap_ned_m_s4, gains.k_p, gains.k_d
    )
    psi1 = add(matvec(xi_matrix_dot(force, force_dot, g), force_dot), matvec(xi_m, force_ddot_known))  # (5.31)
    psi2 = mat_scale(gains.k_d, col_scale(xi_m, h_diag(theta_dot)))  # (5.32): Xi(F) h(theta_dot)
    rate_d_dot_est = sub(psi1, matvec(psi2, w_hat))
    upsilon = matmul(inertia, matmul(r_err, psi2))
    tom_dot = thrust_rate_over_mass(force, force_dot, g)
    y = sub(aux.nu, v_d)  # (5.36): z_hat + L_p xi~ - v_d = nu - v_d
    beta0, _ = beta_and_rate(
        gains.k_beta, gains.k_q, tom, tom_dot, err, rate_err, r_body, est.rate_frd_rad_s, y, ZERO3
    )
    omega_err = sub(rate_err, beta0)
    ups_omega = matTvec(upsilon, omega_err)
    # (5.37); neighbours' Upsilon_j^T Omega_j from msg columns 3:6
    nu_dot = add(sub(add(sub(add(u, ref.acc_ned_m_s2), pert), scale(gains.k_v, ups_omega)),
                     scale(gains.l_v * gains.l_v, xi_err)), rel_coupling(ups_omega, nb, 3))
    beta, beta_dot = beta_and_rate(
        gains.k_beta, gains.k_q, tom, tom_dot, err, rate_err, r_body, est.rate_frd_rad_s,
        y, sub(nu_dot, ref.acc_ned_m_s2),
    )
    torque = tracking_torque(
        inertia, gains.k_q, gains.k_omega_axis, est.rate_frd_rad_s,
        err, r_err, rate_err, rate_d, rate_d_dot_est, beta, beta_dot,
    )  # (5.35)
    rate = AuxState(theta_dot, theta_ddot, ZERO3, ZERO3, psi_rate, z_hat, nu_dot, ups_omega)
    return LawOutput(thrust, torque, force, quat_d, rate_d, sub(rate_err, beta), rate, margin)


# ------------------------------------------------------------------ second auxiliary system core
@njit
def second_aux_law(
    aux: AuxState,
    est: Estimate,
    ref: Reference,
    gains: Gains,
    u,
    phi,
    u_dot_free,
    u_dot_alpha_gain: float,
    psi_rate,
) -> LawOutput:
    """Common core of the laws with alpha_ddot = u - phi - (2T/m) R^T S(qbar) q~ ((5.44)/(6.24)/(6.40)).

    The law gives its inputs u and phi, and u_dot as ``u_dot_free - u_dot_alpha_gain * alpha_ddot``
    ((5.49)/(6.27): free = -L_p alpha_dot, gain = L_d; (6.46): free = -sum k_ij (alpha_dot_i -
    alpha_dot_j(t - tau_ij)), gain = k_v). beta is the plain (5.51)/(6.28) with erratum 3.
    """
    g = gains.gravity_m_s2
    inertia = mat3(gains.inertia_kg_m2)
    theta = v3(aux.theta)
    theta_dot = v3(aux.theta_dot)
    force = theta_force(theta, theta_dot, ref.acc_ned_m_s2, gains.k_p, gains.k_d)
    margin = extraction_margin(force, g)
    thrust, quat_d = extract(force, gains.mass_kg, g)
    tom = thrust / gains.mass_kg
    theta_ddot = sub(sub(force, u), ref.acc_ned_m_s2)
    force_dot = theta_force_rate(theta, theta_dot, theta_ddot, ref.jerk_ned_m_s3, gains.k_p, gains.k_d)
    xi_m = xi_matrix(force, g)
    rate_d = matvec(xi_m, force_dot)
    r_body = rot_ned_to_body(est.quat_xyzw)
    err, r_err, rate_err = attitude_error(est.quat_xyzw, est.rate_frd_rad_s, quat_d, rate_d)
    pert = thrust_perturbation(tom, r_body, err)
    alpha_ddot = sub(sub(u, phi), pert)
    u_dot = axpy(-u_dot_alpha_gain, alpha_ddot, u_dot_free)
    theta_dddot = sub(sub(force_dot, u_dot), ref.jerk_ned_m_s3)
    force_ddot = theta_force_accel(
        theta, theta_dot, theta_ddot, theta_dddot, ref.snap_ned_m_s4, gains.k_p, gains.k_d
    )
    rate_d_dot = add(matvec(xi_matrix_dot(force, force_dot, g), force_dot), matvec(xi_m, force_ddot))
    beta, beta_dot = beta_and_rate(
        gains.k_beta, gains.k_q, tom, 0.0, err, rate_err, r_body, est.rate_frd_rad_s, ZERO3, ZERO3
    )
    torque = tracking_torque(
        inertia, gains.k_q, gains.k_omega_axis, est.rate_frd_rad_s,
        err, r_err, rate_err, rate_d, rate_d_dot, beta, beta_dot,
    )
    rate = AuxState(theta_dot, theta_ddot, v3(aux.alpha_dot), alpha_ddot, v3(psi_rate), ZERO3, ZERO3, v3(aux.memo))
    return LawOutput(thrust, torque, force, quat_d, rate_d, sub(rate_err, beta), rate, margin)


# --------------------------------------------------------------------------------------------- 5.3
@njit
def exchange_thm5_3(aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> tuple:
    """xi_i of (5.45): p - theta - alpha."""
    return msg3(sub(sub(est.pos_ned_m, aux.theta), aux.alpha))


@njit
def thm5_3(aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains) -> LawOutput:
    """Theorem 5.3 (no linear velocity, only xi exchanged), equations (5.42)-(5.51)."""
    xi = sub(sub(est.pos_ned_m, aux.theta), aux.alpha)
    phi = sub(scale(-gains.k_v, sub(xi, aux.psi)), coupling(xi, nb, 0))  # (5.47)
    psi_rate = axpy(gains.k_psi, sub(xi, aux.psi), ref.vel_ned_m_s)  # (5.48)
    u = sub(scale(-gains.l_p, aux.alpha), scale(gains.l_d, aux.alpha_dot))  # (5.46)
    return second_aux_law(aux, est, ref, gains, u, phi, scale(-gains.l_p, aux.alpha_dot), gains.l_d, psi_rate)


# --------------------------------------------------------------------------------------- classical
@njit
def exchange_classical(aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> tuple:
    """(p_i, v_i, dv_i/dt): the classical law needs neighbours' accelerations (Section 5.3)."""
    return msg9(est.pos_ned_m, est.vel_ned_m_s, aux.memo)  # memo: the acceleration of the last command


@njit
def classical(aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains) -> LawOutput:
    """The classical saturated formation law (5.23)-(5.24), the document's baseline.

    ``F = a_d - k_v chi(v - v_d) - sum_j k_ij chi(p_i - p_j - delta_ij)``; its bound (5.25) grows
    with the number of neighbours.
    """
    g = gains.gravity_m_s2
    inertia = mat3(gains.inertia_kg_m2)
    pos = v3(est.pos_ned_m)
    vel = v3(est.vel_ned_m_s)
    v_err = sub(vel, ref.vel_ned_m_s)
    n = nb.weight.shape[0]
    force = sub(ref.acc_ned_m_s2, scale(gains.k_v, chi(v_err)))
    for k in range(n):
        p_ij = sub(sub(pos, row3(nb.msg, k, 0)), row3(nb.offset_ned_m, k, 0))
        force = axpy(-nb.weight[k], chi(p_ij), force)
    margin = extraction_margin(force, g)
    thrust, quat_d = extract(force, gains.mass_kg, g)
    tom = thrust / gains.mass_kg
    r_body = rot_ned_to_body(est.quat_xyzw)
    b3 = matTvec(r_body, E3)
    acc = axpy(-tom, b3, scale(g, E3))  # (2.12) with the extracted thrust
    v_err_dot = sub(acc, ref.acc_ned_m_s2)
    force_dot = sub(ref.jerk_ned_m_s3, scale(gains.k_v, mul(h_diag(v_err), v_err_dot)))
    for k in range(n):
        p_ij = sub(sub(pos, row3(nb.msg, k, 0)), row3(nb.offset_ned_m, k, 0))
        force_dot = axpy(-nb.weight[k], mul(h_diag(p_ij), sub(vel, row3(nb.msg, k, 3))), force_dot)
    xi_m = xi_matrix(force, g)
    rate_d = matvec(xi_m, force_dot)
    err, r_err, rate_err = attitude_error(est.quat_xyzw, est.rate_frd_rad_s, quat_d, rate_d)
    tom_dot = thrust_rate_over_mass(force, force_dot, g)
    acc_dot = sub(scale(-tom_dot, b3), scale(tom, matTvec(r_body, cross(est.rate_frd_rad_s, E3))))
    v_err_ddot = sub(acc_dot, ref.jerk_ned_m_s3)
    force_ddot = sub(ref.snap_ned_m_s4, scale(gains.k_v, add(mul(h_dot_diag(v_err, v_err_dot), v_err_dot),
                                                             mul(h_diag(v_err), v_err_ddot))))
    for k in range(n):
        p_ij = sub(sub(pos, row3(nb.msg, k, 0)), row3(nb.offset_ned_m, k, 0))
        v_ij = sub(vel, row3(nb.msg, k, 3))
        term = add(mul(h_dot_diag(p_ij, v_ij), v_ij), mul(h_diag(p_ij), sub(acc, row3(nb.msg, k, 6))))
        force_ddot = axpy(-nb.weight[k], term, force_ddot)
    rate_d_dot = add(matvec(xi_matrix_dot(force, force_dot, g), force_dot), matvec(xi_m, force_ddot))
    beta, beta_dot = beta_and_rate(
        gains.k_beta, gains.k_q, tom, tom_dot, err, rate_err, r_body, est.rate_frd_rad_s, v_err, v_err_dot
    )  # (5.24)
    torque = tracking_torque(
        inertia, gains.k_q, gains.k_omega_axis, est.rate_frd_rad_s,
        err, r_err, rate_err, rate_d, rate_d_dot, beta, beta_dot,
    )
    rate = AuxState(ZERO3, ZERO3, ZERO3, ZERO3, ZERO3, ZERO3, ZERO3, acc)
    return LawOutput(thrust, torque, force, quat_d, rate_d, sub(rate_err, beta), rate, margin)


# ------------------------------------------------------------------------------------ declarations
THM5_1 = document_law(LawDecl(
    "thm5.1", "(5.4)-(5.16), (5.22)", (Var("xi", 3, "p~ - theta (5.6), NED m"), Var("z", 3, "v~ - theta_dot, NED m/s")),
    thm5_1, exchange_thm5_1, aux_states=("theta", "theta_dot"), conditions=(Translational(),),
    gains=document_gains(k_p=1.5, k_d=1.5, k_v=5, k_q=20, k_omega=20, k_beta=20)))
THM5_2 = document_law(LawDecl(
    "thm5.2", "(5.27)-(5.37)",
    (Var("xi", 3, "p~ - theta, NED m"), Var("upsilon_omega", 3, "Upsilon^T Omega of the last step"),
     Var("zeta", 3, "z_hat + L_v xi~ of (5.35), NED m/s")),
    thm5_2, exchange_thm5_2, uses_velocity=False, aux_states=("theta", "theta_dot", "psi", "xi_hat", "nu"),
    # psi of (5.28) integrates v_d + k_psi (xi - psi); xi_hat estimates xi: both are positions
    position_states=("psi", "xi_hat"), conditions=(Translational(observer="(5.38)"),),
    gains=document_gains(k_p=0.8, k_d=0.8, k_v=1.5, k_q=100, k_omega=50, k_beta=30, k_psi=1, l_p=4, l_v=2)))
THM5_3 = document_law(LawDecl(
    "thm5.3", "(5.42)-(5.51)", (Var("xi", 3, "(5.45), NED m"),), thm5_3, exchange_thm5_3, uses_velocity=False,
    beta="plain", aux_states=("theta", "theta_dot", "alpha", "alpha_dot", "psi"), position_states=("psi",),
    conditions=(Translational(),),
    gains=document_gains(k_p=0.8, k_d=0.8, k_v=1.5, k_q=100, k_omega=50, k_beta=30, k_psi=1, l_p=0.8, l_d=0.8)))
CLASSIC = document_law(LawDecl(
    "classic", "(5.23)-(5.24)",
    (Var("pos", 3, "p_j, NED m"), Var("vel", 3, "v_j, NED m/s"), Var("acc", 3, "dv_j/dt, NED m/s^2")),
    classical, exchange_classical,
    conditions=(Translational(gain_sum="k_v+weights"),),  # (5.25): S grows with the neighbours
    gains=document_gains(k_v=5, k_q=20, k_omega=20, k_beta=20)))
