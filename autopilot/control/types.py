"""Typed inputs and outputs of the pure laws.

NamedTuples, so that the compiled kernels take them as they are and a typo in a field name fails at
the call, not in flight. Frames and units are in the field names. The vector fields are 3 (or 4)
floats: numpy arrays or tuples on input (the laws only index them), tuples on output (see
:mod:`.vec`: the laws' arithmetic on tuples allocates nothing). ``Neighbours`` holds arrays.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Estimate(NamedTuple):
    """State estimate of one vehicle (what its sensors tell it, undelayed)."""

    pos_ned_m: np.ndarray  # (3,)
    vel_ned_m_s: np.ndarray  # (3,)
    quat_xyzw: np.ndarray  # (4,) body-to-NED, document order (q, eta)
    rate_frd_rad_s: np.ndarray  # (3,)


class Reference(NamedTuple):
    """Reference trajectory at time t: position and the velocity with its first three derivatives.

    Chapter 4 tracks ``pos_ned_m``; Chapter 5 uses only ``vel`` and its derivatives (the formation
    translates with v_d); Chapter 6 uses an all-zero reference.
    """

    pos_ned_m: np.ndarray  # (3,) p_d
    vel_ned_m_s: np.ndarray  # (3,) v_d
    acc_ned_m_s2: np.ndarray  # (3,) dv_d/dt
    jerk_ned_m_s3: np.ndarray  # (3,) d2v_d/dt2
    snap_ned_m_s4: np.ndarray  # (3,) d3v_d/dt3


class Neighbours(NamedTuple):
    """What vehicle i received from its neighbours j, already delayed: one row per link."""

    weight: np.ndarray  # (n,) k_ij > 0
    offset_ned_m: np.ndarray  # (n, 3) delta_ij = desired p_i - p_j
    msg: np.ndarray  # (n, d) the law's exchanged variables of j at t - tau_ij(t)


class AuxState(NamedTuple):
    """Internal states of the laws' auxiliary systems; each law uses a subset, the rest stay zero.

    ``theta`` (5.5)/(4.27), ``alpha`` (5.44)/(6.24)/(6.40), ``psi`` (4.32)/(5.28)/(6.44), observer
    ``xi_hat``, ``nu`` (4.39)/(5.37). ``memo`` is not integrated: it carries Upsilon^T Omega of the
    previous step for Theorem 5.2's exchange. All (3,), NED metres or m/s.
    """

    theta: np.ndarray
    theta_dot: np.ndarray
    alpha: np.ndarray
    alpha_dot: np.ndarray
    psi: np.ndarray
    xi_hat: np.ndarray
    nu: np.ndarray
    memo: np.ndarray


class Gains(NamedTuple):
    """Gains and vehicle constants for one vehicle. Names follow the document's symbols.

    ``l_p, l_d, l_v, l_psi`` take the role the chosen theorem gives its L-gains: observer gains
    (L_p, L_v) in Theorems 4.2 and 5.2; the second auxiliary input (5.46)/(6.23) (L_p, L_d) in 5.3,
    6.2, 6.3; the tracking input (6.43)-(6.44) (L_p, L_d, L_psi) in 6.4.
    ``k_omega_axis`` is the rate-damping gain actually applied per FRD axis after discretisation
    (equal to k_omega in continuous time; see ``conditions.matched_rate_gain``).
    """

    mass_kg: float
    inertia_kg_m2: np.ndarray  # (3, 3) J_f in FRD
    gravity_m_s2: float
    k_p: float
    k_d: float
    k_v: float
    k_q: float
    k_omega: float
    k_beta: float
    k_psi: float
    k_r: float
    l_p: float
    l_d: float
    l_v: float
    l_psi: float
    lam: float
    k_omega_axis: np.ndarray  # (3,)


class LawOutput(NamedTuple):
    """Command and diagnostics of one law evaluation (vectors as tuples of floats)."""

    thrust_n: float
    torque_frd_nm: tuple  # 3 floats
    force_ned_m_s2: tuple  # 3: intermediary input F
    quat_d_xyzw: tuple  # 4: extracted desired attitude
    rate_d_frd_rad_s: tuple  # 3: omega_d
    omega_aux_frd_rad_s: tuple  # 3: Omega = omega~ - beta of (4.18); -> 0 in closed loop
    aux_rate: AuxState  # d/dt of the integrated AuxState fields (memo field: its new value)
    extraction_margin: float  # gamma2 of (4.10); must stay > 0


# The widest exchanged row (Theorem 5.2's and the classical law's 9 columns): compiled callers get
# every law's message padded to it with zeros (laws.exchange_row).
MSG_DIM_MAX = 9
MSG_ZERO = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

# The document's gain symbols, in the order of :class:`Gains` (the one list of gain names).
GAIN_NAMES = tuple(f for f in Gains._fields if f.startswith(("k_", "l_")) and f != "k_omega_axis") + ("lam",)
# The integrated auxiliary states a scenario may initialise (``memo`` is not one).
AUX_NAMES = tuple(f for f in AuxState._fields if f != "memo")


def zero_aux() -> AuxState:
    """All-zero auxiliary state (the document's usual initialisation (5.58))."""
    return AuxState(*(np.zeros(3) for _ in AuxState._fields))


def make_gains(
    mass_kg: float = 3.0,
    inertia_kg_m2: np.ndarray | None = None,
    gravity_m_s2: float = 9.8,
    k_omega_axis: np.ndarray | None = None,
    **gains: float,
) -> Gains:
    """Build :class:`Gains` with unset gains at 0 and ``k_omega_axis`` defaulting to k_omega."""
    inertia = np.diag([0.13, 0.13, 0.04]) if inertia_kg_m2 is None else np.asarray(inertia_kg_m2, float)
    names = GAIN_NAMES
    unknown = set(gains) - set(names)
    if unknown:
        raise TypeError(f"unknown gain(s): {sorted(unknown)}")
    vals = {n: float(gains.get(n, 0.0)) for n in names}
    axis = np.full(3, vals["k_omega"]) if k_omega_axis is None else np.asarray(k_omega_axis, float)
    return Gains(
        mass_kg=float(mass_kg),
        inertia_kg_m2=inertia,
        gravity_m_s2=float(gravity_m_s2),
        k_omega_axis=axis,
        **vals,
    )
