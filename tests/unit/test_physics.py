"""Rigid-body physics (2.9)-(2.12) with RK4, and the realism layers: rotors, ground, wind, noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control import mixer
from autopilot.control.quaternion import rot_ned_to_body
from autopilot.scenario.physical import QuadXParams, RigidBodyParams, SensorNoiseParams, WindParams, initial_state
from sim.physics.motors import motors_update
from sim.physics.rigid_body import rk4_steps
from sim.physics.vtol import sense
from sim.physics.world import Sensors, Wind, ground_contact

RB = RigidBodyParams()
Z3 = np.zeros(3)


def _fly(x, dt, n, thrust=0.0, torque=Z3, f_ext=Z3):
    return rk4_steps(x, dt, n, thrust, torque, f_ext, RB.mass_kg, RB.inertia_kg_m2, RB.inertia_inv, RB.gravity_m_s2)


def test_hover_and_free_fall():
    x = initial_state(np.array([0.0, 0.0, -10.0]))
    np.testing.assert_allclose(_fly(x, 0.001, 1000, RB.mass_kg * RB.gravity_m_s2), x, atol=1e-12)
    fall = _fly(x, 0.001, 1000)
    assert fall[2] == pytest.approx(-10.0 + 0.5 * 9.8, abs=1e-9) and fall[5] == pytest.approx(9.8, abs=1e-9)


def test_deterministic_bitwise(rng):
    q = rng.standard_normal(4)
    x = initial_state(rng.standard_normal(3), rng.standard_normal(3), q / np.linalg.norm(q), rng.standard_normal(3))
    a = _fly(x, 0.001, 500, 25.0, np.array([0.1, -0.2, 0.05]))
    b = _fly(x, 0.001, 500, 25.0, np.array([0.1, -0.2, 0.05]))
    assert np.array_equal(a, b)


def test_torque_free_rotation_conserves_energy_and_momentum():
    j = np.diag([0.13, 0.2, 0.04])
    rb = RigidBodyParams(3.0, j)
    x = initial_state(Z3, rate_frd_rad_s=np.array([1.0, 0.2, 3.0]))

    def invariants(s):
        w = s[10:13]
        h_world = np.asarray(rot_ned_to_body(s[6:10])).T @ (j @ w)
        return 0.5 * w @ j @ w, h_world

    e0, h0 = invariants(x)
    x1 = rk4_steps(x, 0.001, 10000, 0.0, Z3, Z3, rb.mass_kg, rb.inertia_kg_m2, rb.inertia_inv, rb.gravity_m_s2)
    e1, h1 = invariants(x1)
    assert abs(e1 - e0) < 1e-9 and np.linalg.norm(h1 - h0) < 1e-9
    assert abs(np.linalg.norm(x1[6:10]) - 1) < 1e-14


def test_rk4_is_fourth_order():
    x = initial_state(Z3, rate_frd_rad_s=np.array([2.0, -1.0, 4.0]))
    torque = np.array([0.3, -0.1, 0.05])
    ref = _fly(x, 1e-4, 10000, 20.0, torque)
    errs = [np.linalg.norm(_fly(x, dt, int(round(1.0 / dt)), 20.0, torque) - ref) for dt in (0.02, 0.01)]
    assert 12 < errs[0] / errs[1] < 20  # 2^4 = 16


def rotor_step(f, thrust_n, torque, a, p: QuadXParams, lag):
    """The flight software's quad-X mixer, then the simulator's motors for one step: (rotor thrusts
    (4,) N, applied T, applied torque (3,), mixer saturation)."""
    mx = mixer.quad_x(p.arm_m, p.yaw_moment_per_thrust_m, p.max_thrust_per_rotor_n)
    u, sat = mixer.mix(thrust_n, (torque[0], torque[1], torque[2]), mx.airframe, mx.inverse, mx.rotor_max_n)
    assert all(0.0 <= ui <= 1.0 for ui in u)
    f = np.array(f, float)
    t, g = motors_update(f, u, a, p.max_thrust_per_rotor_n, lag)
    return f, t, np.array(g), sat


def test_the_ideal_mixer_passes_the_wrench_through_bit_for_bit():
    mx = mixer.ideal()
    w = (23.456789, 0.1234567, -3.3e-5, 7.0)
    u, sat = mixer.mix(w[0], w[1:], mx.airframe, mx.inverse, mx.rotor_max_n)
    assert u == w and not sat
    u, sat = mixer.mix(-5.0, (1e6, 0.0, 0.0), mx.airframe, mx.inverse, mx.rotor_max_n)
    assert u == (-5.0, 1e6, 0.0, 0.0) and not sat  # no limit on an ideal actuator


def test_quad_x_allocation_and_limits():
    p = QuadXParams()
    a = p.allocation()
    hover = np.full(4, RB.mass_kg * RB.gravity_m_s2 / 4)
    f, t, g, sat = rotor_step(hover, 29.4, np.array([0.2, -0.1, 0.01]), a, p, 0.0)
    assert t == pytest.approx(29.4) and np.allclose(g, [0.2, -0.1, 0.01]) and not sat
    # positive roll torque (right wing down) comes from the left rotors (2 rear-left, 3 front-left)
    assert f[1] > f[0] and f[2] > f[3]
    f, t, g, sat = rotor_step(hover, 100.0, Z3, a, p, 0.0)
    assert sat and t == pytest.approx(4 * p.max_thrust_per_rotor_n)
    f, t, g, sat = rotor_step(hover, 0.0, np.array([5.0, 0, 0]), a, p, 0.0)
    assert sat and np.all(f >= 0)


def test_motor_lag_is_first_order():
    p = QuadXParams(motor_time_constant_s=0.02)
    a = p.allocation()
    lag = math.exp(-0.001 / p.motor_time_constant_s)
    f = np.zeros(4)
    for _ in range(20):  # one time constant
        f, t, _, _ = rotor_step(f, 20.0, Z3, a, p, lag)
    assert t == pytest.approx(20.0 * (1 - math.exp(-1)), rel=1e-9)


def test_the_accelerometer_reads_the_specific_force():
    # level hover: thrust m g up the body; 30 deg of roll: the same thrust, a body reading of -T/m on z
    # whatever the attitude (no drag); on the ground, the support: g up in the body frame
    m_kg, g = RB.mass_kg, RB.gravity_m_s2
    r = np.zeros(12)
    scales = np.zeros(4)
    x = initial_state(np.array([0.0, 0.0, -5.0]))
    s = sense(x, r, scales, Z3, m_kg * g, Z3, m_kg, g, 0)
    assert np.allclose(s[13:16], [0.0, 0.0, -g]) and np.array_equal(s[0:13], x)
    roll = 0.5236
    xr = x.copy()
    xr[6:10] = [math.sin(roll / 2), 0.0, 0.0, math.cos(roll / 2)]
    s = sense(xr, r, scales, Z3, 20.0, np.array([0.0, 3.0, 0.0]), m_kg, g, 0)
    f_body = rot_ned_to_body(xr[6:10])
    expect = np.array(f_body) @ np.array([0.0, 3.0, 0.0]) / m_kg + [0.0, 0.0, -20.0 / m_kg]
    assert np.allclose(s[13:16], expect)
    s = sense(xr, r, scales, Z3, 0.0, Z3, m_kg, g, 1)
    assert np.allclose(s[13:16], np.array(f_body) @ [0.0, 0.0, -g])


def test_ground_plane():
    x = initial_state(np.array([0.0, 0.0, -1.0]))
    weight = RB.mass_kg * RB.gravity_m_s2
    landed = 0
    for _ in range(2000):
        x = _fly(x, 0.001, 1)
        x, landed = ground_contact(x, 0.0, 0.0, weight)
        assert x[2] <= 0.0
    assert landed == 1 and np.all(x[3:6] == 0)
    # full thrust lifts it off again
    for _ in range(100):
        x = _fly(x, 0.001, 1, 2 * weight)
        x, landed = ground_contact(x, 0.0, 2 * weight, weight)
    assert landed == 0 and x[2] < 0
    # a tilted landed vehicle is levelled with its yaw kept
    q = np.array([0.1, 0.05, math.sin(0.4), math.cos(0.4)])
    x = initial_state(np.zeros(3), quat_xyzw=q / np.linalg.norm(q))
    x, landed = ground_contact(x, 0.0, 0.0, weight)
    assert landed and x[6] == 0 and x[7] == 0 and x[8] > 0


def test_wind_and_noise_are_seeded():
    wp = WindParams(mean_ned_m_s=np.array([3.0, 0, 0]), gust_sigma_m_s=1.0, gust_time_s=1.0, drag_n_per_m_s=0.5)
    w1 = Wind(wp, np.random.default_rng(7))
    w2 = Wind(wp, np.random.default_rng(7))
    s1 = np.array([w1.step(0.01) for _ in range(20000)])
    s2 = np.array([w2.step(0.01) for _ in range(20000)])
    assert np.array_equal(s1, s2)
    np.testing.assert_allclose(s1.mean(axis=0), [3.0, 0, 0], atol=0.3)
    np.testing.assert_allclose(s1.std(axis=0), 1.0, rtol=0.25)
    np.testing.assert_allclose(w1.drag_force_ned_n(np.zeros(3), np.array([3.0, 0, 0])), [1.5, 0, 0])
    sp = SensorNoiseParams(pos_m=0.1, vel_m_s=0.05, att_rad=0.01, rate_rad_s=0.002)
    x = initial_state(np.array([1.0, 2, 3]))
    meas = np.array([Sensors(sp, np.random.default_rng(k)).measure(x) for k in range(2000)])
    np.testing.assert_allclose(meas[:, 0:3].std(axis=0), 0.1, rtol=0.1)
    np.testing.assert_allclose(np.linalg.norm(meas[:, 6:10], axis=1), 1.0, atol=1e-12)
    assert Sensors(SensorNoiseParams(), np.random.default_rng(0)).measure(x) is x  # off: untouched
    with pytest.raises(ValueError):
        SensorNoiseParams(pos_m=-1)


def test_estimator_errors_are_correlated_and_gyro_noise_white():
    sp = SensorNoiseParams(pos_m=0.01, att_rad=0.001, rate_rad_s=0.002, corr_time_s=0.2)
    s = Sensors(sp, np.random.default_rng(4))
    w = np.concatenate([s.draw(50, 0.001) for _ in range(2000)])  # 100 s at 1 kHz, in batches
    assert np.allclose(w.std(axis=0), 1.0, atol=0.1)
    lag = 200  # 0.2 s: the correlation is exp(-1) for the estimator channels, none for the gyro

    def corr(c):
        return np.corrcoef(w[:-lag, c], w[lag:, c])[0, 1]

    assert corr(0) == pytest.approx(np.exp(-1), abs=0.12) and corr(6) == pytest.approx(np.exp(-1), abs=0.12)
    assert abs(corr(9)) < 0.05 and abs(np.corrcoef(w[:-1, 9], w[1:, 9])[0, 1]) < 0.05
    assert not Sensors(SensorNoiseParams(), np.random.default_rng(0)).draw(3, 0.001).any()
