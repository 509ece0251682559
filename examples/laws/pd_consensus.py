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

from autopilot.control.api import (
    ZERO3,
    AuxState,
    GainDecl,
    LawDecl,
    Var,
    Verdict,
    add,
    chi,
    coupling,
    h_diag,
    h_dot_diag,
    jerk_under,
    msg9,
    mul,
    njit,
    rel_coupling,
    scale,
    sub,
    under_force,
    vtol_output,
)


@njit
def exchange(aux, est, ref, gains):
    """(p_i, v_i, dv_i/dt under the last command)."""
    return msg9(est.pos_ned_m, est.vel_ned_m_s, aux.memo)


@njit
def pd_consensus(aux, est, ref, nb, gains):
    k_p, k_v = gains.k_p, gains.k_v
    v_err = sub(est.vel_ned_m_s, ref.vel_ned_m_s)
    e = coupling(est.pos_ned_m, nb, 0)  # sum_j k_ij (p_i - p_j - delta_ij)
    force = sub(sub(ref.acc_ned_m_s2, scale(k_p, e)), scale(k_v, chi(v_err)))
    # F's rates: this vehicle's acceleration under the thrust F asks for (2.12), the neighbours' from the bus
    cmd = under_force(est, force, gains)
    acc = cmd.acc_ned_m_s2
    v_err_dot = sub(acc, ref.acc_ned_m_s2)
    e_dot = rel_coupling(est.vel_ned_m_s, nb, 3)
    force_dot = sub(sub(ref.jerk_ned_m_s3, scale(k_p, e_dot)), scale(k_v, mul(h_diag(v_err), v_err_dot)))
    v_err_ddot = sub(jerk_under(cmd, est, force_dot, gains), ref.jerk_ned_m_s3)
    chi_ddot = add(mul(h_dot_diag(v_err, v_err_dot), v_err_dot), mul(h_diag(v_err), v_err_ddot))
    force_ddot = sub(sub(ref.snap_ned_m_s4, scale(k_p, rel_coupling(acc, nb, 6))), scale(k_v, chi_ddot))
    # Lemma 4.1 and the attitude loop, beta compensating the velocity error (5.24); memo: acc, sent
    rate = AuxState(ZERO3, ZERO3, ZERO3, ZERO3, ZERO3, ZERO3, ZERO3, acc)
    return vtol_output(cmd, est, gains, force_dot, force_ddot, v_err, v_err_dot, rate)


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
