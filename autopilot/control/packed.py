"""Packed layouts the laws share with the compiled kernels: gains as one float row, the auxiliary
state as an (AUX_ROWS, 3) array, the estimate as the 13-state (see ``autopilot.spec.plant``), the
reference as a (5, 3) array (p_d, v_d and its three derivatives). The unpackers rebuild the typed
NamedTuples inside compiled code; ``exchange_all`` evaluates every vehicle's exchanged variables.
Pure: the runner, the batch kernels and the vehicle process pack the same way.
"""

from __future__ import annotations

import numpy as np

from . import laws as _laws  # _laws.exchange_row: the dispatch of every registered law
from .jit import njit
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
    """A packed (8, 3) AuxState as an AuxState of tuples."""
    return AuxState(_r3(a, 0), _r3(a, 1), _r3(a, 2), _r3(a, 3), _r3(a, 4), _r3(a, 5), _r3(a, 6), _r3(a, 7))


@njit
def _euler_row(aux: np.ndarray, k: int, rate, dt: float) -> None:
    aux[k, 0] += dt * rate[0]
    aux[k, 1] += dt * rate[1]
    aux[k, 2] += dt * rate[2]


@njit
def integrate_aux(aux: np.ndarray, rate: AuxState, dt: float) -> None:
    """Explicit Euler on a packed (8, 3) AuxState in place; the memo row takes its new value."""
    _euler_row(aux, 0, rate.theta, dt)
    _euler_row(aux, 1, rate.theta_dot, dt)
    _euler_row(aux, 2, rate.alpha, dt)
    _euler_row(aux, 3, rate.alpha_dot, dt)
    _euler_row(aux, 4, rate.psi, dt)
    _euler_row(aux, 5, rate.xi_hat, dt)
    _euler_row(aux, 6, rate.nu, dt)
    aux[7, 0] = rate.memo[0]
    aux[7, 1] = rate.memo[1]
    aux[7, 2] = rate.memo[2]


@njit
def _t3(a: np.ndarray, k: int) -> tuple[float, float, float]:
    return (a[k], a[k + 1], a[k + 2])


@njit
def _r3(a: np.ndarray, k: int) -> tuple[float, float, float]:
    return (a[k, 0], a[k, 1], a[k, 2])


@njit
def unpack_est(x: np.ndarray) -> Estimate:
    """The 13-state as an Estimate of tuples (no allocation)."""
    return Estimate(_t3(x, 0), _t3(x, 3), (x[6], x[7], x[8], x[9]), _t3(x, 10))


@njit
def unpack_ref(r: np.ndarray) -> Reference:
    """A (5, 3) reference as a Reference of tuples."""
    return Reference(_r3(r, 0), _r3(r, 1), _r3(r, 2), _r3(r, 3), _r3(r, 4))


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
        m = _laws.exchange_row(law_id, unpack_aux(aux[i]), unpack_est(est[i]), r, g)
        for k in range(msg_dim):
            out[i, k] = m[k]
    return out


