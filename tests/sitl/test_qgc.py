"""QGroundControl's connection, Fly view and Plan view, played against a real vehicle process with
QGC's own requests, timeouts and retries (tests/sitl/qgc.py)."""

from __future__ import annotations

import struct
import zlib

import pytest

from autopilot.dialect import vtol_formation as m
from autopilot.flight.modes import Mode
from autopilot.flight.params import TABLE
from autopilot.mavlink.geodesy import Home
from autopilot.mavlink.px4_modes import mode_name, px4_custom_mode
from autopilot.mavlink.streams import PROJECT_VERSION
from tests.sitl.harness import AutopilotProcess
from tests.sitl.qgc import NAN, Qgc

LOITER, MISSION_MODE, RTL_MODE, LAND_MODE = (px4_custom_mode(x) for x in (Mode.HOLD, Mode.MISSION, Mode.RTL, Mode.LAND))


def _qgc_hash(values: dict[str, tuple[float, int]]) -> int:
    h = 0
    raw = lambda b, s: zlib.crc32(b, s ^ 0xFFFFFFFF) ^ 0xFFFFFFFF  # noqa: E731 - QGC::crc32, no inversions
    for name in sorted(values):
        v, t = values[name]
        h = raw(name.encode(), h)
        h = raw(struct.pack("<i", int(v)) if t == m.MAV_PARAM_TYPE_INT32 else struct.pack("<f", v), h)
    return h


@pytest.fixture
def qgc_vehicle(tmp_path):
    # RTL_RETURN_ALT below where the flights are: their RTLs return at the altitude they have
    # (the climb to it is tested in tests/unit/test_failsafes.py)
    with AutopilotProcess(tmp_path / "state", extra=["--speed", "2", "--param", "RTL_RETURN_ALT=3"]) as ap:
        q = Qgc(ap.gcs_port)
        try:
            assert q.heartbeat() is not None
            yield ap, q
        finally:
            q.close()


def _connect(q: Qgc) -> None:
    """InitialConnectStateMachine: version, protocol, standard modes, metadata, parameters, plans."""
    hb = q.last["HEARTBEAT"]
    assert hb.autopilot == m.MAV_AUTOPILOT_PX4 and hb.type == m.MAV_TYPE_QUADROTOR
    assert hb.custom_mode == LOITER and hb.base_mode & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED  # PX4 on the ground
    res, av = q.request_message(m.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert res == m.MAV_RESULT_ACCEPTED and av is not None
    sw = av.flight_sw_version
    assert (sw >> 24, (sw >> 16) & 0xFF, (sw >> 8) & 0xFF) >= (1, 4, 1)  # QGC warns below PX4 1.4.1
    assert sw & 0xFF == m.FIRMWARE_VERSION_TYPE_OFFICIAL
    assert list(av.flight_custom_version[:3]) == list(reversed(PROJECT_VERSION))  # QGC shows [2].[1].[0]
    for bit in (m.MAV_PROTOCOL_CAPABILITY_MAVLINK2, m.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
                m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT, m.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
                m.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY, m.MAV_PROTOCOL_CAPABILITY_FTP):
        assert av.capabilities & bit, bit
    res, pv = q.request_message(m.MAVLINK_MSG_ID_PROTOCOL_VERSION)
    assert res == m.MAV_RESULT_ACCEPTED and pv.version == 200 and pv.max_version == 200
    # standard modes, one index at a time from 1 until mode_index >= number_modes
    names = {}
    index = 1
    while True:
        res, am = q.request_message(m.MAVLINK_MSG_ID_AVAILABLE_MODES, index)
        assert res == m.MAV_RESULT_ACCEPTED and am is not None and am.mode_index == index
        names[am.mode_name] = am.custom_mode
        if am.mode_index >= am.number_modes:
            break
        index += 1
    assert {"Hold", "Mission", "Return", "Land", "Formation"} <= set(names)
    assert names["Hold"] == LOITER and mode_name(names["Formation"]) == "FORMATION"
    # component metadata over MAVLink FTP: every parameter with its description, unit and range
    meta = q.component_metadata()
    assert meta[0]["version"] == 1
    params_meta = {p["name"]: p for p in meta[1]["parameters"]}
    assert set(params_meta) == {d.name for d in TABLE}
    kp = params_meta["CTL_KP"]
    assert kp["type"] == "Float" and kp["units"] == "1/s^2" and kp["min"] == 0.01 and "(4.12)" in kp["shortDesc"]
    assert params_meta["CTL_LAW"]["type"] == "Int32" and params_meta["SIM_ROTORS"]["group"] == "Simulation"
    # parameters: the hash QGC's cache would need, then the full list
    values, h = q.parameters()
    assert len(values) == len(TABLE)
    for name in ("SYS_AUTOSTART", "CAL_ACC0_ID", "CAL_GYRO0_ID", "CAL_MAG0_ID", "COM_RC_IN_MODE"):
        assert values[name][0] != 0 and values[name][1] == m.MAV_PARAM_TYPE_INT32, name
    assert values["COM_RC_IN_MODE"][0] == 1 and values["MIS_TAKEOFF_ALT"][1] == m.MAV_PARAM_TYPE_REAL32
    assert h == _qgc_hash(values)
    for mtype in (m.MAV_MISSION_TYPE_MISSION, m.MAV_MISSION_TYPE_FENCE, m.MAV_MISSION_TYPE_RALLY):
        assert q.download(mtype) == []


def _rel_alt(q: Qgc, timeout: float = 3.0) -> float:
    gp = q.wait("GLOBAL_POSITION_INT", timeout)
    return gp.relative_alt / 1000.0


def _wait_pos(q: Qgc, pred, timeout: float):
    lp = q.wait("LOCAL_POSITION_NED", timeout, cond=pred)
    assert lp is not None, f"not reached; last {q.last.get('LOCAL_POSITION_NED')}"
    return lp


def test_qgc_connects_and_flies_the_fly_view(qgc_vehicle):
    ap, q = qgc_vehicle
    _connect(q)
    home = Home()
    # Takeoff: NAV_TAKEOFF with the altitude AMSL on a disarmed vehicle, then arm once it is accepted
    assert q.command_long(m.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, home.alt_m + 4.0) == m.MAV_RESULT_ACCEPTED
    assert q.wait("HEARTBEAT", 2, cond=lambda h: h.custom_mode == px4_custom_mode(Mode.TAKEOFF)) is not None
    assert q.command_long(m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
    _wait_pos(q, lambda p: abs(p.z + 4.0) < 0.2 and abs(p.vz) < 0.2, 30)
    assert q.wait("HEARTBEAT", 5, cond=lambda h: h.custom_mode == LOITER) is not None  # takeoff done: Hold
    # Go to: COMMAND_INT reposition in MAV_FRAME_GLOBAL at the current AMSL altitude
    lat, lon, _ = home.to_geodetic(12.0, 0.0, 0.0)
    amsl = q.wait("GLOBAL_POSITION_INT", 3).alt / 1000.0
    assert q.command_int(m.MAV_CMD_DO_REPOSITION, m.MAV_FRAME_GLOBAL, -1, 1, 0, NAN, int(lat * 1e7), int(lon * 1e7),
                         amsl) == m.MAV_RESULT_ACCEPTED
    _wait_pos(q, lambda p: p.x > 4.0 and p.vx > 0.5, 20)
    # Pause: an all-NaN reposition stops it short of the goal, where it is
    assert q.command_long(m.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, NAN, NAN, NAN) == m.MAV_RESULT_ACCEPTED
    stopped = _wait_pos(q, lambda p: abs(p.vx) < 0.05 and abs(p.vy) < 0.05, 15)
    assert 4.0 < stopped.x < 11.5 and abs(stopped.z + 4.0) < 0.3
    q.pump(1.0)
    assert abs(q.wait("LOCAL_POSITION_NED", 2).x - stopped.x) < 0.2  # it holds there
    # Change altitude: NaN lat/lon, the new altitude AMSL (home + relative)
    assert q.command_long(m.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, NAN, NAN, home.alt_m + 7.0) == m.MAV_RESULT_ACCEPTED
    _wait_pos(q, lambda p: abs(p.z + 7.0) < 0.2 and abs(p.vz) < 0.1 and abs(p.x - stopped.x) < 0.5, 20)
    # Hold, then Return: SET_MODE, validated from the heartbeat; it lands at home and disarms itself
    assert q.set_mode(LOITER)
    assert q.set_mode(RTL_MODE)
    q.wait("EXTENDED_SYS_STATE", 60, cond=lambda e: e.landed_state == m.MAV_LANDED_STATE_ON_GROUND)
    landed = q.wait("LOCAL_POSITION_NED", 3)
    assert abs(landed.x) < 0.5 and abs(landed.y) < 0.5
    assert q.wait("HEARTBEAT", 10, cond=lambda h: not h.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED) is not None
    assert ap.proc.poll() is None


def _plan(home: Home, legs: list[tuple[float, float, float]], rtl: bool, speed: float | None = None,
          delay_s: float | None = None, loiter_s: float | None = None) -> list[tuple]:
    """A QGC basic plan: takeoff (relative frame), waypoints (relative), a change of speed, a delay,
    a loiter-time item and RTL in MAV_FRAME_MISSION, with QGC's default parameters (yaw NaN)."""
    rel = m.MAV_FRAME_GLOBAL_RELATIVE_ALT
    lat0, lon0, _ = home.to_geodetic(0.0, 0.0, 0.0)
    items = [(rel, m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, int(lat0 * 1e7), int(lon0 * 1e7), 4.0)]
    if speed is not None:
        items.append((m.MAV_FRAME_MISSION, m.MAV_CMD_DO_CHANGE_SPEED, 1, speed, -1, 0, 0, 0, 0.0))
    for k, (n, e, alt) in enumerate(legs):
        lat, lon, _ = home.to_geodetic(n, e, 0.0)
        if loiter_s is not None and k == 0:
            items.append((rel, m.MAV_CMD_NAV_LOITER_TIME, loiter_s, 0, 0, 0, int(lat * 1e7), int(lon * 1e7), alt))
        else:
            items.append((rel, m.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, NAN, int(lat * 1e7), int(lon * 1e7), alt))
    if delay_s is not None:
        items.append((m.MAV_FRAME_MISSION, m.MAV_CMD_NAV_DELAY, delay_s, 0, 0, 0, 0, 0, 0.0))
    if rtl:
        items.append((m.MAV_FRAME_MISSION, m.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0.0))
    return items


def test_qgc_plan_uploaded_flown_replaced_cleared_and_a_shorter_one_ending_in_return(qgc_vehicle):
    ap, q = qgc_vehicle
    home = Home()
    first = _plan(home, [(10.0, 0.0, 4.0), (10.0, 8.0, 5.0)], rtl=True, speed=3.0, delay_s=1.0, loiter_s=1.0)
    assert q.upload(first) == m.MAV_MISSION_ACCEPTED
    assert [it.command for it in q.download(0)] == [it[1] for it in first]
    # Start Mission: SET_MODE Mission on the ground, then arm
    assert q.set_mode(MISSION_MODE)
    assert q.command_long(m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
    _wait_pos(q, lambda p: p.x > 3.0, 30)
    mc = q.wait("MISSION_CURRENT", 3)
    assert mc.mission_state == m.MISSION_STATE_ACTIVE and mc.total == len(first)
    # replace it while flying it: a new plan, uploaded in MISSION, flown from its first item
    second = _plan(home, [(-6.0, 6.0, 6.0), (-6.0, -6.0, 6.0)], rtl=False)
    assert q.upload(second) == m.MAV_MISSION_ACCEPTED
    _wait_pos(q, lambda p: p.x < -3.0 and abs(p.z + 6.0) < 0.5, 40)
    assert q.last["HEARTBEAT"].custom_mode == MISSION_MODE
    # clear it: the vehicle holds where it is (and lives)
    q.mav.mission_clear_all_send(q.sysid, 1, m.MAV_MISSION_TYPE_MISSION)
    assert q.wait("MISSION_ACK", 1.5).type == m.MAV_MISSION_ACCEPTED
    assert q.wait("HEARTBEAT", 3, cond=lambda h: h.custom_mode == LOITER) is not None
    assert q.wait("MISSION_CURRENT", 3).mission_state == m.MISSION_STATE_NO_MISSION
    assert ap.proc.poll() is None
    # a shorter plan ending in Return: flown to the end, home, landed, disarmed, reported complete
    third = _plan(home, [(4.0, 4.0, 5.0)], rtl=True)
    assert q.upload(third) == m.MAV_MISSION_ACCEPTED
    assert q.set_mode(MISSION_MODE)
    reached = set()
    end_state = None
    for _ in range(4000):
        msg = q.wait(("MISSION_ITEM_REACHED", "MISSION_CURRENT", "HEARTBEAT"), 90)
        if msg is None:
            break
        if msg.get_type() == "MISSION_ITEM_REACHED":
            reached.add(msg.seq)
        elif msg.get_type() == "MISSION_CURRENT":
            end_state = msg.mission_state
        elif not msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED:
            break
    assert {1, 2} <= reached and end_state == m.MISSION_STATE_COMPLETE
    lp = q.wait("LOCAL_POSITION_NED", 3)
    assert abs(lp.x) < 0.5 and abs(lp.y) < 0.5 and lp.z > -0.1
    assert ap.proc.poll() is None
