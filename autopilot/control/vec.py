"""Fixed-size vectors and matrices as tuples: the laws' arithmetic without heap allocation.

A 3-vector is a tuple of three floats, a quaternion a tuple of four (``xyzw``, see
:mod:`.quaternion`), a 3x3 matrix a tuple of three row tuples. Under numba these are values in
registers: the laws written with these helpers run without one allocation (a numpy temporary costs
a heap allocation each, which made a law evaluation some 7 us; the same law on tuples is well
under a microsecond). Every helper also accepts numpy arrays of the right length (it only
indexes), and always returns tuples, so a law takes arrays from a test or tuples from a compiled
kernel with the same source. Pure Python without numba runs the same code, slower.
"""

from __future__ import annotations

import math

from .jit import njit

ZERO3 = (0.0, 0.0, 0.0)
E3 = (0.0, 0.0, 1.0)


@njit
def v3(a) -> tuple[float, float, float]:
    """The first three entries of an array or tuple, as a 3-tuple (floats)."""
    return (float(a[0]), float(a[1]), float(a[2]))


@njit
def row3(a, k: int, col: int) -> tuple[float, float, float]:
    """a[k, col:col+3] of a 2-D array, as a 3-tuple."""
    return (a[k, col], a[k, col + 1], a[k, col + 2])


@njit
def add(a, b) -> tuple[float, float, float]:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit
def sub(a, b) -> tuple[float, float, float]:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit
def neg(a) -> tuple[float, float, float]:
    return (-a[0], -a[1], -a[2])


@njit
def scale(k: float, a) -> tuple[float, float, float]:
    """k a."""
    return (k * a[0], k * a[1], k * a[2])


@njit
def axpy(k: float, a, b) -> tuple[float, float, float]:
    """k a + b."""
    return (k * a[0] + b[0], k * a[1] + b[1], k * a[2] + b[2])


@njit
def mul(a, b) -> tuple[float, float, float]:
    """Elementwise a * b (a diagonal matrix times a vector)."""
    return (a[0] * b[0], a[1] * b[1], a[2] * b[2])


@njit
def dot(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit
def norm(a) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@njit
def cross(a, b) -> tuple[float, float, float]:
    """a x b."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit
def tanh3(a) -> tuple[float, float, float]:
    return (math.tanh(a[0]), math.tanh(a[1]), math.tanh(a[2]))


# ------------------------------------------------------------------------------------ 3x3 matrices
@njit
def mat3(a):
    """A (3, 3) array (or nested tuple) as a tuple of three row tuples."""
    return ((float(a[0][0]), float(a[0][1]), float(a[0][2])),
            (float(a[1][0]), float(a[1][1]), float(a[1][2])),
            (float(a[2][0]), float(a[2][1]), float(a[2][2])))


@njit
def matvec(m, v) -> tuple[float, float, float]:
    """M v."""
    return (m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
            m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2])


@njit
def matTvec(m, v) -> tuple[float, float, float]:  # noqa: N802 (M^T, the document's notation)
    """M^T v."""
    return (m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
            m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
            m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2])


@njit
def transpose(m):
    return ((m[0][0], m[1][0], m[2][0]), (m[0][1], m[1][1], m[2][1]), (m[0][2], m[1][2], m[2][2]))


@njit
def matmul(a, b):
    """A B."""
    bt = transpose(b)
    return ((dot(a[0], bt[0]), dot(a[0], bt[1]), dot(a[0], bt[2])),
            (dot(a[1], bt[0]), dot(a[1], bt[1]), dot(a[1], bt[2])),
            (dot(a[2], bt[0]), dot(a[2], bt[1]), dot(a[2], bt[2])))


@njit
def mat_scale(k: float, m):
    return (scale(k, m[0]), scale(k, m[1]), scale(k, m[2]))


@njit
def mat_sub(a, b):
    return (sub(a[0], b[0]), sub(a[1], b[1]), sub(a[2], b[2]))


@njit
def col_scale(m, d):
    """M diag(d): column j of M times d[j]."""
    return (mul(m[0], d), mul(m[1], d), mul(m[2], d))


@njit
def skew(x):
    """S(x) of (2.5): ``matvec(skew(x), y) == cross(x, y)``."""
    return ((0.0, -x[2], x[1]), (x[2], 0.0, -x[0]), (-x[1], x[0], 0.0))
