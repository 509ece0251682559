"""A real autopilot process flown over real UDP MAVLink with pymavlink as the ground station."""

from __future__ import annotations

import json
import math
import os
import random
import socket
import time

import pytest

from autopilot.mavlink.geodesy import Home
from tests.sitl.harness import NAN, AutopilotProcess, Client, M

PX4_AUTO, PX4_OFFBOARD = 4, 6
LOITER, MISSION, RTL = 3, 4, 5


def _takeoff(c: Client, alt: float = 2.5) -> None:
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, Home().alt_m + alt) == M.MAV_RESULT_ACCEPTED
    c.wait_for(lambda p: abs(p.z + alt) < 0.15 and abs(p.vz) < 0.2, 30)


def test_arm_takeoff_hold_land_disarm_with_consistent_telemetry(vehicle):
    ap, c = vehicle
    ext = c.latest("EXTENDED_SYS_STATE")
    assert ext.landed_state == M.MAV_LANDED_STATE_ON_GROUND
    home = c.recv("HOME_POSITION", 5)
    assert home is not None and abs(home.latitude / 1e7 - Home().lat_deg) < 1e-7
    _takeoff(c, 3.0)
    hb = c.latest("HEARTBEAT")
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert (hb.custom_mode >> 16) & 0xFF == PX4_AUTO and (hb.custom_mode >> 24) == LOITER  # holding
    assert c.latest("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_IN_AIR
    # telemetry agrees with itself: local vs global position, Euler vs quaternion
    lp = c.latest("LOCAL_POSITION_NED")
    gp = c.recv("GLOBAL_POSITION_INT", 3)
    n, e, d = Home().to_ned(gp.lat / 1e7, gp.lon / 1e7, gp.alt / 1000)
    assert abs(n - lp.x) < 0.1 and abs(e - lp.y) < 0.1 and abs(d - lp.z) < 0.1
    assert abs(gp.relative_alt / 1000 + lp.z) < 0.1
    q = c.latest("ATTITUDE_QUATERNION")
    att = c.recv("ATTITUDE", 3)
    roll = math.atan2(2 * (q.q1 * q.q2 + q.q3 * q.q4), 1 - 2 * (q.q2**2 + q.q3**2))
    assert abs(roll - att.roll) < 0.05
    # land and see it disarm by itself on touchdown
    assert c.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    c.wait_for(lambda x: x.landed_state == M.MAV_LANDED_STATE_LANDING, 5, "EXTENDED_SYS_STATE")
    c.wait_for(lambda p: p.z > -0.05, 20)
    c.wait_for(lambda h: not (h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED), 10, "HEARTBEAT")
    assert c.latest("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_ON_GROUND


def test_accelerating_north_reports_negative_pitch(vehicle):
    ap, c = vehicle
    _takeoff(c)
    target = Home().to_geodetic(15.0, 0.0, -2.5)
    # DO_REPOSITION as COMMAND_INT (lat/lon in degE7), the way MAVSDK's goto_location sends it
    c.conn.mav.command_int_send(ap.sysid, 1, M.MAV_FRAME_GLOBAL, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, NAN,
                                int(target[0] * 1e7), int(target[1] * 1e7), target[2])
    ack = c.recv("COMMAND_ACK", 5, cond=lambda a: a.command == M.MAV_CMD_DO_REPOSITION)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    min_pitch = 0.0
    end = time.monotonic() + 4
    while time.monotonic() < end:
        att = c.recv("ATTITUDE", 1)
        lp = c.recv("LOCAL_POSITION_NED", 1)
        if att and lp and lp.vx > 0.2:
            min_pitch = min(min_pitch, att.pitch)
    assert min_pitch < -0.1  # nose down while it speeds up northwards
    c.wait_for(lambda p: abs(p.x - 15) < 0.3 and abs(p.vx) < 0.2, 30)


def test_commands_that_make_no_sense_are_refused(vehicle):
    ap, c = vehicle
    assert c.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_TEMPORARILY_REJECTED  # on the ground
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, -5) == M.MAV_RESULT_DENIED  # below ground
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, NAN) == M.MAV_RESULT_DENIED
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 7) == M.MAV_RESULT_DENIED
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 99, 0) == M.MAV_RESULT_DENIED
    assert c.command(31337) == M.MAV_RESULT_UNSUPPORTED
    _takeoff(c)
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_TEMPORARILY_REJECTED  # in the air
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, math.inf) == M.MAV_RESULT_DENIED
    assert c.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, NAN, 8.5, 500) == M.MAV_RESULT_DENIED  # half a position
    assert c.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, 47.4, math.inf, 500) == M.MAV_RESULT_DENIED
    assert c.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, NAN, NAN, 488 + 5000) == M.MAV_RESULT_DENIED  # too high
    assert c.latest("HEARTBEAT").base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    # forced disarm is obeyed
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196) == M.MAV_RESULT_ACCEPTED


def test_parameters_range_checked_refused_with_kept_value_and_persisted(tmp_path):
    state = tmp_path / "state"
    with AutopilotProcess(state) as ap:
        c = Client(ap.gcs_port)
        c.wait_heartbeat()
        c.conn.mav.param_request_list_send(ap.sysid, 1)
        first = c.recv("PARAM_VALUE", 5)
        names = {first.param_id}
        while len(names) < first.param_count:
            pv = c.recv("PARAM_VALUE", 3)
            assert pv is not None, f"only {len(names)} of {first.param_count} parameters listed"
            names.add(pv.param_id)
        assert "MIS_TAKEOFF_ALT" in names and "CTL_KQ" in names

        def set_param(name, value):
            c.conn.mav.param_set_send(ap.sysid, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
            return c.recv("PARAM_VALUE", 5, cond=lambda p: p.param_id == name)

        assert set_param("MIS_TAKEOFF_ALT", 4.0).param_value == pytest.approx(4.0)
        assert set_param("MIS_TAKEOFF_ALT", 1e6).param_value == pytest.approx(4.0)  # out of range: kept
        assert set_param("MIS_TAKEOFF_ALT", float("nan")).param_value == pytest.approx(4.0)
        # in range but breaking Assumption 4.1 (d) with the other gains: refused with the reason
        assert set_param("CTL_KP", 8.0).param_value == pytest.approx(1.2)
        st = c.recv("STATUSTEXT", 3, cond=lambda s: "CTL_KP" in s.text)
        assert st is not None and "4.1" in st.text
        # a loop rate the gains cannot be stable at (plain ZOH, stiff damping) is refused
        assert set_param("CTL_DAMP_MATCH", 0).param_value == 0
        assert set_param("CTL_KOMEGA", 150).param_value == pytest.approx(1.5)
        c.close()
    stored = json.loads((state / "vehicle-1" / "params.json").read_text())
    assert stored["MIS_TAKEOFF_ALT"] == 4.0 and stored["CTL_KP"] == 1.2
    assert not [f for f in os.listdir(state / "vehicle-1") if f.startswith("params.json.")]  # no temp left
    with AutopilotProcess(state) as ap:  # restart: the value survived
        c = Client(ap.gcs_port)
        c.wait_heartbeat()
        c.conn.mav.param_request_read_send(ap.sysid, 1, b"MIS_TAKEOFF_ALT", -1)
        assert c.recv("PARAM_VALUE", 5, cond=lambda p: p.param_id == "MIS_TAKEOFF_ALT").param_value == 4.0
        c.close()


def test_malformed_frames_are_counted_and_dropped_while_flying(vehicle):
    ap, c = vehicle
    _takeoff(c)
    before = c.latest("SYS_STATUS").errors_comm
    rng = random.Random(1)
    good = c.conn.mav.heartbeat_encode(6, 8, 0, 0, 0).pack(c.conn.mav)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    # the vehicle answers whoever writes to its gcs port: find it from the banner
    port = int(ap.banner.split("gcs link 127.0.0.1:")[1].split(" ")[0])
    sent = 0
    for k in range(600):
        kind = k % 3
        if kind == 0:
            data = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 80)))
        elif kind == 1:
            b = bytearray(good)
            b[-1] ^= 0x5A  # bad CRC
            data = bytes(b)
        else:
            # a well-formed MAVLink 2 frame with an unknown message id and a fake CRC
            data = bytes([0xFD, 2, 0, 0, k & 0xFF, 42, 1, 0x60, 0xEA, 0x00, 1, 2, 0x11, 0x22])
        s.sendto(data, ("127.0.0.1", port))
        sent += 1
        if k % 50 == 0:
            time.sleep(0.01)
    s.close()
    time.sleep(1.0)
    after = c.latest("SYS_STATUS").errors_comm
    assert after - before >= 400, (before, after)
    lp = c.latest("LOCAL_POSITION_NED")
    assert abs(lp.z + 2.5) < 0.3  # still holding
    assert c.latest("HEARTBEAT").base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED


def test_mission_upload_download_fly_and_reached(fast_vehicle):
    ap, c = fast_vehicle
    home = Home()
    wps = [(M.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 3.0), (M.MAV_CMD_NAV_WAYPOINT, 6.0, 0.0, 3.0),
           (M.MAV_CMD_NAV_WAYPOINT, 6.0, 4.0, 4.0), (M.MAV_CMD_NAV_LAND, 6.0, 4.0, 0.0)]
    items = []
    for seq, (cmd, n, e, alt) in enumerate(wps):
        lat, lon, _ = home.to_geodetic(n, e, 0.0)
        items.append(c.conn.mav.mission_item_int_encode(ap.sysid, 1, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd,
                                                        0, 1, 0, 0.3, 0, NAN, int(lat * 1e7), int(lon * 1e7), alt, 0))
    c.conn.mav.mission_count_send(ap.sysid, 1, len(items), 0)
    while True:
        req = c.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 5)
        assert req is not None
        if req.get_type() == "MISSION_ACK":
            assert req.type == M.MAV_MISSION_ACCEPTED
            break
        c.conn.mav.send(items[req.seq])
    # download it back
    c.conn.mav.mission_request_list_send(ap.sysid, 1, 0)
    assert c.recv("MISSION_COUNT", 5).count == 4
    for seq in range(4):
        c.conn.mav.mission_request_int_send(ap.sysid, 1, seq, 0)
        it = c.recv("MISSION_ITEM_INT", 5, cond=lambda i, s=seq: i.seq == s)
        assert it.command == wps[seq][0] and it.x == items[seq].x
    c.conn.mav.mission_ack_send(ap.sysid, 1, M.MAV_MISSION_ACCEPTED, 0)
    # set current, then back to the start
    c.conn.mav.mission_set_current_send(ap.sysid, 1, 2)
    assert c.recv("MISSION_CURRENT", 3, cond=lambda mc: mc.seq == 2) is not None
    c.conn.mav.mission_set_current_send(ap.sysid, 1, 0)
    assert c.recv("MISSION_CURRENT", 3, cond=lambda mc: mc.seq == 0) is not None
    # an upload with an unsupported item is refused whole and the stored mission kept
    c.conn.mav.mission_count_send(ap.sysid, 1, 2, 0)
    req = c.recv("MISSION_REQUEST_INT", 5)
    assert req.seq == 0
    c.conn.mav.mission_item_int_send(ap.sysid, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_WINCH, 0, 1,
                                     0, 0, 0, 0, 0, 0, 5.0, 0)
    ack = c.recv("MISSION_ACK", 5)
    assert ack.type == M.MAV_MISSION_UNSUPPORTED
    c.conn.mav.mission_request_list_send(ap.sysid, 1, 0)
    assert c.recv("MISSION_COUNT", 5).count == 4
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert c.set_mode_px4(PX4_AUTO, MISSION) == M.MAV_RESULT_ACCEPTED
    reached = set()
    end = time.monotonic() + 60
    while time.monotonic() < end and len(reached) < 4:
        r = c.recv("MISSION_ITEM_REACHED", 2)
        if r is not None:
            reached.add(r.seq)
    assert reached == {0, 1, 2, 3}
    c.wait_for(lambda h: not (h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED), 15, "HEARTBEAT")
    lp = c.latest("LOCAL_POSITION_NED")
    assert abs(lp.x - 6) < 0.5 and abs(lp.y - 4) < 0.5 and lp.z > -0.1
    # clear it
    c.conn.mav.mission_clear_all_send(ap.sysid, 1, 0)
    assert c.recv("MISSION_ACK", 5).type == M.MAV_MISSION_ACCEPTED
    c.conn.mav.mission_request_list_send(ap.sysid, 1, 0)
    assert c.recv("MISSION_COUNT", 5).count == 0


def test_offboard_velocity_and_rtl(fast_vehicle):
    ap, c = fast_vehicle
    _takeoff(c)
    mask_vel = 0b110111000111  # use vx, vy, vz only
    for _ in range(10):
        c.conn.mav.set_position_target_local_ned_send(0, ap.sysid, 1, M.MAV_FRAME_LOCAL_NED, mask_vel,
                                                      0, 0, 0, 1.0, 0.5, 0, 0, 0, 0, 0, 0)
        time.sleep(0.05)
    assert c.set_mode_px4(PX4_OFFBOARD) == M.MAV_RESULT_ACCEPTED
    end = time.monotonic() + 3
    while time.monotonic() < end:
        c.conn.mav.set_position_target_local_ned_send(0, ap.sysid, 1, M.MAV_FRAME_LOCAL_NED, mask_vel,
                                                      0, 0, 0, 1.0, 0.5, 0, 0, 0, 0, 0, 0)
        # a NaN setpoint in between is dropped, not used
        c.conn.mav.set_position_target_local_ned_send(0, ap.sysid, 1, M.MAV_FRAME_LOCAL_NED, mask_vel,
                                                      0, 0, 0, NAN, 0.5, 0, 0, 0, 0, 0, 0)
        time.sleep(0.05)
    lp = c.latest("LOCAL_POSITION_NED")
    assert lp.vx > 0.7 and 0.3 < lp.vy < 0.7
    # stop streaming: the vehicle falls back to hold
    c.wait_for(lambda h: (h.custom_mode >> 24) == LOITER, 5, "HEARTBEAT")
    # a return altitude below the 2.5 m it flies at, set in flight: RTL returns at 2.5 m (the climb
    # to RTL_RETURN_ALT is tested in tests/unit/test_failsafes.py)
    c.conn.mav.param_set_send(ap.sysid, 1, b"RTL_RETURN_ALT", 2.0, M.MAV_PARAM_TYPE_REAL32)
    assert c.recv("PARAM_VALUE", 5, cond=lambda p: p.param_id == "RTL_RETURN_ALT").param_value == pytest.approx(2.0)
    assert c.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == M.MAV_RESULT_ACCEPTED
    c.wait_for(lambda h: not (h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED), 60, "HEARTBEAT")
    lp = c.latest("LOCAL_POSITION_NED")
    assert math.hypot(lp.x, lp.y) < 0.5 and lp.z > -0.1


def test_three_vehicles_reachable_and_distinct(tmp_path):
    procs = [AutopilotProcess(tmp_path / "state", instance=i) for i in range(3)]
    try:
        uids = set()
        for ap in procs:
            c = Client(ap.api_port)
            hb = c.wait_heartbeat()
            assert hb.get_srcSystem() == ap.sysid
            assert c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == M.MAV_RESULT_ACCEPTED
            v = c.recv("AUTOPILOT_VERSION", 5)
            assert v.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            uids.add(v.uid)
            c.close()
        assert len(uids) == 3
    finally:
        for ap in procs:
            ap.stop()


def test_message_interval_request_message_timesync_and_flight_log(vehicle):
    ap, c = vehicle
    # SET_MESSAGE_INTERVAL: ATTITUDE at 5 Hz on this link
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 200_000) == M.MAV_RESULT_ACCEPTED
    time.sleep(0.5)
    c.latest("HEARTBEAT")
    n = 0
    end = time.monotonic() + 2.0
    while time.monotonic() < end:
        if c.recv("ATTITUDE", 0.3) is not None:
            n += 1
    assert 6 <= n <= 14, n  # about 10 in 2 s
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 999999, 1000) == M.MAV_RESULT_DENIED
    # REQUEST_MESSAGE answers with the message
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION) == M.MAV_RESULT_ACCEPTED
    assert c.recv("HOME_POSITION", 3) is not None
    # TIMESYNC request is answered with our ts1 echoed
    c.conn.mav.timesync_send(0, 123456789)
    ts = c.recv("TIMESYNC", 3, cond=lambda t: t.ts1 == 123456789)
    assert ts is not None and ts.tc1 > 0
    _takeoff(c)
    ap.stop()
    logs = list((ap.state_dir / "vehicle-1").glob("flight-*.csv"))
    assert len(logs) == 1
    rows = logs[0].read_text().splitlines()
    header = rows[0].split(",")
    assert header[:5] == ["t", "mode", "armed", "landed", "pos_n"] and "thrust_cmd_n" in header
    body = [r.split(",") for r in rows[1:]]
    modes = {r[1] for r in body}
    assert {"READY", "TAKEOFF", "HOLD"} <= modes
    assert min(float(r[header.index("pos_d")]) for r in body) < -2.3


def test_a_vehicle_that_cannot_keep_its_rate_says_so(tmp_path):
    # 2 kHz control at 200x real time asks for 400000 law evaluations per second: impossible here
    with AutopilotProcess(tmp_path / "state", extra=["--speed", "200", "--param", "CTL_RATE_HZ=2000"]) as ap:
        c = Client(ap.gcs_port)
        c.wait_heartbeat()
        assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN) == M.MAV_RESULT_ACCEPTED
        st = c.recv("STATUSTEXT", 15, cond=lambda s: "loop slipping" in s.text)
        assert st is not None and st.severity == M.MAV_SEVERITY_WARNING
        assert c.latest("SYS_STATUS").errors_count1 > 0  # slips are reported in telemetry too
        c.close()
