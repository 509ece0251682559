"""The manual modes (autopilot/flight/manual.py): PX4's stick functions, and each mode flown in closed
loop on the simulated plant: centred sticks hold, full stick gives the mode's limit, the sticks'
loss gives NAV_RCL_ACT."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control.quaternion import euler_from_quat
from autopilot.flight.manual import Sticks, deadzone, expo, sticks_from_manual_control, superexpo, throttle_curve
from autopilot.flight.modes import Mode
from autopilot.flight.params import ParamStore


def test_manual_control_axes_as_px4_reads_them():
    s = sticks_from_manual_control(500, -1000, 750, 2000, 3.0)
    assert (s.pitch, s.roll, s.throttle, s.yaw, s.t_s) == (0.5, -1.0, 0.5, 0.0, 3.0)  # yaw out of range: centred
    assert sticks_from_manual_control(0, 0, 0, 0, 0).throttle == -1.0
    assert sticks_from_manual_control(0, 0, -200, 0, 0).throttle == 0.0  # negative z: PX4 ignores it


def test_stick_functions_are_px4s():
    assert deadzone(0.05, 0.1) == 0.0 and deadzone(1.0, 0.1) == 1.0 and deadzone(-0.55, 0.1) == pytest.approx(-0.5)
    assert expo(0.5, 0.6) == pytest.approx(0.4 * 0.5 + 0.6 * 0.125) and expo(1.0, 0.6) == 1.0
    assert superexpo(0.5, 0.0, 0.0) == 0.5 and superexpo(1.0, 0.3, 0.5) == pytest.approx(1.0)
    assert superexpo(0.5, 0.0, 0.5) == pytest.approx(0.5 * 0.5 / 0.75)
    p = ParamStore(None).values
    assert throttle_curve(-1.0, p) == pytest.approx(0.08) and throttle_curve(0.0, p) == pytest.approx(0.5)
    assert throttle_curve(1.0, p) == pytest.approx(1.0) and throttle_curve(-0.5, p) == pytest.approx(0.29)


def _sticks(v, pitch=0.0, roll=0.0, throttle=0.0, yaw=0.0):
    v.commander.manual.sticks = Sticks(pitch, roll, throttle, yaw, v.sim_t)


def _run(v, seconds, **sticks):
    """``seconds`` of flight with the sticks held (resent every 10 ms, a joystick's stream)."""
    for _ in range(int(round(seconds / 0.01))):
        _sticks(v, **sticks)
        v.control_batch(5)


def _hover_in(v, mode):
    assert v.commander.arm()[0] and v.commander.takeoff(5.0)[0]
    for _ in range(800):
        v.control_batch(5)
    _sticks(v)
    ok, text = v.commander.request_mode(mode)
    assert ok, text
    assert v.modes.mode == mode


def test_a_manual_mode_needs_the_sticks(make_vehicle):
    v = make_vehicle(SIM_NOISE=0)
    assert v.commander.arm()[0] and v.commander.takeoff(5.0)[0]
    ok, text = v.commander.request_mode(Mode.POSCTL)
    assert not ok and "no manual control" in text


@pytest.mark.parametrize("mode", [Mode.POSCTL, Mode.ALTCTL])
def test_centred_sticks_hold_position_and_altitude(make_vehicle, mode):
    v = make_vehicle(SIM_NOISE=0)
    _hover_in(v, mode)
    start = v.x[0:3].copy()
    _run(v, 5.0)
    assert abs(v.x[2] - start[2]) < 0.05 and np.linalg.norm(v.x[3:6]) < 0.05
    if mode == Mode.POSCTL:
        assert np.linalg.norm(v.x[0:2] - start[0:2]) < 0.1


def test_position_full_stick_flies_mpc_vel_manual_ahead_and_climbs_at_mpc_z_vel_max_up(make_vehicle):
    v = make_vehicle(SIM_NOISE=0)
    _hover_in(v, Mode.POSCTL)
    _run(v, 12.0, pitch=1.0)  # ramped at MPC_ACC_HOR; the drag's share is integrated (MPC_XY_VEL_I_ACC 0.4: slow)
    assert v.x[3] == pytest.approx(5.0, abs=0.1) and abs(v.x[4]) < 0.1  # heading north: ahead is north
    _run(v, 4.0, throttle=1.0)
    assert -v.x[5] == pytest.approx(2.0, abs=0.1)
    _run(v, 6.0)  # released: brakes and holds
    assert np.linalg.norm(v.x[3:6]) < 0.05


def test_altitude_full_roll_tilts_to_mpc_man_tilt_max(make_vehicle):
    v = make_vehicle(SIM_NOISE=0)
    _hover_in(v, Mode.ALTCTL)
    z = v.x[2]
    _run(v, 1.0, roll=1.0)
    roll = math.degrees(euler_from_quat(v.x[6:10])[0])
    assert roll == pytest.approx(35.0, abs=1.0) and abs(v.x[2] - z) < 0.2


@pytest.mark.parametrize("mode", [Mode.STABILIZED, Mode.MANUAL])
def test_stabilized_full_roll_is_the_tilt_limit_and_centred_yaw_holds_the_heading(make_vehicle, mode):
    v = make_vehicle(SIM_NOISE=0)
    _hover_in(v, mode)
    _run(v, 0.5, roll=1.0)
    roll, _, yaw = euler_from_quat(v.x[6:10])
    assert math.degrees(roll) == pytest.approx(35.0, abs=1.0)
    _run(v, 2.0, yaw=1.0)
    assert math.degrees(v.x[12]) == pytest.approx(150.0, abs=5.0)  # MPC_MAN_Y_MAX
    _run(v, 1.0)
    yaw0 = euler_from_quat(v.x[6:10])[2]
    _run(v, 1.0)
    assert abs(euler_from_quat(v.x[6:10])[2] - yaw0) < 0.01


def test_acro_full_stick_is_mc_acro_r_max(make_vehicle):
    v = make_vehicle(SIM_NOISE=0)
    _hover_in(v, Mode.ACRO)
    _run(v, 0.3, roll=1.0)
    assert math.degrees(v.x[10]) == pytest.approx(100.0, abs=2.0)
    _run(v, 0.3, pitch=1.0)  # forward: nose down
    assert math.degrees(v.x[11]) == pytest.approx(-100.0, abs=2.0)


def test_the_sticks_lost_give_nav_rcl_act(make_vehicle):
    v = make_vehicle(SIM_NOISE=0)
    _hover_in(v, Mode.POSCTL)
    t_last = v.sim_t
    while v.modes.mode == Mode.POSCTL and v.sim_t < t_last + 2:
        v.control_batch(5)
    assert v.modes.mode == Mode.RTL and 0.5 < v.sim_t - t_last < 0.65  # NAV_RCL_ACT 2: Return
    assert any("manual control lost" in t for _, t in v.statustexts)


def test_manual_takeoff_and_landing_from_the_sticks(make_vehicle):
    v = make_vehicle(SIM_NOISE=0, COM_DISARM_LAND=1.0)
    _sticks(v, throttle=-1.0)
    assert v.commander.request_mode(Mode.POSCTL)[0] and v.commander.arm()[0]
    _run(v, 1.0, throttle=-1.0)
    assert v.modes.landed and v.x[2] > -0.05  # armed on the ground with the stick down: stays
    _run(v, 3.0, throttle=1.0)
    assert not v.modes.landed and v.x[2] < -3.0
    _run(v, 10.0, throttle=-1.0)  # full down: MPC_Z_VEL_MAX_DN to the ground, landed, disarmed
    assert v.modes.landed and not v.modes.armed and v.modes.mode == Mode.POSCTL
