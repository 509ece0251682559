"""The inertial estimator (complementary filter of IMU, magnetometer and GNSS fixes): its start from
gravity and the field, its corrections converging, and its tilt holding while the vehicle
accelerates (where taking the accelerometer as gravity is wrong by a/g)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control.estimator import InertialEstimator
from autopilot.control.quaternion import quat_from_euler, quat_mul, rot_ned_to_body
from autopilot.mavlink.hil import EARTH_FIELD_NED_GAUSS

FIELD = np.array(EARTH_FIELD_NED_GAUSS)
G = 9.81
DT = 0.004  # PX4's IMU rate
FIX_EVERY = 50  # 5 Hz


def _r(q) -> np.ndarray:
    return np.array(rot_ned_to_body(q))


def _angle(qa, qb) -> float:
    return 2.0 * math.acos(min(1.0, abs(float(np.dot(qa, qb)))))


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_start_takes_the_attitude_from_gravity_and_the_field(sign):
    q = sign * np.array(quat_from_euler(0.1, -0.2, 2.5))  # either sign: the same rotation
    est = InertialEstimator(tuple(FIELD))
    est.start(_r(q) @ [0.0, 0.0, -G], _r(q) @ FIELD, [1.0, 2.0, -3.0], [0.5, 0.0, 0.0])
    assert _angle(est.sample[6:10], q) < 1e-9
    assert est.sample[9] >= 0.0  # scalar part made non-negative
    np.testing.assert_allclose(est.sample[0:6], [1, 2, -3, 0.5, 0, 0])


def test_attitude_and_bias_errors_converge_at_rest():
    q = np.array(quat_from_euler(0.08, -0.05, math.radians(30)))
    f, mag = _r(q) @ [0.0, 0.0, -G], _r(q) @ FIELD
    est = InertialEstimator(tuple(FIELD))
    est.start(f, mag, [0.0, 0.0, -5.0], [0.0, 0.0, 0.0])
    est.st[0:4] = quat_mul(est.st[0:4], quat_from_euler(0.17, 0.0, 0.35))  # 10 deg roll, 20 deg yaw off
    bias = np.array([0.01, -0.02, 0.015])
    for k in range(int(30 / DT)):
        est.imu(bias, f, mag, DT)
        if k % FIX_EVERY == FIX_EVERY - 1:
            est.fix([0.0, 0.0, -5.0], [0.0, 0.0, 0.0])
        assert np.all(np.isfinite(est.sample))
    assert _angle(est.sample[6:10], q) < math.radians(0.5)
    np.testing.assert_allclose(est.st[4:7], bias, atol=2e-3)
    np.testing.assert_allclose(est.sample[10:13], 0.0, atol=2e-3)  # the gyro as the law gets it
    np.testing.assert_allclose(est.sample[0:6], [0, 0, -5, 0, 0, 0], atol=0.01)


def test_tilt_holds_while_accelerating():
    """A vehicle tilting 17 deg back and forth (accelerating at up to 3 m/s^2), fixes quantised as
    HIL_GPS carries them (1 cm, 1 cm/s): the estimate stays within a degree of the truth, where the
    accelerometer taken as gravity would be off by the tilt itself."""

    def att(t):
        return 0.3 * math.sin(0.8 * t), 0.0, 0.2 * t

    def thrust(t):
        return np.array([0.0, 0.0, -G / math.cos(att(t)[0])])  # the height held

    def rate(t, h=1e-6):
        r0, r1 = _r(quat_from_euler(*att(t))).T, _r(quat_from_euler(*att(t + h))).T
        w = r0.T @ (r1 - r0) / h
        return np.array([w[2, 1], w[0, 2], w[1, 0]])

    p, v, t = np.zeros(3), np.zeros(3), 0.0
    q = np.array(quat_from_euler(*att(0.0)))
    est = InertialEstimator(tuple(FIELD))
    est.start(thrust(0.0), _r(q) @ FIELD, p, v)
    worst = 0.0
    sub = 8
    for k in range(int(30 / DT)):
        for _ in range(sub):  # the truth on a finer step
            qs = np.array(quat_from_euler(*att(t)))
            a = _r(qs).T @ thrust(t) + [0.0, 0.0, G]
            p, v, t = p + v * DT / sub + 0.5 * a * (DT / sub) ** 2, v + a * DT / sub, t + DT / sub
        q = np.array(quat_from_euler(*att(t)))
        est.imu(rate(t), thrust(t), _r(q) @ FIELD, DT)
        if k % FIX_EVERY == FIX_EVERY - 1:
            est.fix(np.round(p, 2), np.round(v, 2))
        if t > 2.0:
            worst = max(worst, _angle(est.sample[6:10], q))
    assert worst < math.radians(1.0), math.degrees(worst)
    assert np.linalg.norm(est.sample[0:3] - p) < 0.05 and np.linalg.norm(est.sample[3:6] - v) < 0.05


def test_the_barometer_holds_the_height_when_fixes_stop():
    est = InertialEstimator(tuple(FIELD))
    f, mag = np.array([0.0, 0.0, -G]), FIELD
    est.start(f, mag, [0.0, 0.0, -10.0], [0.0, 0.0, 0.0])
    est.st[9] = -10.5  # the height off by 0.5 m (a hypothetical drift)
    for _ in range(int(5 / DT)):
        est.imu(np.zeros(3), f, mag, DT)
        est.baro(-10.0)
    assert abs(est.sample[2] + 10.0) < 0.05
