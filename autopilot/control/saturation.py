"""Bounded saturation chi of (2.33) and its derivatives h of (2.34) and dh/dt.

The document's simulations use sigma = tanh with sigma_b = 1 (Section 5.6); so do we. All
functions act elementwise on (3,) arrays.
"""

from __future__ import annotations

import numpy as np

from .jit import njit

SIGMA_BOUND = 1.0  # sigma_b of property P2 for tanh


@njit
def chi(x: np.ndarray) -> np.ndarray:
    """chi(x) = col[tanh(x_j)]."""
    return np.tanh(x)


@njit
def h_diag(x: np.ndarray) -> np.ndarray:
    """Diagonal of h(x) = diag[d sigma/dx (x_j)] = 1 - tanh^2(x_j)."""
    t = np.tanh(x)
    return 1.0 - t * t


@njit
def h_dot_diag(x: np.ndarray, x_dot: np.ndarray) -> np.ndarray:
    """Diagonal of dh(x(t))/dt = sigma''(x_j) x_dot_j with sigma'' = -2 tanh (1 - tanh^2)."""
    t = np.tanh(x)
    return -2.0 * t * (1.0 - t * t) * x_dot
