"""Packed layouts the laws share with the compiled kernels: gains as one float row, the auxiliary
state as an (AUX_ROWS, 3) array, the estimate as the 13-state (see ``autopilot.spec.plant``), the
reference as a (5, 3) array (p_d, v_d and its three derivatives). The unpackers rebuild the typed
NamedTuples inside compiled code; ``exchange_all`` evaluates every vehicle's exchanged variables.
Pure: the runner, the batch kernels and the vehicle process pack the same way.
"""

from __future__ import annotations

import numpy as np

from .jit import njit
from .laws import exchange
from .types import GAIN_NAMES, AuxState, Estimate, Gains, Reference

# Column order of a packed gains row (see pack_gains).
GAIN_COLUMNS = ("mass_kg", "gravity_m_s2", *GAIN_NAMES)
# rows of a packed AuxState: theta, theta_dot, alpha, alpha_dot, psi, xi_hat, nu, memo
AUX_ROWS = len(AuxState._fields)


def pack_gains(g: Gains) -> np.ndarray:
    """Gains scalars as one float row in :data:`GAIN_COLUMNS` order."""
    return np.array([float(getattr(g, c)) for c in GAIN_COLUMNS])


def pack_aux(a: AuxState) -> np.ndarray:
    """AuxState as an (8, 3) array."""
    return np.stack([np.asarray(v, float) for v in a])


@njit
def unpack_gains(row: np.ndarray, inertia: np.ndarray, k_omega_axis: np.ndarray) -> Gains:
    return Gains(
        row[0], inertia, row[1], row[2], row[3], row[4], row[5], row[6], row[7], row[8], row[9],
        row[10], row[11], row[12], row[13], row[14], k_omega_axis,
    )


@njit
def unpack_aux(a: np.ndarray) -> AuxState:
    return AuxState(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7])


@njit
def integrate_aux(aux: np.ndarray, rate: AuxState, dt: float) -> None:
    """Explicit Euler on a packed (8, 3) AuxState in place; the memo row takes its new value."""
    aux[0] += dt * rate.theta
    aux[1] += dt * rate.theta_dot
    aux[2] += dt * rate.alpha
    aux[3] += dt * rate.alpha_dot
    aux[4] += dt * rate.psi
    aux[5] += dt * rate.xi_hat
    aux[6] += dt * rate.nu
    aux[7] = rate.memo


@njit
def unpack_est(x: np.ndarray) -> Estimate:
    return Estimate(x[0:3], x[3:6], x[6:10], x[10:13])


@njit
def unpack_ref(r: np.ndarray) -> Reference:
    return Reference(r[0], r[1], r[2], r[3], r[4])


@njit
def exchange_all(
    law_id: int,
    aux: np.ndarray,
    est: np.ndarray,
    ref: np.ndarray,
    gain_rows: np.ndarray,
    inertia: np.ndarray,
    k_omega_axis: np.ndarray,
    msg_dim: int,
) -> np.ndarray:
    """Every vehicle's published variables, (N, msg_dim)."""
    n = est.shape[0]
    out = np.zeros((n, msg_dim))
    r = unpack_ref(ref)
    for i in range(n):
        g = unpack_gains(gain_rows[i], inertia[i], k_omega_axis[i])
        m = exchange(law_id, unpack_aux(aux[i]), unpack_est(est[i]), r, g)
        out[i, :] = m
    return out


