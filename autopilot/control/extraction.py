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

from .jit import njit

# Below this value of gamma2 = |g e3 - F| + g - mu3 the extraction condition (4.8) is violated
# (gamma2 == 0 exactly on the forbidden half-line F = (0, 0, x >= g)).
GAMMA2_MIN = 1e-9


@njit
def extraction_margin(force_ned, gravity: float) -> float:
    """gamma2 of (4.10): > 0 iff (4.8) holds. Units m/s^2."""
    dx = -force_ned[0]
    dy = -force_ned[1]
    dz = gravity - force_ned[2]
    gamma1 = math.sqrt(dx * dx + dy * dy + dz * dz)
    return gamma1 + dz


@njit
def extract(force_ned, mass_kg: float, gravity: float) -> tuple[float, tuple[float, float, float, float]]:
    """(4.6)-(4.7): thrust_n (N) and the desired attitude quat_xyzw (4 floats).

    Raises nothing: when (4.8) fails the returned thrust is still m |g e3 - F| and the attitude is
    the nearest realisable one (inverted); callers check :func:`extraction_margin` first.
    """
    mu1 = force_ned[0]
    mu2 = force_ned[1]
    mu3 = force_ned[2]
    dz = gravity - mu3
    gamma1 = math.sqrt(mu1 * mu1 + mu2 * mu2 + dz * dz)
    thrust = mass_kg * gamma1
    if gamma1 <= 0.0:
        return thrust, (0.0, 0.0, 0.0, 1.0)
    eta2 = 0.5 + 0.5 * dz / gamma1  # m (g - mu3) / (2T)
    if eta2 < 0.0:
        eta2 = 0.0
    eta = math.sqrt(eta2)
    if eta < 1e-12:  # on the forbidden half-line: any rotation by pi about a horizontal axis
        return thrust, (1.0, 0.0, 0.0, 0.0)
    c = 1.0 / (2.0 * gamma1 * eta)
    return thrust, (c * mu2, -c * mu1, 0.0, eta)


@njit
def xi_matrix(force_ned, gravity: float):
    """Xi(F) of (4.10), a 3x3 tuple matrix, so that omega_d (FRD, rad/s) = Xi(F) F_dot."""
    mu1 = force_ned[0]
    mu2 = force_ned[1]
    dz = gravity - force_ned[2]
    g1 = math.sqrt(mu1 * mu1 + mu2 * mu2 + dz * dz)
    g2 = g1 + dz
    r = 1.0 / (g1 * g1 * g2)
    return ((-mu1 * mu2 * r, (-mu2 * mu2 + g1 * g2) * r, mu2 * g2 * r),
            ((mu1 * mu1 - g1 * g2) * r, mu1 * mu2 * r, -mu1 * g2 * r),
            (mu2 * g1 * r, -mu1 * g1 * r, 0.0))


@njit
def xi_matrix_dot(force_ned, force_dot, gravity: float):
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
    a = 1.0 / d
    b = dd / (d * d)
    # d/dt (N / d) = N_dot / d - N d_dot / d^2
    return ((-(m1d * mu2 + mu1 * m2d) * a + mu1 * mu2 * b,
             (-2.0 * mu2 * m2d + g1d * g2 + g1 * g2d) * a - (-mu2 * mu2 + g1 * g2) * b,
             (m2d * g2 + mu2 * g2d) * a - mu2 * g2 * b),
            ((2.0 * mu1 * m1d - (g1d * g2 + g1 * g2d)) * a - (mu1 * mu1 - g1 * g2) * b,
             (m1d * mu2 + mu1 * m2d) * a - mu1 * mu2 * b,
             -(m1d * g2 + mu1 * g2d) * a + mu1 * g2 * b),
            ((m2d * g1 + mu2 * g1d) * a - mu2 * g1 * b,
             -(m1d * g1 + mu1 * g1d) * a + mu1 * g1 * b,
             0.0))


@njit
def thrust_rate_over_mass(force_ned, force_dot, gravity: float) -> float:
    """d/dt (T/m) = -(g e3 - F).F_dot / |g e3 - F| (1/s * m/s^2); used by erratum 4's term."""
    dx = -force_ned[0]
    dy = -force_ned[1]
    dz = gravity - force_ned[2]
    g1 = math.sqrt(dx * dx + dy * dy + dz * dz)
    return -(dx * force_dot[0] + dy * force_dot[1] + dz * force_dot[2]) / g1
