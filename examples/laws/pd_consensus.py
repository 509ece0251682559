"""A law the source document does not have: PD consensus with a saturated velocity term.

    F_i = a_d - k_p sum_j k_ij (p_i - p_j - delta_ij) - k_v chi(v_i - v_d)

The position coupling is linear (a consensus on the offsets), the damping is on the vehicle's own
velocity error, saturated. With V = k_p/2 sum_edges k_ij |p_i - p_j - delta_ij|^2 + 1/2 sum_i
|v_i - v_d|^2 and the translational dynamics v_i' = F_i (attitude on its desired one),
V' = -k_v sum_i (v_i - v_d)^T chi(v_i - v_d) <= 0 on an undirected graph; by LaSalle the velocities
reach v_d and, the graph connected, the offsets reach delta_ij. The attitude loop is the
document's ((5.24): Lemma 4.1's extraction, the compensating beta with the velocity error).

It exchanges p_j, v_j and dv_j/dt (the last for F's second derivative), like the classical law.
See docs/laws.md.
"""

import math

import numpy as np

from autopilot.control.attitude import attitude_error, beta_and_rate, tracking_torque
from autopilot.control.conditions import Verdict
from autopilot.control.extraction import extract, extraction_margin, thrust_rate_over_mass, xi_matrix, xi_matrix_dot
from autopilot.control.formation import msg9
from autopilot.control.jit import njit
from autopilot.control.quaternion import rot_ned_to_body
from autopilot.control.registry import GainDecl, LawDecl, Var
from autopilot.control.saturation import chi, h_diag, h_dot_diag
from autopilot.control.types import AuxState, LawOutput
from autopilot.control.vec import E3, ZERO3, add, axpy, cross, mat3, matTvec, matvec, mul, row3, scale, sub, v3


@njit
def exchange(aux, est, ref, gains):
    """(p_i, v_i, dv_i/dt of the last command)."""
    return msg9(est.pos_ned_m, est.vel_ned_m_s, aux.memo)


@njit
def pd_consensus(aux, est, ref, nb, gains):
    g = gains.gravity_m_s2
    pos, vel = v3(est.pos_ned_m), v3(est.vel_ned_m_s)
    r_body = rot_ned_to_body(est.quat_xyzw)
    # this vehicle's acceleration under its last thrust (2.12), and the relative sums over neighbours
    v_err = sub(vel, ref.vel_ned_m_s)
    e, e_dot, e_ddot = ZERO3, ZERO3, ZERO3
    for k in range(nb.weight.shape[0]):
        w = nb.weight[k]
        e = axpy(w, sub(sub(pos, row3(nb.msg, k, 0)), row3(nb.offset_ned_m, k, 0)), e)
        e_dot = axpy(w, sub(vel, row3(nb.msg, k, 3)), e_dot)
        e_ddot = axpy(-w, row3(nb.msg, k, 6), e_ddot)
    force = sub(sub(ref.acc_ned_m_s2, scale(gains.k_p, e)), scale(gains.k_v, chi(v_err)))
    thrust, quat_d = extract(force, gains.mass_kg, g)
    tom = thrust / gains.mass_kg
    b3 = matTvec(r_body, E3)
    acc = axpy(-tom, b3, scale(g, E3))
    e_ddot = axpy(nb.weight.sum(), acc, e_ddot)
    v_err_dot = sub(acc, ref.acc_ned_m_s2)
    force_dot = sub(sub(ref.jerk_ned_m_s3, scale(gains.k_p, e_dot)), scale(gains.k_v, mul(h_diag(v_err), v_err_dot)))
    tom_dot = thrust_rate_over_mass(force, force_dot, g)
    acc_dot = sub(scale(-tom_dot, b3), scale(tom, matTvec(r_body, cross(est.rate_frd_rad_s, E3))))
    v_err_ddot = sub(acc_dot, ref.jerk_ned_m_s3)
    chi_ddot = add(mul(h_dot_diag(v_err, v_err_dot), v_err_dot), mul(h_diag(v_err), v_err_ddot))
    force_ddot = sub(sub(ref.snap_ned_m_s4, scale(gains.k_p, e_ddot)), scale(gains.k_v, chi_ddot))
    xi_m = xi_matrix(force, g)
    rate_d = matvec(xi_m, force_dot)
    rate_d_dot = add(matvec(xi_matrix_dot(force, force_dot, g), force_dot), matvec(xi_m, force_ddot))
    err, r_err, rate_err = attitude_error(est.quat_xyzw, est.rate_frd_rad_s, quat_d, rate_d)
    beta, beta_dot = beta_and_rate(gains.k_beta, gains.k_q, tom, tom_dot, err, rate_err, r_body,
                                   est.rate_frd_rad_s, v_err, v_err_dot)
    torque = tracking_torque(mat3(gains.inertia_kg_m2), gains.k_q, gains.k_omega_axis, est.rate_frd_rad_s,
                             err, r_err, rate_err, rate_d, rate_d_dot, beta, beta_dot)
    rate = AuxState(ZERO3, ZERO3, ZERO3, ZERO3, ZERO3, ZERO3, ZERO3, acc)
    return LawOutput(thrust, torque, force, quat_d, rate_d, sub(rate_err, beta), rate,
                     extraction_margin(force, g))


def force_bound_condition(scn) -> list[Verdict]:
    """An a-priori bound on |F_i - a_d| from V(0), against the extraction condition and the thrust.

    V never grows, so every edge keeps |p_i - p_j - delta_ij| <= sqrt(2 V(0) / (k_p k_ij)) and
    |F_i - a_d| <= k_p sum_j k_ij sqrt(2 V(0) / (k_p k_ij)) + sqrt(3) k_v =: B_i. Lemma 4.1 extracts
    thrust and attitude while B_i < g - sup|a_d|, and the thrust stays below m (g + sup|a_d| + B_i).
    (V counts the translational energy; the attitude loop starts on the desired attitude's side
    the document's runs start on.) One verdict per vehicle."""
    out = []
    k_p = [v.gains.k_p for v in scn.vehicles]
    if min(k_p) <= 0:
        return [Verdict("pd_consensus_force_bound", "V(0)", False, "k_p must be > 0 on every vehicle")]
    v_d0 = scn.reference.array(0.0)[1]
    v0 = sum(0.5 * float(np.sum((v.x0[3:6] - v_d0) ** 2)) for v in scn.vehicles)
    for lk in scn.links:
        a, b = scn.vehicles[lk.i], scn.vehicles[lk.j]
        gap = a.x0[0:3] - b.x0[0:3] - (a.slot_ned_m - b.slot_ned_m)
        v0 += 0.5 * min(k_p[lk.i], k_p[lk.j]) * lk.weight * float(gap @ gap)
    acc = scn.reference.acc_sup_norm()
    for k, v in enumerate(scn.vehicles):
        g = v.gains
        edges = [lk.weight for lk in scn.links if k in (lk.i, lk.j)]
        bound = sum(g.k_p * w * math.sqrt(2.0 * v0 / (g.k_p * w)) for w in edges) + math.sqrt(3.0) * g.k_v
        t_b = g.mass_kg * (g.gravity_m_s2 + acc + bound)
        ok = bound < g.gravity_m_s2 - acc and (v.max_thrust_n is None or t_b <= v.max_thrust_n)
        out.append(Verdict("pd_consensus_force_bound", "V(0)", ok,
                           f"vehicle {v.vid}: B = {bound:.2f} m/s^2 {'<' if bound < g.gravity_m_s2 - acc else '>='} "
                           f"g - sup|a_d| = {g.gravity_m_s2 - acc:.2f}; thrust bound {t_b:.1f} N",
                           {"V0": v0, "force_bound_m_s2": bound, "thrust_bound_n": t_b}))
    return out


PDConsensus = LawDecl(
    "pd-consensus",
    "F = a_d - k_p sum_j k_ij (p_i - p_j - delta_ij) - k_v chi(v_i - v_d)",
    (Var("pos", 3, "p_j, NED m"), Var("vel", 3, "v_j, NED m/s"), Var("acc", 3, "dv_j/dt, NED m/s^2")),
    pd_consensus,
    exchange,
    gains=(
        GainDecl("k_p", 0.1, 0.0, 10.0, "1/s^2", "consensus stiffness on the offsets"),
        GainDecl("k_v", 2.0, 0.01, 20.0, "m/s^2", "saturated velocity damping"),
        GainDecl("k_q", 20.0, 0.01, 500.0, "N m", "attitude gain of (4.19)"),
        GainDecl("k_omega", 20.0, 0.01, 500.0, "N m s", "rate damping of (4.19)"),
        GainDecl("k_beta", 20.0, 0.01, 500.0, "1/s", "beta gain of (5.24)"),
    ),
    conditions=(force_bound_condition,),
)
