"""Quaternion conventions of Section 2.2 against scipy's Hamilton rotations, and Property 2.1."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from autopilot.control import extraction, quaternion
from autopilot.control.quaternion import (
    euler_from_quat,
    quat_from_euler,
    wxyz_to_xyzw,
    xyzw_to_wxyz,
)
from autopilot.scenario.physical import initial_state
from sim.physics.rigid_body import rk4_steps, state_derivative
from tests.conftest import random_quat


# the kernels return tuples (allocation-free); these tests do their arithmetic on arrays
def _arr(f):
    return lambda *a: np.asarray(f(*a))


q_bar, quat_inv, quat_mul = _arr(quaternion.q_bar), _arr(quaternion.quat_inv), _arr(quaternion.quat_mul)
rot_ned_to_body, skew, t_matrix = _arr(quaternion.rot_ned_to_body), _arr(quaternion.skew), _arr(quaternion.t_matrix)


def extract(f, m, g):
    thrust, q = extraction.extract(f, m, g)
    return thrust, np.asarray(q)


def test_rotation_is_transpose_of_hamilton_body_to_ned(rng):
    for _ in range(50):
        q = random_quat(rng)
        # scipy stores (x, y, z, w) and as_matrix() is the body-to-world (active) matrix
        np.testing.assert_allclose(rot_ned_to_body(q), Rotation.from_quat(q).as_matrix().T, atol=1e-12)


def test_product_is_hamilton_composition(rng):
    for _ in range(50):
        a, b = random_quat(rng), random_quat(rng)
        expect = (Rotation.from_quat(a) * Rotation.from_quat(b)).as_quat()
        got = quat_mul(a, b)
        assert min(np.linalg.norm(got - expect), np.linalg.norm(got + expect)) < 1e-12
        # (2.17): R(Q~) = R(Q) R(Q_d)^T for Q~ = Q_d^-1 (.) Q
        np.testing.assert_allclose(rot_ned_to_body(quat_mul(quat_inv(b), a)),
                                   rot_ned_to_body(a) @ rot_ned_to_body(b).T, atol=1e-12)


def test_t_matrix_erratum_1_and_kinematics(rng):
    for _ in range(20):
        q = random_quat(rng)
        t = t_matrix(q)
        np.testing.assert_allclose(t.T @ t, 0.25 * np.eye(3), atol=1e-12)  # not I_3 as (2.10) says
        w = rng.standard_normal(3)
        h = 1e-6
        qd = t @ w
        r_dot = (rot_ned_to_body(q + h * qd) - rot_ned_to_body(q - h * qd)) / (2 * h)
        np.testing.assert_allclose(r_dot, -skew(w) @ rot_ned_to_body(q), atol=1e-7)  # (2.8)
        np.testing.assert_allclose(4 * t.T @ qd, w, atol=1e-12)  # omega = 4 T^T Q_dot


def test_property_2_1(rng):
    e3 = np.array([0.0, 0.0, 1.0])
    for _ in range(100):
        q, qd = random_quat(rng), random_quat(rng)
        err = quat_mul(quat_inv(qd), q)
        lhs = (rot_ned_to_body(q).T - rot_ned_to_body(qd).T) @ e3
        rhs = 2 * rot_ned_to_body(q).T @ skew(q_bar(err)) @ err[:3]
        np.testing.assert_allclose(lhs, rhs, atol=1e-12)


def test_order_conversions_round_trip(rng):
    q = random_quat(rng)
    np.testing.assert_allclose(wxyz_to_xyzw(xyzw_to_wxyz(q)), q)
    assert xyzw_to_wxyz(q)[0] == q[3]
    for _ in range(20):
        rpy = rng.uniform([-3, -1.5, -3], [3, 1.5, 3])
        np.testing.assert_allclose(euler_from_quat(quat_from_euler(*rpy)), rpy, atol=1e-9)


def test_accelerating_north_pitches_nose_down():
    """F = (a, 0, 0): the extracted attitude tilts thrust north, which MAVLink reports as pitch < 0."""
    m, g, a = 3.0, 9.8, 2.0
    thrust, qd = extract(np.array([a, 0.0, 0.0]), m, g)
    roll, pitch, yaw = euler_from_quat(qd)
    assert pitch < -0.1 and abs(roll) < 1e-12 and abs(yaw) < 1e-12
    np.testing.assert_allclose(pitch, -np.arctan2(a, g), atol=1e-12)
    # and the physics, flown with that attitude and thrust, accelerates north, no vertical motion
    x = initial_state(np.zeros(3), quat_xyzw=qd)
    dx = state_derivative(x, thrust, np.zeros(3), np.zeros(3), m, np.diag([0.13, 0.13, 0.04]),
                          np.diag(1 / np.array([0.13, 0.13, 0.04])), g)
    np.testing.assert_allclose(dx[3:6], [a, 0, 0], atol=1e-12)
    x1 = rk4_steps(x, 0.001, 1000, thrust, np.zeros(3), np.zeros(3), m, np.diag([0.13, 0.13, 0.04]),
                   np.diag(1 / np.array([0.13, 0.13, 0.04])), g)
    np.testing.assert_allclose(x1[0:3], [0.5 * a, 0, 0], atol=1e-9)
