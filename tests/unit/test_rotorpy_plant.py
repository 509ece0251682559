"""RotorPy's multirotor behind the plant boundary: its frames (ENU/FLU, scalar-last quaternion) and
its rotor order converted once, so that this project's NED/FRD flight software flies it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control.mixer import mix
from autopilot.control.quaternion import quat_from_euler
from autopilot.scenario.physical import RigidBodyParams, initial_state
from sim.plants.rotorpy_plant import RotorPyPlant, state_from_ned, state_to_ned


def test_states_convert_both_ways_and_north_is_rotorpys_plus_y():
    x = np.concatenate([[1.0, 2.0, -3.0], [0.4, -0.5, 0.6], quat_from_euler(0.1, -0.2, 0.7), [0.3, -0.2, 0.1]])
    st = state_from_ned(x, np.zeros(4))
    np.testing.assert_allclose(st["x"], [2.0, 1.0, 3.0])  # ENU
    np.testing.assert_allclose(st["w"], [0.3, 0.2, -0.1])  # FLU
    back = state_to_ned(st)
    np.testing.assert_allclose(back[0:6], x[0:6], atol=1e-12)
    assert abs(abs(float(np.dot(back[6:10], x[6:10]))) - 1.0) < 1e-12  # the same rotation
    # this project's level attitude, nose north, is RotorPy's body x along its world +y (yaw +90 deg)
    level = state_from_ned(initial_state(np.zeros(3)), np.zeros(4))["q"]
    assert math.isclose(2 * math.degrees(math.atan2(level[2], level[3])), 90.0, abs_tol=1e-9)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_the_mixers_torque_turns_rotorpys_body_the_same_way(axis):
    """A torque about FRD axis k through the flight software's quad-X mixer (PX4's rotor order)
    turns RotorPy's Hummingbird about that axis, positively, and nothing else much."""
    plant = RotorPyPlant(initial_state(np.array([0.0, 0.0, -5.0])), ground=False)
    mx = plant.airframe.mixer()
    torque = np.zeros(3)
    torque[axis] = 0.002 if axis == 2 else 0.01
    u, sat = mix(plant.body.mass_kg * plant.body.gravity_m_s2, torque, mx.airframe, mx.inverse, mx.rotor_max_n)
    assert not sat
    for _ in range(25):
        plant.actuate(np.array(u), 0.004)
    rate = plant.x[10:13]
    assert rate[axis] > 0.02 and np.all(np.abs(np.delete(rate, axis)) < 0.05 * rate[axis]), rate
    # hover thrust held: the height stays, the accelerometer reads the thrust (about -g on z)
    assert abs(plant.x[2] + 5.0) < 0.01
    assert plant.sample[15] == pytest.approx(-9.81, abs=0.3)


def test_a_law_for_another_body_is_refused():
    plant = RotorPyPlant(initial_state(np.zeros(3)), ground=True)
    plant.check_body(RigidBodyParams(0.5, np.diag([0.00365, 0.00368, 0.00703])))
    with pytest.raises(ValueError, match="Hummingbird"):
        plant.check_body(RigidBodyParams(3.0, np.diag([0.13, 0.13, 0.04])))
    assert plant.landed == 1 and plant.sample[15] == pytest.approx(-9.81)


def test_a_non_finite_command_is_a_crash_reset_below_the_spawn_point():
    plant = RotorPyPlant(initial_state(np.array([1.0, 2.0, -5.0])))
    plant.actuate(np.full(4, 0.4), 0.004)
    plant.actuate(np.array([0.4, np.nan, 0.4, 0.4]), 0.004)
    assert plant.crashes == 1 and "non-finite" in plant.crash_reason
    assert np.allclose(plant.x, initial_state(np.array([1.0, 2.0, 0.0])), atol=1e-12) and plant.landed
    plant.actuate(np.zeros(4), 0.004)
    assert np.all(np.isfinite(plant.sample)) and plant.crashes == 1
