"""Thrust and desired-attitude extraction, Lemma 4.1, equations (4.5)-(4.10).

Given the intermediary force ``F = (mu1, mu2, mu3)`` (NED, m/s^2) that must satisfy
``F = g e3 - (T/m) R(Q_d)^T e3``, Lemma 4.1 returns the thrust magnitude (4.6) and the desired
attitude (4.7) (zero yaw rate about the thrust axis by construction), provided the extraction
condition (4.8) ``F != (0, 0, x), x >= g`` holds. The desired body rate is ``omega_d = Xi(F) F_dot``
(4.9)-(4.10) and its derivative ``omega_d_dot = Xi_dot(F, F_dot) F_dot + Xi(F) F_ddot`` (4.17); here
``Xi_dot`` is the exact time derivative of (4.10), obtained by the product rule on its closed form,
never by numerical differentiation.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import njit

# Below this value of gamma2 = |g e3 - F| + g - mu3 the extraction condition (4.8) is violated
# (gamma2 == 0 exactly on the forbidden half-line F = (0, 0, x >= g)).
GAMMA2_MIN = 1e-9


@njit
def extraction_margin(force_ned: np.ndarray, gravity: float) -> float:
    """gamma2 of (4.10): > 0 iff (4.8) holds. Units m/s^2."""
    dx = -force_ned[0]
    dy = -force_ned[1]
    dz = gravity - force_ned[2]
    gamma1 = math.sqrt(dx * dx + dy * dy + dz * dz)
    return gamma1 + dz


@njit
def extract(force_ned: np.ndarray, mass_kg: float, gravity: float) -> tuple[float, np.ndarray]:
    """(4.6)-(4.7): thrust_n (N) and the desired attitude quat_xyzw.

    Raises nothing: when (4.8) fails the returned thrust is still m |g e3 - F| and the attitude is
    the nearest realisable one (inverted); callers check :func:`extraction_margin` first.
    """
    mu1 = force_ned[0]
    mu2 = force_ned[1]
    mu3 = force_ned[2]
    dz = gravity - mu3
    gamma1 = math.sqrt(mu1 * mu1 + mu2 * mu2 + dz * dz)
    thrust = mass_kg * gamma1
    quat = np.zeros(4)
    if gamma1 <= 0.0:
        quat[3] = 1.0
        return thrust, quat
    eta2 = 0.5 + 0.5 * dz / gamma1  # m (g - mu3) / (2T)
    if eta2 < 0.0:
        eta2 = 0.0
    eta = math.sqrt(eta2)
    if eta < 1e-12:  # on the forbidden half-line: any rotation by pi about a horizontal axis
        quat[0] = 1.0
        return thrust, quat
    c = 1.0 / (2.0 * gamma1 * eta)
    quat[0] = c * mu2
    quat[1] = -c * mu1
    quat[2] = 0.0
    quat[3] = eta
    return thrust, quat


@njit
def xi_matrix(force_ned: np.ndarray, gravity: float) -> np.ndarray:
    """Xi(F) of (4.10), (3, 3), so that omega_d (FRD, rad/s) = Xi(F) @ F_dot."""
    mu1 = force_ned[0]
    mu2 = force_ned[1]
    dz = gravity - force_ned[2]
    g1 = math.sqrt(mu1 * mu1 + mu2 * mu2 + dz * dz)
    g2 = g1 + dz
    d = g1 * g1 * g2
    xi = np.empty((3, 3))
    xi[0, 0] = -mu1 * mu2
    xi[0, 1] = -mu2 * mu2 + g1 * g2
    xi[0, 2] = mu2 * g2
    xi[1, 0] = mu1 * mu1 - g1 * g2
    xi[1, 1] = mu1 * mu2
    xi[1, 2] = -mu1 * g2
    xi[2, 0] = mu2 * g1
    xi[2, 1] = -mu1 * g1
    xi[2, 2] = 0.0
    return xi / d


@njit
def xi_matrix_dot(force_ned: np.ndarray, force_dot: np.ndarray, gravity: float) -> np.ndarray:
    """d/dt Xi(F(t)) given F and F_dot: the matrix Xi-bar(F, F_dot) of (4.17)."""
    mu1 = force_ned[0]
    mu2 = force_ned[1]
    dz = gravity - force_ned[2]
    m1d = force_dot[0]
    m2d = force_dot[1]
    m3d = force_dot[2]
    g1 = math.sqrt(mu1 * mu1 + mu2 * mu2 + dz * dz)
    g2 = g1 + dz
    # gamma1 = |g e3 - F|  ->  gamma1_dot = -(g e3 - F).F_dot / gamma1
    g1d = (mu1 * m1d + mu2 * m2d - dz * m3d) / g1
    g2d = g1d - m3d
    d = g1 * g1 * g2
    dd = 2.0 * g1 * g1d * g2 + g1 * g1 * g2d
    n = np.empty((3, 3))
    n[0, 0] = -mu1 * mu2
    n[0, 1] = -mu2 * mu2 + g1 * g2
    n[0, 2] = mu2 * g2
    n[1, 0] = mu1 * mu1 - g1 * g2
    n[1, 1] = mu1 * mu2
    n[1, 2] = -mu1 * g2
    n[2, 0] = mu2 * g1
    n[2, 1] = -mu1 * g1
    n[2, 2] = 0.0
    nd = np.empty((3, 3))
    nd[0, 0] = -(m1d * mu2 + mu1 * m2d)
    nd[0, 1] = -2.0 * mu2 * m2d + g1d * g2 + g1 * g2d
    nd[0, 2] = m2d * g2 + mu2 * g2d
    nd[1, 0] = 2.0 * mu1 * m1d - (g1d * g2 + g1 * g2d)
    nd[1, 1] = m1d * mu2 + mu1 * m2d
    nd[1, 2] = -(m1d * g2 + mu1 * g2d)
    nd[2, 0] = m2d * g1 + mu2 * g1d
    nd[2, 1] = -(m1d * g1 + mu1 * g1d)
    nd[2, 2] = 0.0
    return nd / d - n * (dd / (d * d))


@njit
def thrust_rate_over_mass(force_ned: np.ndarray, force_dot: np.ndarray, gravity: float) -> float:
    """d/dt (T/m) = -(g e3 - F).F_dot / |g e3 - F| (1/s * m/s^2); used by erratum 4's term."""
    dx = -force_ned[0]
    dy = -force_ned[1]
    dz = gravity - force_ned[2]
    g1 = math.sqrt(dx * dx + dy * dy + dz * dz)
    return -(dx * force_dot[0] + dy * force_dot[1] + dz * force_dot[2]) / g1
