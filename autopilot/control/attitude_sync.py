"""Chapter 3: attitude synchronisation of rigid bodies without angular-velocity measurement.

A torque-actuated rigid body (3.1)-(3.2): ``dQ/dt = T(Q) omega``, ``J domega/dt = Gamma - S(omega)
J omega``. Every law is ``law(aux, est, ref, nb, gains) -> SyncOutput``; only ``est.quat_xyzw`` is
read by the velocity-free laws (the full-state baselines also read ``est.rate_frd_rad_s``).

============ ============================================ ============================ ==========
law          equations                                    exchanged (msg columns)       columns
============ ============================================ ============================ ==========
full3.3      (3.3)-(3.5), Lyapunov (3.6)-(3.7)            Q_j, omega_j                  7
full3.8      (3.8) with (3.5), Lyapunov (3.9)-(3.10)      Q_j, omega_j                  7
thm3.1       (3.11)-(3.21), Lyapunov (3.23)-(3.24)        Q_j, q^e_ji                   7
cor3.1       Theorem 3.1's law with k_i^p = 0             Q_j, q^e_ji                   7
thm3.2       (3.28)-(3.33), Lyapunov (3.34)-(3.35)        Q_j, q^e_ji, Q^e_j            11
thm3.3       (3.38)-(3.44), Lyapunov (3.46)-(3.47)        Q_j                           4
thm3.4       (3.38), (3.48)-(3.49), Lyapunov (3.51)-(3.52) Q_j                          4
thm3.5       (3.53)-(3.57), Lyapunov (3.58)-(3.59)        Q_j                           4
============ ============================================ ============================ ==========

A message row holds, for receiver i from sender j: ``[0:4]`` Q_j, ``[4:7]`` q^e_ji (the vector
part of j's link auxiliary mismatch (3.16) toward i) or omega_j (baselines), ``[7:11]`` Q^e_j
(3.13). It depends on the receiver (q^e_ji is per link): see :func:`exchange_link`.

State: per vehicle :class:`SyncAux` (Q-bar_i of (3.11)/(3.38), beta_i of (3.38), Phi_i of (3.55));
per received link the receiver's Q-bar_ij of (3.12) (``SyncNeighbours.link_qbar_xyzw``), driven by
:func:`link_rate`. Quaternions in the document's order ``(q, eta)`` (``*_xyzw``); rates in the body
frame FRD, rad/s; torques N m. Received quaternions are normalised before use (a delay line
interpolates them linearly). Conventions of (2.4)-(2.25): ``R(Q)`` maps the inertial frame into the
body, ``Q_ij = Q_j^-1 (.) Q_i``, ``omega_ij = omega_i - R(Q_ij) omega_j``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .jit import njit
from .law_conditions import RigidBody
from .quaternion import quat_inv, quat_mul, quat_normalize, rot_ned_to_body
from .registry import REGISTRY, LawDecl, Var, document_law, stable_law_id
from .types import Estimate
from .vec import ZERO3, add, axpy, cross, matTvec, matvec, scale, sub, v3

# message columns (see the module docstring)
MSG_QUAT = 0
MSG_LINK = 4  # q^e_ji (first approach) or omega_j (full-state baselines)
MSG_AUX = 7  # Q^e_j (Theorem 3.2)
SYNC_MSG_DIM = 11
# packed SyncAux: qbar (4), beta (3), phi (4)
SYNC_AUX_DIM = 11
IDENTITY_XYZW = (0.0, 0.0, 0.0, 1.0)
# law ids of the compiled dispatch (evaluate_sync): each law's registry id (declarations at the end)
LAW_FULL3_3 = stable_law_id("full3.3")
LAW_FULL3_8 = stable_law_id("full3.8")
LAW_THM3_1 = stable_law_id("thm3.1")
LAW_COR3_1 = stable_law_id("cor3.1")
LAW_THM3_2 = stable_law_id("thm3.2")
LAW_THM3_3 = stable_law_id("thm3.3")
LAW_THM3_4 = stable_law_id("thm3.4")
LAW_THM3_5 = stable_law_id("thm3.5")


class SyncAux(NamedTuple):
    """Auxiliary states of one vehicle (the laws use a subset; the rest stay at their start)."""

    qbar_xyzw: tuple  # Q-bar_i of (3.11) (first approach) or (3.38) (second approach)
    beta_frd_rad_s: tuple  # beta_i of (3.38), the second approach's input state (FRD rad/s)
    phi_xyzw: tuple  # Phi_i of (3.55) (Theorem 3.5, vehicles of the set I)


class AttitudeReference(NamedTuple):
    """Q_d(t), omega_d(t) and d omega_d/dt (omega_d in the desired frame, rad/s, rad/s^2)."""

    quat_d_xyzw: tuple
    rate_d_rad_s: tuple
    rate_d_dot_rad_s2: tuple


class SyncNeighbours(NamedTuple):
    """What vehicle i holds of its L neighbours j (arrays, one row per link)."""

    weight_p: np.ndarray  # (L,) k^p_ij
    weight_d: np.ndarray  # (L,) k^d_ij
    link_qbar_xyzw: np.ndarray  # (L, 4) Q-bar_ij of (3.12), integrated by vehicle i
    msg: np.ndarray  # (L, d) j's message to i (see the module docstring)


class SyncGains(NamedTuple):
    """Gains of one body (Table 3.1 names) and its inertia J_f (3x3, kg m^2, FRD)."""

    inertia_kg_m2: tuple  # 3x3 tuple matrix (vec.mat3) or array
    k_p: float  # k_i^p
    k_d: float  # k_i^d (the damping gain of (3.4), printed k_i^v there; see docs/errata.md)
    k_v: float  # k_i^v of (3.53) (> 0 only on the vehicles of the set I)
    lam: float  # lambda_i of (3.21), (3.32), (3.38)
    lam_link: float  # lambda_ij of (3.21), (3.33), for every link of this vehicle
    lam_bar: float  # lambda-bar_i of (3.57)


# columns of a packed SyncGains row (the gains after the inertia)
SYNC_GAIN_COLUMNS = SyncGains._fields[1:]


class SyncOutput(NamedTuple):
    """Command and auxiliary-system inputs of one evaluation (tuples of floats)."""

    torque_frd_nm: tuple  # Gamma_i
    qbar_rate_frd_rad_s: tuple  # the input of Q-bar_i: beta_i of (3.21)/(3.32), or the state beta_i
    beta_dot_frd_rad_s2: tuple  # d beta_i/dt of (3.38) (zero for the first approach)
    psi_frd_rad_s: tuple  # psi_i of (3.57), the input of Phi_i
    sync_error_rad: float  # the largest |relative attitude angle| to a neighbour (diagnostic)


# ------------------------------------------------------------------------------------ algebra
@njit
def qerr(a_xyzw, b_xyzw):
    """``a^-1 (.) b``: the attitude of b relative to a ((2.13), (2.20), (3.13), (3.16))."""
    return quat_mul(quat_inv(a_xyzw), b_xyzw)


@njit
def vpart(q_xyzw) -> tuple[float, float, float]:
    return (float(q_xyzw[0]), float(q_xyzw[1]), float(q_xyzw[2]))


@njit
def rot(q_xyzw, v) -> tuple[float, float, float]:
    """R(Q) v of (2.4)."""
    return matvec(rot_ned_to_body(q_xyzw), v)


@njit
def rot_t(q_xyzw, v) -> tuple[float, float, float]:
    """R(Q)^T v."""
    return matTvec(rot_ned_to_body(q_xyzw), v)


@njit
def angle_rad(q_xyzw) -> float:
    """The rotation angle in [0, pi] of a unit quaternion (either sign)."""
    s = np.sqrt(q_xyzw[0] ** 2 + q_xyzw[1] ** 2 + q_xyzw[2] ** 2)
    return 2.0 * np.arctan2(s, abs(q_xyzw[3]))


@njit
def quat_step(q_xyzw, rate_frd_rad_s, dt: float):
    """Q advanced over dt under dQ/dt = T(Q) omega with omega held: ``Q (.) exp(omega dt / 2)``
    (T(Q) omega = 1/2 Q (.) (omega, 0)); exact for a constant omega and norm-preserving."""
    w = np.sqrt(rate_frd_rad_s[0] ** 2 + rate_frd_rad_s[1] ** 2 + rate_frd_rad_s[2] ** 2)
    half = 0.5 * w * dt
    if w * dt < 1e-12:
        # second order: (omega dt / 2, 1 - |omega dt|^2 / 8)
        c = 0.5 * dt
        d = (c * rate_frd_rad_s[0], c * rate_frd_rad_s[1], c * rate_frd_rad_s[2], 1.0 - half * half / 2)
    else:
        s = np.sin(half) / w
        d = (s * rate_frd_rad_s[0], s * rate_frd_rad_s[1], s * rate_frd_rad_s[2], np.cos(half))
    return quat_normalize(quat_mul(q_xyzw, d))


@njit
def _inertia_terms(j, a, b, c):
    """J a + S(b) J c (3 floats): the feed-forward shape shared by (3.19), (3.43), (3.48), (3.53)."""
    return add(matvec(j, a), cross(b, matvec(j, c)))


@njit
def _received_quat(nb: SyncNeighbours, k: int):
    m = nb.msg
    return quat_normalize((m[k, MSG_QUAT], m[k, MSG_QUAT + 1], m[k, MSG_QUAT + 2], m[k, MSG_QUAT + 3]))


@njit
def _link_qbar(nb: SyncNeighbours, k: int):
    b = nb.link_qbar_xyzw
    return quat_normalize((b[k, 0], b[k, 1], b[k, 2], b[k, 3]))


@njit
def relative_coupling(q_i, nb: SyncNeighbours):
    """(sum_j k^p_ij q_ij, the largest relative angle in rad) over the received rows."""
    a = ZERO3
    worst = 0.0
    for k in range(nb.weight_p.shape[0]):
        q_ij = qerr(_received_quat(nb, k), q_i)
        a = axpy(nb.weight_p[k], vpart(q_ij), a)
        worst = max(worst, angle_rad(q_ij))
    return a, worst


@njit
def link_damping(q_i, nb: SyncNeighbours):
    """sum_j k^d_ij (q^e_ij - R(Q_ij) q^e_ji) of (3.20)/(3.31)."""
    a = ZERO3
    for k in range(nb.weight_p.shape[0]):
        q_ij = qerr(_received_quat(nb, k), q_i)
        qe_ij = vpart(qerr(_link_qbar(nb, k), q_ij))
        m = nb.msg
        qe_ji = (m[k, MSG_LINK], m[k, MSG_LINK + 1], m[k, MSG_LINK + 2])
        a = axpy(nb.weight_d[k], sub(qe_ij, rot(q_ij, qe_ji)), a)
    return a


@njit
def link_rate(qbar_ij_xyzw, q_i_xyzw, q_j_xyzw, lam_link: float) -> tuple[float, float, float]:
    """beta_ij = lambda_ij q^e_ij of (3.21)/(3.33): the input of Q-bar_ij (3.12), held by vehicle i;
    q^e_ij is the vector part of Q^e_ij = Q-bar_ij^-1 (.) Q_ij (3.16)."""
    q_ij = qerr(quat_normalize(q_j_xyzw), q_i_xyzw)
    return scale(lam_link, vpart(qerr(quat_normalize(qbar_ij_xyzw), q_ij)))


@njit
def link_mismatch(qbar_ji_xyzw, q_j_xyzw, q_i_view_xyzw) -> tuple[float, float, float]:
    """q^e_ji, the vector part of Q-bar_ji^-1 (.) Q_ji that sender j transmits to receiver i
    ((3.20): "communicating spacecraft transmit ... the vector parts of Q^e_ij"); ``q_i_view`` is
    j's latest copy of Q_i."""
    q_ji = qerr(quat_normalize(q_i_view_xyzw), q_j_xyzw)
    return vpart(qerr(quat_normalize(qbar_ji_xyzw), q_ji))


@njit
def _tracking(q_i, ref: AttitudeReference):
    """(Q~_i of (2.13), R(Q~_i) omega_d, R(Q~_i) d omega_d/dt)."""
    qt = qerr(ref.quat_d_xyzw, q_i)
    return qt, rot(qt, ref.rate_d_rad_s), rot(qt, ref.rate_d_dot_rad_s2)


# ------------------------------------------------------------------------------------ laws
@njit
def full3_3(aux: SyncAux, est: Estimate, ref: AttitudeReference, nb: SyncNeighbours, g: SyncGains) -> SyncOutput:
    """Full-state tracking + synchronisation (3.3) with (3.4) and (3.5) (velocities measured and
    exchanged: ``msg[:, 4:7]`` = omega_j)."""
    q_i = quat_normalize(est.quat_xyzw)
    w_i = v3(est.rate_frd_rad_s)
    qt, wd, wd_dot = _tracking(q_i, ref)
    w_t = sub(w_i, wd)  # omega~ (2.15)
    j = g.inertia_kg_m2
    gam1 = sub(add(cross(w_i, matvec(j, w_i)), matvec(j, wd_dot)), matvec(j, cross(w_t, wd)))
    gam1 = sub(gam1, add(scale(g.k_p, vpart(qt)), scale(g.k_d, w_t)))
    coup, worst = relative_coupling(q_i, nb)
    gam2 = scale(-1.0, add(coup, _rel_rates(q_i, w_i, nb)))
    return SyncOutput(add(gam1, gam2), ZERO3, ZERO3, ZERO3, worst)


@njit
def _rel_rates(q_i, w_i, nb: SyncNeighbours):
    """sum_j k^d_ij omega_ij, omega_ij = omega_i - R(Q_ij) omega_j (2.22), omega_j in msg[:, 4:7]."""
    a = ZERO3
    m = nb.msg
    for k in range(nb.weight_p.shape[0]):
        q_ij = qerr(_received_quat(nb, k), q_i)
        w_j = (m[k, MSG_LINK], m[k, MSG_LINK + 1], m[k, MSG_LINK + 2])
        a = axpy(nb.weight_d[k], sub(w_i, rot(q_ij, w_j)), a)
    return a


@njit
def full3_8(aux: SyncAux, est: Estimate, ref: AttitudeReference, nb: SyncNeighbours, g: SyncGains) -> SyncOutput:
    """Full-state synchronisation without reference (3.8): S(omega_i) J omega_i + Gamma^2_i (3.5)."""
    q_i = quat_normalize(est.quat_xyzw)
    w_i = v3(est.rate_frd_rad_s)
    coup, worst = relative_coupling(q_i, nb)
    tq = sub(cross(w_i, matvec(g.inertia_kg_m2, w_i)), add(coup, _rel_rates(q_i, w_i, nb)))
    return SyncOutput(tq, ZERO3, ZERO3, ZERO3, worst)


@njit
def thm3_1(aux: SyncAux, est: Estimate, ref: AttitudeReference, nb: SyncNeighbours, g: SyncGains) -> SyncOutput:
    """Theorem 3.1 (and Corollary 3.1 with k_p = 0): Gamma = Gamma^1 (3.19) + Gamma^2 (3.20),
    beta_i = R(Q^e_i)^T R(Q~_i) omega_d + lambda_i q^e_i (3.21)."""
    q_i = quat_normalize(est.quat_xyzw)
    qt, wd, wd_dot = _tracking(q_i, ref)
    q_e = qerr(quat_normalize(aux.qbar_xyzw), q_i)  # (3.13)
    qe_v = vpart(q_e)
    j = g.inertia_kg_m2
    gam1 = sub(_inertia_terms(j, wd_dot, wd, wd), add(scale(g.k_p, vpart(qt)), scale(g.k_d, qe_v)))
    coup, worst = relative_coupling(q_i, nb)
    gam2 = scale(-1.0, add(coup, link_damping(q_i, nb)))
    beta = add(rot_t(q_e, wd), scale(g.lam, qe_v))
    return SyncOutput(add(gam1, gam2), beta, ZERO3, ZERO3, worst)


@njit
def thm3_2(aux: SyncAux, est: Estimate, ref: AttitudeReference, nb: SyncNeighbours, g: SyncGains) -> SyncOutput:
    """Theorem 3.2: Gamma (3.31) with Q~^e_ij = Q^e_j^-1 (.) Q^e_i (3.28); beta_i (3.32)."""
    q_i = quat_normalize(est.quat_xyzw)
    q_e = qerr(quat_normalize(aux.qbar_xyzw), q_i)
    coup, worst = relative_coupling(q_i, nb)
    agree = ZERO3  # sum_j k^d_ij q~^e_ij
    m = nb.msg
    for k in range(nb.weight_p.shape[0]):
        qe_j = quat_normalize((m[k, MSG_AUX], m[k, MSG_AUX + 1], m[k, MSG_AUX + 2], m[k, MSG_AUX + 3]))
        agree = axpy(nb.weight_d[k], vpart(qerr(qe_j, q_e)), agree)
    tq = scale(-1.0, add(add(coup, link_damping(q_i, nb)), agree))
    beta = scale(g.lam, rot_t(q_e, agree))
    return SyncOutput(tq, beta, ZERO3, ZERO3, worst)


@njit
def _second_approach(q_e, beta, gain_vec, wd, wd_dot, g: SyncGains):
    """The shared core of (3.42)-(3.44), (3.48)-(3.49), (3.53)/(3.57): beta-bar = -R(Q^e)^T K,
    d beta/dt = -lambda beta + beta-bar (3.38), and the torque
    J (R(Q~) omega_d' + R(Q^e) beta' + S(R(Q~) omega_d) R(Q^e) beta) + S(w + b) J (w + b) - K
    with w = R(Q~) omega_d, b = R(Q^e) beta (zero w for the laws without reference)."""
    beta_bar = scale(-1.0, rot_t(q_e, gain_vec))
    beta_dot = add(scale(-g.lam, beta), beta_bar)
    b = rot(q_e, beta)
    wb = add(wd, b)
    acc = add(add(wd_dot, rot(q_e, beta_dot)), cross(wd, b))
    h = _inertia_terms(g.inertia_kg_m2, acc, wb, wb)
    return sub(h, gain_vec), beta_dot


@njit
def thm3_3(aux: SyncAux, est: Estimate, ref: AttitudeReference, nb: SyncNeighbours, g: SyncGains) -> SyncOutput:
    """Theorem 3.3: Gamma (3.42) with H (3.43), Q~^e_i = Q-bar_i^-1 (.) Q~_i (3.39), beta-bar (3.44)."""
    q_i = quat_normalize(est.quat_xyzw)
    qt, wd, wd_dot = _tracking(q_i, ref)
    q_e = qerr(quat_normalize(aux.qbar_xyzw), qt)
    coup, worst = relative_coupling(q_i, nb)
    beta = v3(aux.beta_frd_rad_s)
    kvec = add(scale(g.k_p, vpart(qt)), coup)
    tq, beta_dot = _second_approach(q_e, beta, kvec, wd, wd_dot, g)
    return SyncOutput(tq, beta, beta_dot, ZERO3, worst)


@njit
def thm3_4(aux: SyncAux, est: Estimate, ref: AttitudeReference, nb: SyncNeighbours, g: SyncGains) -> SyncOutput:
    """Theorem 3.4: Gamma (3.48), beta-bar_i = -R(Q^e_i)^T sum_j k^p_ij q_ij (3.49)."""
    q_i = quat_normalize(est.quat_xyzw)
    q_e = qerr(quat_normalize(aux.qbar_xyzw), q_i)
    coup, worst = relative_coupling(q_i, nb)
    beta = v3(aux.beta_frd_rad_s)
    tq, beta_dot = _second_approach(q_e, beta, coup, ZERO3, ZERO3, g)
    return SyncOutput(tq, beta, beta_dot, ZERO3, worst)


@njit
def thm3_5(aux: SyncAux, est: Estimate, ref: AttitudeReference, nb: SyncNeighbours, g: SyncGains) -> SyncOutput:
    """Theorem 3.5: Gamma (3.53), Phi~_i = Phi_i^-1 (.) Q_i (3.54), beta-bar_i and psi_i (3.57)."""
    q_i = quat_normalize(est.quat_xyzw)
    q_e = qerr(quat_normalize(aux.qbar_xyzw), q_i)
    coup, worst = relative_coupling(q_i, nb)
    beta = v3(aux.beta_frd_rad_s)
    phi_t = vpart(qerr(quat_normalize(aux.phi_xyzw), q_i))
    kvec = axpy(g.k_v, phi_t, coup)
    tq, beta_dot = _second_approach(q_e, beta, kvec, ZERO3, ZERO3, g)
    psi = scale(g.lam_bar, phi_t) if g.k_v > 0 else ZERO3
    return SyncOutput(tq, beta, beta_dot, psi, worst)


# ------------------------------------------------------------------------------------ exchange
@njit
def exchange_link(law_id: int, aux: SyncAux, est: Estimate, link_qbar_xyzw, q_receiver_view_xyzw) -> tuple:
    """What sender j publishes for receiver i, as SYNC_MSG_DIM floats (see the module docstring):
    Q_j, then q^e_ji from j's Q-bar_ji (``link_qbar_xyzw``) and its copy of Q_i (first approach) or
    omega_j (baselines), then Q^e_j = Q-bar_j^-1 (.) Q_j (3.13) (Theorem 3.2)."""
    q = quat_normalize(est.quat_xyzw)
    if sends_rate(law_id):
        mid = v3(est.rate_frd_rad_s)
    elif link_aux(law_id):
        mid = link_mismatch(link_qbar_xyzw, q, q_receiver_view_xyzw)
    else:
        mid = ZERO3
    qe = qerr(quat_normalize(aux.qbar_xyzw), q) if sends_qe(law_id) else IDENTITY_XYZW
    return (q[0], q[1], q[2], q[3], mid[0], mid[1], mid[2], qe[0], qe[1], qe[2], qe[3])



@njit
def integrate_sync_aux(aux: np.ndarray, out: SyncOutput, dt: float, law_id: int) -> None:
    """Advance a packed aux row (11,) = [Q-bar (4), beta (3), Phi (4)] over dt in place: the
    quaternions by :func:`quat_step` (unit norm kept), beta by explicit Euler (3.38)."""
    qb = quat_step((aux[0], aux[1], aux[2], aux[3]), out.qbar_rate_frd_rad_s, dt)
    for k in range(4):
        aux[k] = qb[k]
    if beta_state(law_id):
        for k in range(3):
            aux[4 + k] += dt * out.beta_dot_frd_rad_s2[k]
    if phi_state(law_id):
        ph = quat_step((aux[7], aux[8], aux[9], aux[10]), out.psi_frd_rad_s, dt)
        for k in range(4):
            aux[7 + k] = ph[k]


@njit
def unpack_sync_gains(row: np.ndarray, inertia) -> SyncGains:
    """A packed gain row (SYNC_GAIN_COLUMNS) with the inertia (3x3 tuple matrix) as SyncGains."""
    return SyncGains(inertia, row[0], row[1], row[2], row[3], row[4], row[5])


@njit
def unpack_attitude_ref(r: np.ndarray) -> AttitudeReference:
    """A packed (10,) reference (SpinReference.array) as an AttitudeReference of tuples."""
    return AttitudeReference((r[0], r[1], r[2], r[3]), (r[4], r[5], r[6]), (r[7], r[8], r[9]))


@njit
def unpack_sync_aux(a: np.ndarray) -> SyncAux:
    return SyncAux((a[0], a[1], a[2], a[3]), (a[4], a[5], a[6]), (a[7], a[8], a[9], a[10]))


def initial_sync_aux(qbar_xyzw=IDENTITY_XYZW, beta_frd_rad_s=ZERO3, phi_xyzw=IDENTITY_XYZW) -> np.ndarray:
    """A packed aux row (11,); the defaults are (3.60) (with beta_i(0) = 0)."""
    return np.concatenate([np.asarray(qbar_xyzw, float), np.asarray(beta_frd_rad_s, float),
                           np.asarray(phi_xyzw, float)])


# ------------------------------------------------------------------------------------ the bus row
# On the formation bus a sender publishes one row for all its receivers: Q_j, then per the law Q^e_j
# (Theorem 3.2) and q^e_jk for each neighbour k in increasing system id (Theorems 3.1, 3.2), or
# omega_j (the baselines). A receiver takes its own q^e_jk by its place among the sender's
# neighbours. What each law puts there is what its theorem says must be exchanged: Q_j only for
# Theorems 3.3-3.5.


def bus_layout(law_id: int, max_degree: int) -> tuple[int, int]:
    """(columns of the sender's bus row, column of its first q^e_jk entry or -1), from the law's
    declared ``sync_traits``."""
    traits = REGISTRY.by_law_id(law_id).sync_traits
    if "sends_rate" in traits:
        return 7, -1
    first = 4 + (4 if "sends_qe" in traits else 0)
    if "link_aux" in traits:
        return first + 3 * max_degree, first
    return first, -1


@njit
def bus_row_into(law_id: int, aux: SyncAux, est: Estimate, link_qbar: np.ndarray, views: np.ndarray,
                 first_entry: int, out: np.ndarray) -> None:
    """The sender's bus row (see :func:`bus_layout`) into ``out``: its links in ``link_qbar`` (L, 4)
    sorted by neighbour id, ``views`` (L, >= 4) its latest copies of those neighbours' attitudes."""
    q = quat_normalize(est.quat_xyzw)
    for c in range(4):
        out[c] = q[c]
    if sends_rate(law_id):
        for c in range(3):
            out[4 + c] = est.rate_frd_rad_s[c]
        return
    if sends_qe(law_id):
        qe = qerr(quat_normalize(aux.qbar_xyzw), q)
        for c in range(4):
            out[4 + c] = qe[c]
    if first_entry >= 0:
        for s in range(link_qbar.shape[0]):
            e = link_mismatch(link_qbar[s], q, (views[s, 0], views[s, 1], views[s, 2], views[s, 3]))
            for c in range(3):
                out[first_entry + 3 * s + c] = e[c]


def link_rows_from_bus(law_id: int, bus_rows: np.ndarray, slots: np.ndarray, first_entry: int) -> np.ndarray:
    """What the laws read (..., L, SYNC_MSG_DIM) from the senders' bus rows (..., L, D): Q_j, the
    entry at this receiver's place ``slots`` (L,) among each sender's neighbours (or omega_j), Q^e_j."""
    out = np.zeros(bus_rows.shape[:-1] + (SYNC_MSG_DIM,))
    out[..., MSG_AUX + 3] = 1.0
    out[..., 0:4] = bus_rows[..., 0:4]
    traits = REGISTRY.by_law_id(law_id).sync_traits
    if "sends_rate" in traits:
        out[..., MSG_LINK:MSG_LINK + 3] = bus_rows[..., 4:7]
        return out
    if "sends_qe" in traits:
        out[..., MSG_AUX:MSG_AUX + 4] = bus_rows[..., 4:8]
    if first_entry >= 0:
        for r, s in enumerate(slots):
            c = first_entry + 3 * int(s)
            out[..., r, MSG_LINK:MSG_LINK + 3] = bus_rows[..., r, c:c + 3]
    return out


# ------------------------------------------------------------------------------------ declarations
# dispatched by the generated evaluate_sync on their registry ids; what each exchanges and
# integrates is in its sync_traits (the bus row: bus_layout)
_Q = Var("Q", 4, "Q_j, body-to-NED (x, y, z, w)")
_QE_JI = Var("qe_ji", 3, "vector part of q^e_ji, one per neighbour on the bus")
# Theorems 3.1-3.2 exchange their auxiliary states, whose consensus runs at lambda_i k^d_ij (120 1/s
# in Section 3.7): a linear prediction of them past the newest sample drives it unstable (lockstep
# steps of 20 ms, the bus at 8x); a held value is a delay, which that consensus (undelayed self
# term) tolerates
_HELD = {"predict_neighbours": False}
_RIGID = {"body": "rigid-body", "beta": "none", "uses_velocity": False}
_OMEGA = Var("omega", 3, "omega_j, FRD rad/s")
FULL3_3 = document_law(LawDecl("full3.3", "(3.3)-(3.5)", (_Q, _OMEGA), full3_3, **{**_RIGID, "uses_velocity": True},
                               sync_traits=("sends_rate",), attitude_reference=True, conditions=(
                                   RigidBody(weight_d=True, positive=("k_p", "k_d"), gain_2_31=True),)))
FULL3_8 = document_law(LawDecl("full3.8", "(3.8), (3.5)", (_Q, _OMEGA), full3_8, **{**_RIGID, "uses_velocity": True},
                               sync_traits=("sends_rate",), conditions=(RigidBody(tree=True, weight_d=True),)))
THM3_1 = document_law(LawDecl("thm3.1", "(3.11)-(3.21)", (_Q, _QE_JI), thm3_1, **_RIGID, **_HELD,
                              sync_traits=("link_aux",), attitude_reference=True,
                              conditions=(RigidBody(weight_d=True, positive=("k_p", "k_d", "lam", "lam_link"),
                                                    gain_2_31=True, torque="(3.27)"),)))
COR3_1 = document_law(LawDecl("cor3.1", "(3.11)-(3.21) with k_p = 0", (_Q, _QE_JI), thm3_1, **_RIGID, **_HELD,
                              sync_traits=("link_aux",), attitude_reference=True,
                              conditions=(RigidBody(tree=True, weight_d=True, positive=("k_d", "lam", "lam_link"),
                                                    k_p_zero=True, torque="(3.27)"),)))
THM3_2 = document_law(LawDecl("thm3.2", "(3.28)-(3.33)", (_Q, _QE_JI, Var("Qe", 4, "Q^e_j (x, y, z, w)")), thm3_2,
                              **_RIGID, **_HELD, sync_traits=("link_aux", "sends_qe"),
                              conditions=(RigidBody(tree=True, weight_d=True, positive=("lam", "lam_link"),
                                                    torque="(3.37)"),)))
THM3_3 = document_law(LawDecl("thm3.3", "(3.38)-(3.44)", (_Q,), thm3_3, **_RIGID, attitude_reference=True,
                              sync_traits=("beta_state",),
                              conditions=(RigidBody(positive=("k_p", "lam"), gain_2_31=True),)))
THM3_4 = document_law(LawDecl("thm3.4", "(3.38), (3.48)-(3.49)", (_Q,), thm3_4, **_RIGID, sync_traits=("beta_state",),
                              conditions=(RigidBody(tree=True, positive=("lam",)),)))
THM3_5 = document_law(LawDecl("thm3.5", "(3.53)-(3.57)", (_Q,), thm3_5, **_RIGID,
                              sync_traits=("beta_state", "phi_state"),
                              conditions=(RigidBody(tree=True, positive=("lam",), set_i=True),)))

# Chapter 3's dispatch and the predicates of the laws' traits, generated from the declarations above
# (the compiled functions of this module call them by these names)
_sync = REGISTRY.sync_dispatch()
evaluate_sync = _sync.evaluate_sync  # (law_id, aux, est, ref, nb, g) -> SyncOutput (NaN for an unknown id)
sends_rate = _sync.sends_rate  # omega_j in the bus row (the baselines)
link_aux = _sync.link_aux  # one Q-bar_ij per received link (the first approach)
sends_qe = _sync.sends_qe  # Q^e_j in the bus row (Theorem 3.2)
beta_state = _sync.beta_state  # Q-bar_i driven by the state beta_i of (3.38) (the second approach)
phi_state = _sync.phi_state  # Phi_i of (3.57) (Theorem 3.5)
