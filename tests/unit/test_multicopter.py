"""PX4's multicopter cascade (autopilot/control/multicopter.py), its offboard decoders
(autopilot/mavlink/offboard.py), and the vehicle flying each control level in closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control import multicopter as mc
from autopilot.control.quaternion import euler_from_quat, quat_from_euler, rot_ned_to_body
from autopilot.dialect import vtol_formation as m
from autopilot.flight.modes import Mode
from autopilot.flight.params import ParamStore
from autopilot.mavlink import offboard
from autopilot.mavlink.geodesy import Home

GAINS = mc.pack_mc_gains(ParamStore(None).values)
G = 9.81


def _body_z(q) -> np.ndarray:
    return np.array(rot_ned_to_body(tuple(q)))[2]


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5, math.pi])
@pytest.mark.parametrize("tilt", [(0.0, 0.0), (0.3, -0.2), (-0.6, 0.5)])
def test_bodyz_to_attitude_has_that_body_z_and_heading(yaw, tilt):
    bz = np.array([math.sin(tilt[0]), math.sin(tilt[1]), 1.0])
    bz /= np.linalg.norm(bz)
    q = np.array(mc.bodyz_to_attitude(tuple(bz), yaw))
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(_body_z(q), bz, atol=1e-12)
    # the heading: the nose's horizontal direction (PX4's y_C construction keeps the body x axis in
    # the vertical plane of the heading)
    nose = np.array(rot_ned_to_body(tuple(q)))[0]
    assert math.atan2(nose[1], nose[0]) == pytest.approx(math.atan2(math.sin(yaw), math.cos(yaw)), abs=1e-9)


def test_hover_acceleration_gives_the_weight_level_at_the_heading():
    thrust, q, sat = mc.acceleration_to_thrust((0.0, 0.0, 0.0), 0.4, 3.0, G, GAINS)
    assert thrust == pytest.approx(3.0 * G) and not sat
    roll, pitch, yaw = euler_from_quat(np.array(q))
    assert abs(roll) < 1e-12 and abs(pitch) < 1e-12 and yaw == pytest.approx(0.4)


def test_forward_acceleration_pitches_nose_down_and_keeps_the_weight():
    thrust, q, _ = mc.acceleration_to_thrust((1.0, 0.0, 0.0), 0.0, 3.0, G, GAINS)
    roll, pitch, _ = euler_from_quat(np.array(q))
    assert pitch == pytest.approx(-math.atan2(1.0, G), abs=1e-12) and abs(roll) < 1e-12
    thrust_ned = -thrust * _body_z(q)
    np.testing.assert_allclose(thrust_ned / 3.0 + [0, 0, G], [1.0, 0.0, 0.0], atol=1e-9)


def test_the_tilt_is_limited_and_the_vertical_thrust_kept():
    thrust, q, _ = mc.acceleration_to_thrust((30.0, -30.0, 0.0), 0.0, 3.0, G, GAINS)
    bz = _body_z(q)
    assert math.degrees(math.acos(bz[2])) == pytest.approx(45.0, abs=1e-9)
    assert thrust * bz[2] == pytest.approx(3.0 * G)


def test_thrust_bounds_are_mpc_thr_min_and_max_of_the_hover_normalisation():
    lo, _, sat_lo = mc.acceleration_to_thrust((0.0, 0.0, 20.0), 0.0, 3.0, G, GAINS)  # dive harder than g
    hi, _, sat_hi = mc.acceleration_to_thrust((0.0, 0.0, -40.0), 0.0, 3.0, G, GAINS)
    assert sat_lo and sat_hi
    assert lo == pytest.approx(0.12 * 3.0 * G / 0.5) and hi == pytest.approx(1.0 * 3.0 * G / 0.5)


def test_attitude_loop_turns_toward_the_setpoint_and_ignores_the_quaternion_sign():
    q = tuple(quat_from_euler(0.0, 0.0, 0.0))
    q_sp = quat_from_euler(0.1, -0.05, 0.2)
    rate = np.array(mc.attitude_to_rates(q, tuple(q_sp), math.nan, GAINS))
    flipped = np.array(mc.attitude_to_rates(q, tuple(-q_sp), math.nan, GAINS))
    np.testing.assert_allclose(rate, flipped, atol=1e-12)
    assert rate[0] > 0 and rate[1] < 0 and rate[2] > 0
    assert 0 < rate[2] < 2.8 * 0.2  # the heading: P times the yaw weight's share
    # small angles, no heading error: roll and pitch at their P gain
    tilt = np.array(mc.attitude_to_rates(q, tuple(quat_from_euler(0.1, -0.05, 0.0)), math.nan, GAINS))
    assert tilt[0] == pytest.approx(6.5 * 0.1, rel=0.01) and tilt[1] == pytest.approx(-6.5 * 0.05, rel=0.01)
    assert abs(tilt[2]) < 0.01
    np.testing.assert_allclose(mc.attitude_to_rates(tuple(q_sp), tuple(q_sp), math.nan, GAINS), 0.0, atol=1e-12)


def test_attitude_loop_rates_are_limited_and_the_yaw_rate_fed_forward():
    q = tuple(quat_from_euler(0.0, 0.0, 0.0))
    rate = mc.attitude_to_rates(q, tuple(quat_from_euler(3.0, 0.0, 0.0)), math.nan, GAINS)
    assert rate[0] == pytest.approx(math.radians(220))
    level = tuple(quat_from_euler(0.0, 0.0, 0.0))
    assert mc.attitude_to_rates(level, level, 0.5, GAINS)[2] == pytest.approx(0.5)


def test_rate_loop_keeps_an_unset_axis_and_cancels_the_gyroscopic_torque():
    j = ((0.13, 0.0, 0.0), (0.0, 0.13, 0.0), (0.0, 0.0, 0.04))
    w = (0.5, -0.3, 1.0)
    tq = np.array(mc.rates_to_torque(w, (0.5, -0.3, math.nan), j, GAINS))
    np.testing.assert_allclose(tq, np.cross(w, np.array(j) @ w), atol=1e-15)
    # an error is an angular acceleration of bandwidth times error: J W e
    tq = np.array(mc.rates_to_torque((0.0, 0.0, 0.0), (0.1, 0.0, 0.2), j, GAINS))
    np.testing.assert_allclose(tq, [0.13 * 25 * 0.1, 0.0, 0.04 * 15 * 0.2], atol=1e-15)


def _att_msg(mask, q_wxyz=(1, 0, 0, 0), rates=(0, 0, 0), thrust=0.5, thrust_body=None):
    msg = m.MAVLink_set_attitude_target_message(0, 1, 1, mask, list(q_wxyz), *rates, thrust)
    if thrust_body is not None:  # the MAVLink 2 extension (newer dialects decode it)
        msg.thrust_body = list(thrust_body)
    return msg


def test_attitude_target_decoding_follows_px4():
    q = quat_from_euler(0.2, 0.0, 0.0)
    level, sp = offboard.attitude_target(_att_msg(7, (q[3], q[0], q[1], q[2]), thrust=0.55))
    assert level == mc.LEVEL_ATTITUDE and sp[mc.SP_THRUST] == 0.55 and math.isnan(sp[mc.SP_YAW_RATE])
    np.testing.assert_allclose(sp[mc.SP_QUAT:mc.SP_QUAT + 4], q, atol=1e-7)
    level, sp = offboard.attitude_target(_att_msg(128, rates=(0.1, 0.2, 0.3), thrust=0.4))
    assert level == mc.LEVEL_RATES and list(sp[mc.SP_RATE:mc.SP_RATE + 3]) == pytest.approx([0.1, 0.2, 0.3])
    level, sp = offboard.attitude_target(_att_msg(128 | 4, rates=(0.1, 0.2, 0.3)))
    assert math.isnan(sp[mc.SP_RATE + 2])
    assert offboard.attitude_target(_att_msg(128 | 64, rates=(0, 0, 0)))[1][mc.SP_THRUST] == 0.0  # THROTTLE_IGNORE
    assert offboard.attitude_target(_att_msg(7 | 32, thrust=0.9, thrust_body=(0, 0, -0.3)))[1][mc.SP_THRUST] == \
        pytest.approx(0.3)
    assert "thrust_body" in offboard.attitude_target(_att_msg(7 | 32))
    assert "neither" in offboard.attitude_target(_att_msg(128 | 1))
    assert "unit" in offboard.attitude_target(_att_msg(7, (2, 0, 0, 0)))
    assert "thrust" in offboard.attitude_target(_att_msg(7, thrust=math.nan))


def _pos_msg(frame, mask, x=0.0, y=0.0, z=0.0, vx=0.0, vy=0.0, vz=0.0, ax=0.0, ay=0.0, az=0.0, yaw=0.0, yr=0.0):
    return m.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, x, y, z, vx, vy, vz, ax, ay, az,
                                                           yaw, yr)


def test_local_ned_decoding_in_every_frame_mavsdk_and_qgc_send():
    pos = np.array([10.0, 20.0, -5.0])
    att = quat_from_euler(0.0, 0.0, math.pi / 2)  # facing east
    level, sp = offboard.local_ned(_pos_msg(1, 2552, 1, 2, -3, yaw=0.5), pos, att)  # MAVSDK set_position_ned
    assert level == mc.LEVEL_TRAJECTORY and list(sp[0:3]) == [1, 2, -3] and sp[mc.SP_YAW] == 0.5
    assert np.all(np.isnan(sp[3:9])) and math.isnan(sp[mc.SP_YAW_RATE])
    _, sp = offboard.local_ned(_pos_msg(8, 1479, vx=1.0, vy=0.5, vz=0.2, yr=0.3), pos, att)  # set_velocity_body
    np.testing.assert_allclose(sp[3:6], [-0.5, 1.0, 0.2], atol=1e-12)
    assert np.all(np.isnan(sp[0:3])) and sp[mc.SP_YAW_RATE] == pytest.approx(0.3) and math.isnan(sp[mc.SP_YAW])
    _, sp = offboard.local_ned(_pos_msg(1, 3135, ax=0.5), pos, att)  # set_acceleration_ned
    assert list(sp[6:9]) == [0.5, 0, 0] and np.all(np.isnan(sp[0:6]))
    _, sp = offboard.local_ned(_pos_msg(8, 3135, ax=1.0), pos, att)  # body acceleration: the attitude's
    np.testing.assert_allclose(sp[6:9], [0.0, 1.0, 0.0], atol=1e-12)
    _, sp = offboard.local_ned(_pos_msg(7, 2552, 1, 2, -3), pos, att)  # LOCAL_OFFSET_NED
    np.testing.assert_allclose(sp[0:3], [11, 22, -8])
    _, sp = offboard.local_ned(_pos_msg(9, 2552, 1, 0, 0), pos, att)  # BODY_OFFSET_NED: 1 m ahead (east)
    np.testing.assert_allclose(sp[0:3], [10, 21, -5], atol=1e-12)
    _, sp = offboard.local_ned(_pos_msg(1, 0b110111000011, z=-4.0, vx=1.0), pos, att)  # per axis
    assert math.isnan(sp[0]) and math.isnan(sp[1]) and sp[2] == -4.0 and sp[3] == 1.0
    assert "frame" in offboard.local_ned(_pos_msg(12, 2552), pos, att)
    assert "force" in offboard.local_ned(_pos_msg(1, 3135 | 512, ax=1.0), pos, att)
    assert "no position" in offboard.local_ned(_pos_msg(1, 0b111111111111), pos, att)
    assert "velocity" in offboard.local_ned(_pos_msg(1, 2503, vx=math.inf), pos, att)
    assert "velocity not finite" in offboard.local_ned(_pos_msg(1, 3527, vx=math.nan), pos, att)  # not a way to skip


def test_global_int_decoding_projects_about_home():
    home = Home()
    lat, lon, _ = home.to_geodetic(30.0, -40.0, 0.0)
    msg = m.MAVLink_set_position_target_global_int_message(0, 1, 1, 6, 2552, int(round(lat * 1e7)),
                                                           int(round(lon * 1e7)), 12.0, 0, 0, 0, 0, 0, 0, 0.1, 0)
    level, sp = offboard.global_int(msg, home, np.array([0.0, 0.0, 0.0]))
    assert level == mc.LEVEL_TRAJECTORY
    np.testing.assert_allclose(sp[0:3], [30.0, -40.0, -12.0], atol=0.02)  # 1e-7 deg is 1.1 cm
    msg.coordinate_frame = 5  # AMSL
    msg.alt = home.alt_m + 7.0
    assert offboard.global_int(msg, home, np.zeros(3))[1][2] == pytest.approx(-7.0)
    msg.coordinate_frame = 3
    assert "frame" in offboard.global_int(msg, home, np.zeros(3))


def _fly(v, level, sp, seconds, batch=5):
    """Hover at 5 m, then OFFBOARD at ``level`` with ``sp`` for ``seconds``; the setpoint resent every
    batch (a 100 Hz stream, in sim time)."""
    assert v.commander.arm()[0] and v.commander.takeoff(5.0)[0]
    for _ in range(int(8.0 / (batch * v.dt_ctrl))):
        v.control_batch(batch)
    v.modes.offboard_setpoint(v.sim_t, level, sp)
    assert v.commander.request_mode(Mode.OFFBOARD)[0]
    trace = []
    for _ in range(int(seconds / (batch * v.dt_ctrl))):
        v.modes.offboard_setpoint(v.sim_t, level, sp)
        v.control_batch(batch)
        trace.append(v.x.copy())
    assert v.modes.mode == Mode.OFFBOARD
    return np.array(trace)


def test_offboard_attitude_reaches_the_attitude_and_climbs_on_more_than_hover_thrust(make_vehicle):
    v = make_vehicle(SIM_NOISE=0)
    sp = mc.empty_setpoint()
    sp[mc.SP_QUAT:mc.SP_QUAT + 4] = quat_from_euler(math.radians(10), 0.0, 0.0)
    sp[mc.SP_THRUST] = 0.55
    tr = _fly(v, mc.LEVEL_ATTITUDE, sp, 2.0)
    roll, pitch, _ = euler_from_quat(tr[-1, 6:10])
    assert math.degrees(roll) == pytest.approx(10.0, abs=0.3) and abs(math.degrees(pitch)) < 0.3
    # 0.55 / MPC_THR_HOVER 0.5 of the weight, at 10 deg: 1.083 g up, so it climbs; and it drifts east
    assert tr[-1, 5] < -0.5 and tr[-1, 4] > 0.5


def test_offboard_rates_give_the_yaw_rate(make_vehicle):
    v = make_vehicle(SIM_NOISE=0)
    sp = mc.empty_setpoint()
    sp[mc.SP_RATE:mc.SP_RATE + 3] = (0.0, 0.0, math.radians(20))
    sp[mc.SP_THRUST] = 0.49
    tr = _fly(v, mc.LEVEL_RATES, sp, 2.0)
    assert math.degrees(tr[-1, 12]) == pytest.approx(20.0, abs=0.5)


def test_offboard_acceleration_is_integrated_and_body_velocity_follows_the_heading(make_vehicle):
    v = make_vehicle(SIM_NOISE=0, SIM_DRAG=0)  # an acceleration setpoint is open loop: drag would slow it
    sp = mc.empty_setpoint()
    sp[mc.SP_ACC:mc.SP_ACC + 3] = (0.5, 0.0, 0.0)
    tr = _fly(v, mc.LEVEL_TRAJECTORY, sp, 2.0)
    k = len(tr) // 4  # after 0.5 s the tilt is there: the velocity grows at the setpoint
    assert (tr[-1, 3] - tr[k, 3]) / 1.5 == pytest.approx(0.5, abs=0.01)
    assert tr[-1, 3] > 0.9 and abs(tr[-1, 4]) < 0.01 and abs(tr[-1, 5]) < 0.05
    w = make_vehicle(2, SIM_NOISE=0)
    sp = mc.empty_setpoint()
    sp[mc.SP_VEL:mc.SP_VEL + 3] = (0.0, 0.0, 0.0)
    sp[mc.SP_YAW] = math.pi / 2  # turn east, then fly 1 m/s ahead
    _fly(w, mc.LEVEL_TRAJECTORY, sp, 6.0)  # MC_YAW_P 2.8 weighted by MC_YAW_WEIGHT 0.4: 0.9 s
    assert math.degrees(euler_from_quat(w.x[6:10])[2]) == pytest.approx(90.0, abs=1.0)
    sp[mc.SP_VEL:mc.SP_VEL + 3] = (0.0, 1.0, 0.0)
    for _ in range(100):
        w.modes.offboard_setpoint(w.sim_t, mc.LEVEL_TRAJECTORY, sp)
        w.control_batch(10)
    np.testing.assert_allclose(w.x[3:6], [0.0, 1.0, 0.0], atol=0.05)


def test_offboard_position_with_a_heading(make_vehicle):
    v = make_vehicle(SIM_NOISE=0)
    sp = mc.empty_setpoint()
    sp[0:3] = (3.0, -2.0, -6.0)
    sp[mc.SP_YAW] = -1.0
    tr = _fly(v, mc.LEVEL_TRAJECTORY, sp, 12.0)
    np.testing.assert_allclose(tr[-1, 0:3], [3.0, -2.0, -6.0], atol=0.05)
    assert euler_from_quat(tr[-1, 6:10])[2] == pytest.approx(-1.0, abs=0.01)
    assert np.all(np.isfinite(tr))


def test_offboard_loss_acts_after_com_of_loss_t_and_resumes(make_vehicle):
    v = make_vehicle(SIM_NOISE=0, COM_OF_LOSS_T=0.5)
    sp = mc.empty_setpoint()
    sp[3:6] = 0.0
    _fly(v, mc.LEVEL_TRAJECTORY, sp, 0.5)
    t_last = v.sim_t
    while v.modes.mode == Mode.OFFBOARD and v.sim_t < t_last + 2:
        v.control_batch(5)
    assert v.modes.mode == Mode.HOLD and 0.5 < v.sim_t - t_last < 0.65
    assert any("offboard setpoints lost" in t for _, t in v.statustexts)
    for _ in range(10):  # the failsafes run at 20 Hz
        v.modes.offboard_setpoint(v.sim_t, mc.LEVEL_TRAJECTORY, sp)
        v.control_batch(5)
    assert v.modes.mode == Mode.OFFBOARD  # nobody took over: PX4 goes back to OFFBOARD
    # a takeover (the user asks for HOLD) is not undone by setpoints that resume
    assert v.commander.request_mode(Mode.HOLD)[0]
    for _ in range(20):
        v.modes.offboard_setpoint(v.sim_t, mc.LEVEL_TRAJECTORY, sp)
        v.control_batch(5)
    assert v.modes.mode == Mode.HOLD
