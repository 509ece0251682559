"""Registry of the document's laws: names, exchanged variables, and one compiled dispatch.

``evaluate(law_id, ...)`` and ``exchange(law_id, ...)`` select a kernel by integer id so that a
compiled caller (the scenario engine, later the vehicle loop) is compiled once for every law and
cached on disk; Python callers use :data:`LAWS` by name.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import attitude_sync as sync
from .delayed import exchange_thm6_2, exchange_thm6_3, exchange_thm6_4, thm6_2, thm6_3, thm6_4
from .formation import (
    classical,
    exchange_classical,
    exchange_thm5_1,
    exchange_thm5_2,
    exchange_thm5_3,
    thm5_1,
    thm5_2,
    thm5_3,
)
from .jit import njit
from .tracking import exchange_none, thm4_1, thm4_2
from .types import AuxState, Estimate, Gains, LawOutput, Neighbours, Reference


@dataclass(frozen=True)
class LawSpec:
    """What a caller needs to know about one law."""

    name: str
    law_id: int
    msg_dim: int  # columns of Neighbours.msg
    msg_fields: tuple[str, ...]  # names of the exchanged 3-vectors, in column order
    uses_velocity: bool  # reads est.vel_ned_m_s
    formation: bool  # needs neighbours (False: single-vehicle tracking)
    delays: str  # "none", "constant", "time-varying", "arbitrary-constant"
    beta: str  # "compensating" (5.14)-family or "plain" (5.51) with erratum 3
    equations: str
    # the auxiliary states (AuxState fields) that are positions (NED m): a translation of the whole
    # formation moves them with the vehicles, and the law is invariant under it (psi of (5.28) and
    # (5.48) integrates v_d + k_psi (xi - psi); xi_hat estimates xi; alpha of (6.38) is a position;
    # theta (5.5) is not: its dynamics are saturated). Checked in tests/closed_loop/test_translation.py.
    position_states: tuple[str, ...] = ()
    # "vtol" (Chapters 4-6: thrust + torque, dispatched by evaluate) or "rigid-body" (Chapter 3:
    # torque only, dispatched by attitude_sync.evaluate_sync with law_id in its own numbering)
    body: str = "vtol"
    # Chapter 3: the law tracks a reference attitude Q_d(t) (3.61)
    attitude_reference: bool = False


LAWS: dict[str, LawSpec] = {
    s.name: s
    for s in [
        LawSpec("thm4.1", 0, 0, (), True, False, "none", "compensating", "(4.12), (4.19)-(4.21), (4.26)"),
        LawSpec("thm4.2", 1, 0, (), False, False, "none", "compensating", "(4.27)-(4.41), (4.45)"),
        LawSpec("thm5.1", 2, 6, ("xi", "z"), True, True, "none", "compensating", "(5.4)-(5.16), (5.22)"),
        LawSpec(
            "thm5.2", 3, 9, ("xi", "upsilon_omega", "zeta"), False, True, "none", "compensating",
            "(5.27)-(5.37)", ("psi", "xi_hat"),
        ),
        LawSpec("thm5.3", 4, 3, ("xi",), False, True, "none", "plain", "(5.42)-(5.51)", ("psi",)),
        LawSpec("classic", 5, 9, ("pos", "vel", "acc"), True, True, "none", "compensating", "(5.23)-(5.24)"),
        LawSpec("thm6.1", 6, 6, ("xi", "z"), True, True, "constant", "compensating", "(6.2)-(6.12)"),
        LawSpec("thm6.2", 7, 3, ("xi",), True, True, "time-varying", "plain", "(6.23)-(6.28)"),
        LawSpec("thm6.3", 8, 6, ("xi", "z"), True, True, "arbitrary-constant", "plain", "(6.33)"),
        LawSpec("thm6.4", 9, 6, ("alpha", "alpha_dot"), False, True, "constant", "plain", "(6.38)-(6.46)",
                ("alpha",)),
    ]
}

# Chapter 3 (autopilot.control.attitude_sync): message columns Q_j (4), q^e_ji or omega_j (3), Q^e_j (4)
SYNC_LAWS: dict[str, LawSpec] = {
    s.name: s
    for s in [
        LawSpec("full3.3", sync.LAW_FULL3_3, 7, ("Q", "omega"), True, True, "none", "none", "(3.3)-(3.5)",
                body="rigid-body", attitude_reference=True),
        LawSpec("full3.8", sync.LAW_FULL3_8, 7, ("Q", "omega"), True, True, "none", "none", "(3.8), (3.5)",
                body="rigid-body"),
        LawSpec("thm3.1", sync.LAW_THM3_1, 7, ("Q", "qe_ji"), False, True, "none", "none", "(3.11)-(3.21)",
                body="rigid-body", attitude_reference=True),
        LawSpec("cor3.1", sync.LAW_COR3_1, 7, ("Q", "qe_ji"), False, True, "none", "none",
                "(3.11)-(3.21) with k_p = 0", body="rigid-body", attitude_reference=True),
        LawSpec("thm3.2", sync.LAW_THM3_2, 11, ("Q", "qe_ji", "Qe"), False, True, "none", "none", "(3.28)-(3.33)",
                body="rigid-body"),
        LawSpec("thm3.3", sync.LAW_THM3_3, 4, ("Q",), False, True, "none", "none", "(3.38)-(3.44)",
                body="rigid-body", attitude_reference=True),
        LawSpec("thm3.4", sync.LAW_THM3_4, 4, ("Q",), False, True, "none", "none", "(3.38), (3.48)-(3.49)",
                body="rigid-body"),
        LawSpec("thm3.5", sync.LAW_THM3_5, 4, ("Q",), False, True, "none", "none", "(3.53)-(3.57)",
                body="rigid-body"),
    ]
}
# every law by name, both bodies
ALL_LAWS: dict[str, LawSpec] = {**LAWS, **SYNC_LAWS}


def law_spec(name: str) -> LawSpec:
    """Look a law up by name (either body); the error lists the known names."""
    try:
        return ALL_LAWS[name]
    except KeyError:
        raise ValueError(f"unknown law {name!r}; known laws: {', '.join(ALL_LAWS)}") from None


@njit
def evaluate(
    law_id: int, aux: AuxState, est: Estimate, ref: Reference, nb: Neighbours, gains: Gains
) -> LawOutput:
    """Run law ``law_id`` (see :data:`LAWS`)."""
    if law_id == 0:
        return thm4_1(aux, est, ref, nb, gains)
    if law_id == 1:
        return thm4_2(aux, est, ref, nb, gains)
    if law_id == 2 or law_id == 6:
        return thm5_1(aux, est, ref, nb, gains)
    if law_id == 3:
        return thm5_2(aux, est, ref, nb, gains)
    if law_id == 4:
        return thm5_3(aux, est, ref, nb, gains)
    if law_id == 5:
        return classical(aux, est, ref, nb, gains)
    if law_id == 7:
        return thm6_2(aux, est, ref, nb, gains)
    if law_id == 8:
        return thm6_3(aux, est, ref, nb, gains)
    return thm6_4(aux, est, ref, nb, gains)


@njit
def exchange_row(law_id: int, aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> tuple:
    """The variables vehicle i publishes for its neighbours at this instant (law ``law_id``), as a
    row of MSG_DIM_MAX floats: the law's msg_dim columns, then zeros (allocation-free)."""
    if law_id == 0 or law_id == 1:
        return exchange_none(aux, est, ref, gains)
    if law_id == 2 or law_id == 6:
        return exchange_thm5_1(aux, est, ref, gains)
    if law_id == 3:
        return exchange_thm5_2(aux, est, ref, gains)
    if law_id == 4:
        return exchange_thm5_3(aux, est, ref, gains)
    if law_id == 5:
        return exchange_classical(aux, est, ref, gains)
    if law_id == 7:
        return exchange_thm6_2(aux, est, ref, gains)
    if law_id == 8:
        return exchange_thm6_3(aux, est, ref, gains)
    return exchange_thm6_4(aux, est, ref, gains)


# msg_dim of each law id (LAWS), for compiled callers
MSG_DIMS = tuple(s.msg_dim for s in sorted(LAWS.values(), key=lambda s: s.law_id))


@njit
def exchange(law_id: int, aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> np.ndarray:
    """The exchanged variables as an array (msg_dim,) (see :func:`exchange_row`)."""
    row = exchange_row(law_id, aux, est, ref, gains)
    d = MSG_DIMS[law_id]
    out = np.empty(d)
    for k in range(d):
        out[k] = row[k]
    return out
