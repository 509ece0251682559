"""Formation stabilisation under communication delays: Theorems 6.1, 6.2, 6.3, 6.4 (Chapter 6).

Every law here receives neighbour data already delayed, ``x_j(t - tau_ij(t))`` (see
``delay_line``), and uses a zero reference (the formation stops: v_i -> 0).

=========== =========================================== =============================== ====
law         equations                                    exchanged                       dim
=========== =========================================== =============================== ====
thm6_1      (6.2)-(6.12): Theorem 5.1's kernel, v_d = 0  xi, z                           6
thm6_2      (6.23)-(6.28), condition (6.29)              xi (6.25)                       3
thm6_3      (6.33) with (6.23)-(6.28), any constant tau  xi, z                           6
thm6_4      (6.38)-(6.46), virtual vehicles alpha        alpha, alpha_dot                6
=========== =========================================== =============================== ====
"""

from __future__ import annotations

from .formation import coupling, exchange_thm5_1, msg3, msg6, rel_coupling, second_aux_law, thm5_1
from .jit import njit
from .law_conditions import Translational
from .registry import LawDecl, Var, document_gains, document_law
from .types import AuxState, Estimate, Gains, LawOutput, Neighbours, Reference
from .vec import ZERO3, neg, scale, sub

thm6_1 = thm5_1
exchange_thm6_1 = exchange_thm5_1


@njit
def _xi_z(aux: AuxState, est: Estimate):
    """(6.25): xi = p - theta - alpha, z = xi_dot = v - theta_dot - alpha_dot."""
    return (sub(sub(est.pos_ned_m, aux.theta), aux.alpha),
            sub(sub(est.vel_ned_m_s, aux.theta_dot), aux.alpha_dot))


@njit
def exchange_thm6_2(aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> tuple:
    """xi_i of (6.25)."""
    return msg3(sub(sub(est.pos_ned_m, aux.theta), aux.alpha))


@njit
def thm6_2(aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains) -> LawOutput:
    """Theorem 6.2 (bounded time-varying delays): phi of (6.26), u of (6.23)."""
    xi, z = _xi_z(aux, est)
    phi = sub(scale(-gains.k_v, z), coupling(xi, nb, 0))
    u = sub(scale(-gains.l_p, aux.alpha), scale(gains.l_d, aux.alpha_dot))
    return second_aux_law(aux, est, ref, gains, u, phi, scale(-gains.l_p, aux.alpha_dot), gains.l_d, ZERO3)


@njit
def exchange_thm6_3(aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> tuple:
    """(xi_i, z_i) of (6.25)."""
    xi, z = _xi_z(aux, est)
    return msg6(xi, z)


@njit
def thm6_3(aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains) -> LawOutput:
    """Theorem 6.3 (arbitrary constant delays, relative velocities): phi of (6.33)."""
    xi, z = _xi_z(aux, est)
    phi = sub(sub(scale(-gains.k_v, z), scale(gains.k_v * gains.lam, coupling(xi, nb, 0))),
              scale(2.0 * gains.lam, rel_coupling(z, nb, 3)))
    u = sub(scale(-gains.l_p, aux.alpha), scale(gains.l_d, aux.alpha_dot))
    return second_aux_law(aux, est, ref, gains, u, phi, scale(-gains.l_p, aux.alpha_dot), gains.l_d, ZERO3)


@njit
def exchange_thm6_4(aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> tuple:
    """The virtual vehicle's (alpha_i, alpha_dot_i) of (6.40)."""
    return msg6(aux.alpha, aux.alpha_dot)


@njit
def thm6_4(aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains) -> LawOutput:
    """Theorem 6.4 (no linear velocity, delays): virtual vehicles (6.40)-(6.41), phi of (6.43)-(6.44)."""
    xi = sub(sub(est.pos_ned_m, aux.theta), aux.alpha)
    phi = sub(scale(-gains.l_p, xi), scale(gains.l_d, sub(xi, aux.psi)))  # (6.43)
    psi_rate = scale(gains.l_psi, sub(xi, aux.psi))  # (6.44)
    u = sub(scale(-gains.k_v, aux.alpha_dot), coupling(aux.alpha, nb, 0))  # (6.41)
    u_dot_free = neg(rel_coupling(aux.alpha_dot, nb, 3))  # (6.46) without the alpha_ddot term
    return second_aux_law(aux, est, ref, gains, u, phi, u_dot_free, gains.k_v, psi_rate)


# ------------------------------------------------------------------------------------ declarations
_XI_Z = (Var("xi", 3, "p~ - theta, NED m"), Var("z", 3, "v~ - theta_dot, NED m/s"))
THM6_1 = document_law(LawDecl(
    "thm6.1", "(6.2)-(6.12)", _XI_Z, thm6_1, exchange_thm6_1, delays="constant", beta="compensating",
    aux_states=("theta", "theta_dot"), conditions=(Translational(chapter6=True, delay="(6.14)"),),
    gains=document_gains(k_p=1, k_d=1, k_v=3, k_q=40, k_omega=40, k_beta=40)))
THM6_2 = document_law(LawDecl(
    "thm6.2", "(6.23)-(6.28)", (Var("xi", 3, "(6.25), NED m"),), thm6_2, exchange_thm6_2, delays="time-varying",
    beta="plain", aux_states=("theta", "theta_dot", "alpha", "alpha_dot"),
    conditions=(Translational(chapter6=True, delay="(6.29)"),),
    gains=document_gains(k_p=1.5, k_d=1.5, k_v=3, k_q=80, k_omega=80, k_beta=50, l_p=1, l_d=1)))
THM6_3 = document_law(LawDecl(
    "thm6.3", "(6.33)", _XI_Z, thm6_3, exchange_thm6_3, delays="arbitrary-constant", beta="plain",
    aux_states=("theta", "theta_dot", "alpha", "alpha_dot"), conditions=(Translational(chapter6=True),),
    gains=document_gains(k_p=1.5, k_d=1.5, k_v=5, k_q=80, k_omega=80, k_beta=50, l_p=1, l_d=1, lam=0.25)))
THM6_4 = document_law(LawDecl(
    "thm6.4", "(6.38)-(6.46)", (Var("alpha", 3, "virtual vehicle, NED m"), Var("alpha_dot", 3, "NED m/s")),
    thm6_4, exchange_thm6_4, uses_velocity=False, delays="constant", beta="plain",
    # alpha of (6.38) is a position
    aux_states=("theta", "theta_dot", "alpha", "alpha_dot", "psi"), position_states=("alpha",),
    conditions=(Translational(chapter6=True, delay="(6.14)"),),
    gains=document_gains(k_p=1.5, k_d=1.5, k_v=2, k_q=80, k_omega=80, k_beta=40, l_p=0.5, l_d=5, l_psi=5)))
