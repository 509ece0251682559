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

import numpy as np

from .formation import coupling, exchange_thm5_1, rel_coupling, second_aux_law, thm5_1
from .jit import njit
from .types import AuxState, Estimate, Gains, LawOutput, Neighbours, Reference

thm6_1 = thm5_1
exchange_thm6_1 = exchange_thm5_1


@njit
def _xi_z(aux: AuxState, est: Estimate) -> tuple[np.ndarray, np.ndarray]:
    """(6.25): xi = p - theta - alpha, z = xi_dot = v - theta_dot - alpha_dot."""
    return est.pos_ned_m - aux.theta - aux.alpha, est.vel_ned_m_s - aux.theta_dot - aux.alpha_dot


@njit
def exchange_thm6_2(aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> np.ndarray:
    """xi_i of (6.25)."""
    return est.pos_ned_m - aux.theta - aux.alpha


@njit
def thm6_2(aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains) -> LawOutput:
    """Theorem 6.2 (bounded time-varying delays): phi of (6.26), u of (6.23)."""
    xi, z = _xi_z(aux, est)
    phi = -gains.k_v * z - coupling(xi, nb, 0)
    u = -gains.l_p * aux.alpha - gains.l_d * aux.alpha_dot
    return second_aux_law(aux, est, ref, gains, u, phi, -gains.l_p * aux.alpha_dot, gains.l_d, np.zeros(3))


@njit
def exchange_thm6_3(aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> np.ndarray:
    """(xi_i, z_i) of (6.25)."""
    xi, z = _xi_z(aux, est)
    out = np.empty(6)
    out[:3] = xi
    out[3:] = z
    return out


@njit
def thm6_3(aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains) -> LawOutput:
    """Theorem 6.3 (arbitrary constant delays, relative velocities): phi of (6.33)."""
    xi, z = _xi_z(aux, est)
    phi = (
        -gains.k_v * z
        - gains.k_v * gains.lam * coupling(xi, nb, 0)
        - 2.0 * gains.lam * rel_coupling(z, nb, 3)
    )
    u = -gains.l_p * aux.alpha - gains.l_d * aux.alpha_dot
    return second_aux_law(aux, est, ref, gains, u, phi, -gains.l_p * aux.alpha_dot, gains.l_d, np.zeros(3))


@njit
def exchange_thm6_4(aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> np.ndarray:
    """The virtual vehicle's (alpha_i, alpha_dot_i) of (6.40)."""
    out = np.empty(6)
    out[:3] = aux.alpha
    out[3:] = aux.alpha_dot
    return out


@njit
def thm6_4(aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains) -> LawOutput:
    """Theorem 6.4 (no linear velocity, delays): virtual vehicles (6.40)-(6.41), phi of (6.43)-(6.44)."""
    xi = est.pos_ned_m - aux.theta - aux.alpha
    phi = -gains.l_p * xi - gains.l_d * (xi - aux.psi)  # (6.43)
    psi_rate = gains.l_psi * (xi - aux.psi)  # (6.44)
    u = -gains.k_v * aux.alpha_dot - coupling(aux.alpha, nb, 0)  # (6.41)
    u_dot_free = -rel_coupling(aux.alpha_dot, nb, 3)  # (6.46) without the alpha_ddot term
    return second_aux_law(aux, est, ref, gains, u, phi, u_dot_free, gains.k_v, psi_rate)
