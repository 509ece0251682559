"""Bounded saturation chi of (2.33) and its derivatives h of (2.34) and dh/dt.

The document's simulations use sigma = tanh with sigma_b = 1 (Section 5.6); so do we. All
functions act elementwise on 3-vectors (arrays or tuples) and return tuples.
"""

from __future__ import annotations

import math

from .jit import njit

SIGMA_BOUND = 1.0  # sigma_b of property P2 for tanh


@njit
def chi(x) -> tuple[float, float, float]:
    """chi(x) = col[tanh(x_j)]."""
    return (math.tanh(x[0]), math.tanh(x[1]), math.tanh(x[2]))


@njit
def _h(x: float) -> float:
    t = math.tanh(x)
    return 1.0 - t * t


@njit
def h_diag(x) -> tuple[float, float, float]:
    """Diagonal of h(x) = diag[d sigma/dx (x_j)] = 1 - tanh^2(x_j)."""
    return (_h(x[0]), _h(x[1]), _h(x[2]))


@njit
def _h_dot(x: float, x_dot: float) -> float:
    t = math.tanh(x)
    return -2.0 * t * (1.0 - t * t) * x_dot


@njit
def h_dot_diag(x, x_dot) -> tuple[float, float, float]:
    """Diagonal of dh(x(t))/dt = sigma''(x_j) x_dot_j with sigma'' = -2 tanh (1 - tanh^2)."""
    return (_h_dot(x[0], x_dot[0]), _h_dot(x[1], x_dot[1]), _h_dot(x[2], x_dot[2]))
