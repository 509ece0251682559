"""Lemma 4.1: extraction round trip, Xi(F) and its exact derivative against numerical derivatives."""

from __future__ import annotations

import numpy as np

from autopilot.control import extraction, quaternion
from autopilot.control.extraction import extraction_margin, thrust_rate_over_mass


# the kernels return tuples (allocation-free); these tests do their arithmetic on arrays
def _arr(f):
    return lambda *a: np.asarray(f(*a))


xi_matrix, xi_matrix_dot = _arr(extraction.xi_matrix), _arr(extraction.xi_matrix_dot)
rot_ned_to_body, t_matrix = _arr(quaternion.rot_ned_to_body), _arr(quaternion.t_matrix)


def extract(f, m, g):
    thrust, q = extraction.extract(f, m, g)
    return thrust, np.asarray(q)

G = 9.8
M = 3.0
E3 = np.array([0.0, 0.0, 1.0])


def _traj(rng):
    """A random smooth F(t) satisfying (4.8): |F| < g."""
    a = rng.uniform(-2, 2, (3, 3))
    w = rng.uniform(0.3, 2.0, (3, 3))
    p = rng.uniform(0, 6.28, (3, 3))

    def f(t):
        return np.sum(a * np.sin(w * t + p), axis=1)

    def fd(t):
        return np.sum(a * w * np.cos(w * t + p), axis=1)

    def fdd(t):
        return np.sum(-a * w * w * np.sin(w * t + p), axis=1)

    return f, fd, fdd


def test_round_trip(rng):
    for _ in range(200):
        f = rng.uniform(-6, 6, 3)
        thrust, qd = extract(f, M, G)
        assert abs(np.linalg.norm(qd) - 1) < 1e-12 and thrust > 0
        np.testing.assert_allclose(G * E3 - thrust / M * rot_ned_to_body(qd).T @ E3, f, atol=1e-11)
        assert qd[2] == 0.0 and qd[3] > 0


def test_forbidden_half_line():
    assert extraction_margin(np.array([0.0, 0.0, G + 1.0]), G) == 0.0
    assert extraction_margin(np.array([0.0, 0.0, G - 1.0]), G) > 0
    assert extraction_margin(np.array([0.1, 0.0, G + 1.0]), G) > 0


def test_xi_against_numerical_attitude_derivative(rng):
    h = 1e-5
    for _ in range(20):
        f, fd, _ = _traj(rng)
        t = rng.uniform(0, 10)
        _, q0 = extract(f(t), M, G)
        _, qp = extract(f(t + h), M, G)
        _, qm = extract(f(t - h), M, G)
        w_num = 4 * t_matrix(q0).T @ ((qp - qm) / (2 * h))  # erratum 1: omega = 4 T^T Q_dot
        np.testing.assert_allclose(xi_matrix(f(t), G) @ fd(t), w_num, atol=1e-7)


def test_xi_dot_and_omega_d_dot(rng):
    h = 1e-5
    for _ in range(20):
        f, fd, fdd = _traj(rng)
        t = rng.uniform(0, 10)
        xi_num = (xi_matrix(f(t + h), G) - xi_matrix(f(t - h), G)) / (2 * h)
        np.testing.assert_allclose(xi_matrix_dot(f(t), fd(t), G), xi_num, atol=1e-7)

        def wd(s, f=f, fd=fd):
            return xi_matrix(f(s), G) @ fd(s)

        wdd_num = (wd(t + h) - wd(t - h)) / (2 * h)
        wdd = xi_matrix_dot(f(t), fd(t), G) @ fd(t) + xi_matrix(f(t), G) @ fdd(t)
        np.testing.assert_allclose(wdd, wdd_num, atol=1e-6)
        # erratum 4: d/dt (T/m) = -(g e3 - F)^T F_dot / |g e3 - F|
        tm = (extract(f(t + h), M, G)[0] - extract(f(t - h), M, G)[0]) / (2 * h) / M
        np.testing.assert_allclose(thrust_rate_over_mass(f(t), fd(t), G), tm, atol=1e-7)
