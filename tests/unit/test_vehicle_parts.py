"""The vehicle's parts driven in memory (no sockets, no processes): commander, command table,
parameter protocol, mission protocol, streams, FTP and metadata, the formation-upload receiver,
the ground link. The vehicle is the real composition over the real simulated plant; its links are
MemoryLinks that a test feeds with frames and reads back."""

from __future__ import annotations

import json
import math
import struct
import zlib

import numpy as np
import pytest

from autopilot.dialect import vtol_formation as m
from autopilot.flight.commander import Commander, FailsafeAction
from autopilot.flight.modes import FlightModes, Mode
from autopilot.flight.params import BY_NAME, TABLE
from autopilot.mavlink import ftp
from autopilot.mavlink.commands import COMMANDS, INT32_MAX, command
from autopilot.mavlink.geodesy import Home
from autopilot.mavlink.link import MemoryLink
from autopilot.mavlink.mission import Item, to_mission_items, validate_item
from autopilot.mavlink.params_protocol import from_wire, params_hash, to_wire
from autopilot.mavlink.px4_modes import px4_custom_mode
from autopilot.mavlink.streams import StreamScheduler
from autopilot.scenario import builtin_path, read_text
from autopilot.swarm.upload import CHUNK_BYTES, REQUEST_WINDOW, FormationReceiver, chunk_message, split_chunks
from autopilot.vehicle import Vehicle
from gcs.link import GroundLink
from tests.unit.drive import fly, pump, send_command

NAN = math.nan
HOME = Home()


# ------------------------------------------------------------------------------------ commander
def _commander(**kw) -> tuple[Commander, dict]:
    fm = FlightModes()
    seen = {"liftoff": 0, "t": 0.0}
    params = {"MIS_TAKEOFF_ALT": 2.5, "RTL_RETURN_ALT": 10.0, "RTL_TYPE": 0, "MPC_LAND_SPEED": 0.7, "NAV_ACC_RAD": 0.5,
              "COM_DISARM_LAND": 2.0}
    c = Commander(fm, params, kw.get("pre_arm", lambda: (True, "")), lambda: np.zeros(3), lambda: np.zeros(3),
                  lambda: seen.__setitem__("liftoff", seen["liftoff"] + 1), lambda: (False, "no formation"),
                  lambda: None, lambda: seen["t"])
    return c, seen


def test_commander_takeoff_requested_disarmed_starts_on_arming():
    c, seen = _commander()
    ok, text = c.takeoff(4.0)
    assert ok and "when armed" in text and c.modes.mode == Mode.TAKEOFF and c.modes.landed and not c.modes.armed
    assert seen["liftoff"] == 0
    ok, _ = c.arm()
    assert ok and c.modes.armed and not c.modes.landed and c.modes.mode == Mode.TAKEOFF
    assert seen["liftoff"] == 1 and c.modes.target_pos[2] == pytest.approx(-4.0)


def test_commander_mission_selected_disarmed_starts_on_arming_or_falls_back_when_cleared():
    from autopilot.flight.modes import MissionItem

    c, seen = _commander()
    assert c.start_mission() == (False, "no mission")
    c.modes.set_mission([MissionItem("takeoff", np.array([0, 0, -3.0]), 0)], 0, np.zeros(3))
    assert c.start_mission()[0] and c.modes.mode == Mode.MISSION and c.modes.landed
    assert c.arm()[0] and c.modes.mode == Mode.MISSION and not c.modes.landed and seen["liftoff"] == 1
    c2, _ = _commander()
    c2.modes.set_mission([MissionItem("takeoff", np.array([0, 0, -3.0]), 0)], 0, np.zeros(3))
    assert c2.start_mission()[0]
    c2.modes.set_mission([], 0, np.zeros(3))  # cleared before arming
    assert c2.arm()[0] and c2.modes.mode == Mode.READY and c2.modes.landed


def test_commander_arming_after_a_landing_starts_a_fresh_auto_disarm_timer():
    c, seen = _commander()
    fm = c.modes
    assert c.arm()[0] and c.takeoff(2.0)[0]
    fm.landed, fm.touchdown_t = True, 5.0  # landed at t = 5 s, then disarmed by hand
    assert c.disarm()[0]
    assert c.arm()[0] and fm.touchdown_t is None
    events = c.update_modes(30.0, np.zeros(3), np.zeros(3))  # long after the old touchdown
    assert fm.armed and not any(e.kind == "disarm" for e in events)


def test_commander_refusals_forced_disarm_and_failsafe_hook():
    c, _ = _commander(pre_arm=lambda: (False, "(4.42): too soft"))
    ok, text = c.arm()
    assert not ok and "(4.42)" in text and not c.modes.armed
    c, _ = _commander()
    assert c.takeoff(math.inf)[0] is False and c.takeoff(-1)[0] is False
    assert c.arm()[0] and c.takeoff(3.0)[0]
    assert c.disarm()[0] is False  # in the air
    c.failsafes.append(lambda cmd, t: FailsafeAction(Mode.LAND, "test link lost") if t > 1 else None)
    assert c.tick(0.5) == [] and c.modes.mode == Mode.TAKEOFF
    ev = c.tick(2.0)
    assert c.modes.mode == Mode.LAND and "failsafe: test link lost: LAND" in ev[0].text
    # a forced disarm in the air stops the motors: the vehicle falls (landed only on ground contact)
    ok, text = c.disarm(force=True)
    assert ok and "falling" in text and not c.modes.armed and not c.modes.landed and not c.modes.flying


def test_forced_disarm_in_the_air_is_a_fall_to_the_ground(make_vehicle):
    v = make_vehicle()
    assert send_command(v, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
    assert send_command(v, m.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, HOME.alt_m + 10) == m.MAV_RESULT_ACCEPTED
    fly(v, 12)
    assert abs(v.x[2] + 10) < 0.3
    assert send_command(v, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196) == m.MAV_RESULT_ACCEPTED
    fly(v, 0.5)
    assert not v.modes.landed and v.x[5] > 4.0 and v.x[2] > -9.5  # falling at about g: 4.9 m/s after 0.5 s
    fly(v, 2.0)  # 10 m take 1.4 s
    assert v.modes.landed and not v.modes.armed and abs(v.x[2]) < 0.05
    assert any(t == "fell to the ground" for _, t in v.statustexts)


# ------------------------------------------------------------------------------------ command table
def test_command_table_unknown_failing_and_nan_semantics(make_vehicle):
    v = make_vehicle()
    assert send_command(v, 31337) == m.MAV_RESULT_UNSUPPORTED
    boom = 31338

    @command(boom)
    def _raises(_v, _a, _link):
        raise RuntimeError("bug")

    try:
        assert send_command(v, boom) == m.MAV_RESULT_FAILED
    finally:
        COMMANDS.pop(boom)
    assert any("failed: bug" in t for _, t in v.statustexts)
    assert send_command(v, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
    assert send_command(v, m.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, HOME.alt_m + 3) == m.MAV_RESULT_ACCEPTED
    fly(v, 8)
    assert abs(v.x[2] + 3) < 0.3
    # a pause holds at the current altitude; NaN lat with a lon is refused
    assert send_command(v, m.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, NAN, NAN, NAN) == m.MAV_RESULT_ACCEPTED
    assert v.modes.mode == Mode.HOLD and v.modes.target_pos[2] == pytest.approx(v.x[2], abs=1e-6)
    assert send_command(v, m.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, NAN, 8.5, NAN) == m.MAV_RESULT_DENIED
    # change altitude: NaN lat/lon, AMSL altitude
    assert send_command(v, m.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, NAN, NAN, HOME.alt_m + 6) == m.MAV_RESULT_ACCEPTED
    assert v.modes.target_pos[2] == pytest.approx(-6.0)
    # COMMAND_INT: INT32_MAX lat/lon keep the position; a relative frame's altitude is above home
    gcs = v.links[0]
    gcs.feed(gcs.client.command_int_encode(1, 1, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, m.MAV_CMD_DO_REPOSITION, 0,
                                           0, -1, 1, 0, NAN, INT32_MAX, INT32_MAX, 5.0))
    pump(v)
    assert gcs.sent("COMMAND_ACK")[-1].result == m.MAV_RESULT_ACCEPTED
    assert v.modes.target_pos[2] == pytest.approx(-5.0)
    # DO_CHANGE_SPEED outside missions, capped at MPC_XY_VEL_MAX
    assert send_command(v, m.MAV_CMD_DO_CHANGE_SPEED, 1, 2.0, -1, 0) == m.MAV_RESULT_ACCEPTED
    assert v.limits.vel_xy == 2.0 and v.limits_arr[0] == 2.0
    assert send_command(v, m.MAV_CMD_DO_CHANGE_SPEED, 1, 99.0, -1, 0) == m.MAV_RESULT_ACCEPTED
    assert v.limits.vel_xy == v.params["MPC_XY_VEL_MAX"]
    assert send_command(v, m.MAV_CMD_DO_CHANGE_SPEED, 7, 2.0) == m.MAV_RESULT_DENIED


def test_request_message_protocol_version_and_available_modes(make_vehicle):
    v = make_vehicle()
    gcs = v.links[0]
    assert send_command(v, m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_PROTOCOL_VERSION) == m.MAV_RESULT_ACCEPTED
    assert gcs.sent("PROTOCOL_VERSION")[0].version == 200
    assert send_command(v, m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_AVAILABLE_MODES, 0) == m.MAV_RESULT_ACCEPTED
    modes = gcs.sent("AVAILABLE_MODES")
    assert [x.mode_index for x in modes] == list(range(1, len(modes) + 1))
    assert {x.mode_name for x in modes} >= {"Hold", "Formation"}
    assert send_command(v, m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_AVAILABLE_MODES, 99) == m.MAV_RESULT_DENIED
    assert send_command(v, m.MAV_CMD_REQUEST_MESSAGE, 99999) == m.MAV_RESULT_DENIED


# ------------------------------------------------------------------------------------ parameters
def test_parameter_protocol_types_sets_refusals_and_hash(make_vehicle):
    v = make_vehicle()
    gcs, api = v.links
    gcs.feed(gcs.client.param_request_list_encode(1, 0))
    pump(v)
    sent = gcs.sent("PARAM_VALUE")
    assert sent[0].param_id == "_HASH_CHECK"  # first, as PX4 sends it; then every parameter once
    values = {p.param_id: p for p in sent[1:]}
    assert len(values) == len(sent) - 1 == len(TABLE)
    law = values["CTL_LAW"]
    assert law.param_type == m.MAV_PARAM_TYPE_INT32 and from_wire(law.param_value, law.param_type) == 1
    assert values["MIS_TAKEOFF_ALT"].param_type == m.MAV_PARAM_TYPE_REAL32
    # an INT32 set, bytewise as QGC and MAVSDK send it; the other link hears it too
    wire = to_wire(BY_NAME["SIM_SEED"], 7)
    assert wire != 7.0  # the int32's bits, not the number
    gcs.feed(gcs.client.param_set_encode(1, 1, b"SIM_SEED", wire, m.MAV_PARAM_TYPE_INT32))
    pump(v)
    assert v.params["SIM_SEED"] == 7
    echo = api.sent("PARAM_VALUE")
    assert echo and echo[-1].param_id == "SIM_SEED" and from_wire(echo[-1].param_value, echo[-1].param_type) == 7
    # a wind set reaches the plant (SIM_* apply at once)
    gcs.feed(gcs.client.param_set_encode(1, 1, b"SIM_WIND_N", 3.0, m.MAV_PARAM_TYPE_REAL32))
    pump(v)
    assert v.plant.wind.params.mean_ned_m_s[0] == 3.0
    # refused: out of range, and a gain that breaks Assumption 4.1; the old value is sent back
    gcs.sent()
    gcs.feed(gcs.client.param_set_encode(1, 1, b"CTL_KP", 8.0, m.MAV_PARAM_TYPE_REAL32))
    pump(v)
    back = gcs.sent("PARAM_VALUE")[-1]
    assert back.param_id == "CTL_KP" and back.param_value == pytest.approx(1.2)
    assert any("Assumption 4.1" in t for _, t in v.statustexts)
    # QGC's cache hash
    gcs.feed(gcs.client.param_request_read_encode(1, 1, b"_HASH_CHECK", -1))
    pump(v)
    h = gcs.sent("PARAM_VALUE")[-1]
    assert h.param_id == "_HASH_CHECK" and h.param_type == m.MAV_PARAM_TYPE_UINT32
    assert struct.unpack("<I", struct.pack("<f", h.param_value))[0] == params_hash(v.params)


# ------------------------------------------------------------------------------------ missions
def _item(seq, frame, cmd, p1=0.0, lat=0.0, lon=0.0, alt=0.0) -> Item:
    return Item(seq, frame, cmd, 0, 1, p1, 0.0, 0.0, NAN, round(lat * 1e7), round(lon * 1e7), alt)


def test_mission_items_validated_and_converted():
    rel, mis = m.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.MAV_FRAME_MISSION
    lat, lon, _ = HOME.to_geodetic(10.0, 5.0, 0.0)
    ok = [_item(0, rel, m.MAV_CMD_NAV_TAKEOFF, alt=4), _item(1, rel, m.MAV_CMD_NAV_WAYPOINT, 2.0, lat, lon, 6),
          _item(2, mis, m.MAV_CMD_DO_CHANGE_SPEED, 1.0), _item(3, mis, m.MAV_CMD_NAV_DELAY, 3.0),
          _item(4, rel, m.MAV_CMD_NAV_LOITER_TIME, 5.0, lat, lon, 6), _item(5, mis, m.MAV_CMD_NAV_RETURN_TO_LAUNCH)]
    ok[2] = Item(2, mis, m.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 1.0, 3.0, -1.0, 0.0, 0, 0, 0.0)
    for it in ok:
        assert validate_item(it, HOME.alt_m) is None, it
    bad = {"terrain": _item(0, m.MAV_FRAME_GLOBAL_TERRAIN_ALT, m.MAV_CMD_NAV_WAYPOINT, 0, lat, lon, 5),
           "not finite": _item(0, rel, m.MAV_CMD_NAV_WAYPOINT, 0, lat, lon, NAN),
           "out of range": _item(0, rel, m.MAV_CMD_NAV_TAKEOFF, alt=1e6),
           "needs a position": _item(0, mis, m.MAV_CMD_NAV_WAYPOINT),
           "not supported": _item(0, rel, m.MAV_CMD_DO_WINCH)}
    for why, it in bad.items():
        err = validate_item(it, HOME.alt_m)
        assert err is not None and why in err, (why, err)
    local = to_mission_items(ok, HOME, np.zeros(3), 2.5, 10.0)
    assert [x.kind for x in local] == ["takeoff", "waypoint", "speed", "delay", "loiter", "rtl"]
    assert local[0].pos_ned_m[2] == pytest.approx(-4.0) and local[1].hold_s == 2.0
    assert np.allclose(local[1].pos_ned_m, [10.0, 5.0, -6.0], atol=0.01)  # degE7 is 1 cm
    assert local[2].speed_m_s == 3.0 and local[3].hold_s == 3.0 and local[5].pos_ned_m[2] == -10.0


def test_mission_clear_and_replace_during_mission_never_kill_the_loop(make_vehicle):
    v = make_vehicle()
    gcs = v.links[0]
    rel = m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT

    def upload(points):
        items = [gcs.client.mission_item_int_encode(1, 1, 0, rel, m.MAV_CMD_NAV_TAKEOFF, 1, 1, 0, 0, 0, NAN,
                                                    0, 0, 3.0, 0)]
        for k, (n, e) in enumerate(points):
            lat, lon, _ = HOME.to_geodetic(n, e, 0.0)
            items.append(gcs.client.mission_item_int_encode(1, 1, k + 1, rel, m.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0,
                                                            0, NAN, int(lat * 1e7), int(lon * 1e7), 3.0, 0))
        gcs.feed(gcs.client.mission_count_encode(1, 1, len(items), 0))
        for _ in range(len(items) + 1):
            pump(v)
            for req in gcs.sent("MISSION_REQUEST_INT"):
                gcs.feed(items[req.seq])
        pump(v)

    upload([(8, 0), (8, 8), (0, 8)])
    assert len(v.mission.items) == 4
    gcs.feed(gcs.client.mission_set_current_encode(1, 1, 2))  # answered with the full MISSION_CURRENT
    pump(v)
    mc = gcs.sent("MISSION_CURRENT")[-1]
    assert mc.seq == 2 and mc.total == 4 and mc.mission_state == m.MISSION_STATE_NOT_STARTED
    gcs.feed(gcs.client.mission_set_current_encode(1, 1, 0))
    pump(v)
    assert send_command(v, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
    assert send_command(v, m.MAV_CMD_MISSION_START) == m.MAV_RESULT_ACCEPTED
    fly(v, 10)
    assert v.modes.mode == Mode.MISSION and v.modes.mission_seq >= 1
    upload([(-4, 0)])  # a shorter one, while flying the old one's later items
    assert v.modes.mode == Mode.MISSION and v.modes.mission_seq < len(v.modes.mission)
    fly(v, 2)
    gcs.feed(gcs.client.mission_clear_all_encode(1, 1, 0))
    pump(v)
    fly(v, 2)
    assert v.modes.mode == Mode.HOLD and v.modes.flying and v.loop_faults == 0
    mc = v.encode(gcs, m.MAVLINK_MSG_ID_MISSION_CURRENT)
    assert mc.mission_state == m.MISSION_STATE_NO_MISSION


# ------------------------------------------------------------------------------------ streams
def test_the_heartbeat_cannot_be_switched_off(make_vehicle):
    v = make_vehicle()
    for us in (-1, 5e6):
        assert send_command(v, m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_HEARTBEAT, us) == m.MAV_RESULT_DENIED
    assert m.MAVLINK_MSG_ID_HEARTBEAT not in v.links[0].intervals_s
    assert send_command(v, m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_HEARTBEAT, 5e5) == m.MAV_RESULT_ACCEPTED


def test_stream_rates_per_link_and_message_interval(make_vehicle):
    v = make_vehicle()
    gcs, api = v.links
    sch = v.streams
    assert sch.interval_s(gcs, m.MAVLINK_MSG_ID_ATTITUDE) == pytest.approx(1 / 15)  # PX4 normal mode
    assert sch.interval_s(api, m.MAVLINK_MSG_ID_ATTITUDE) == pytest.approx(1 / v.params["TEL_RATE_HZ"])
    assert sch.interval_s(gcs, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION) < 0  # on request only
    assert send_command(v, m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_ATTITUDE, -1) == m.MAV_RESULT_ACCEPTED
    assert sch.interval_s(gcs, m.MAVLINK_MSG_ID_ATTITUDE) < 0 and sch.interval_s(api, m.MAVLINK_MSG_ID_ATTITUDE) > 0
    s2 = StreamScheduler([MemoryLink("gcs", 1)], 0, lambda: 50.0)
    due = [mid for _link, mid, _fn in s2.due(10.0, 1.0)]
    assert m.MAVLINK_MSG_ID_HEARTBEAT in due and m.MAVLINK_MSG_ID_AUTOPILOT_VERSION not in due
    hb = v.encode(gcs, m.MAVLINK_MSG_ID_HEARTBEAT)
    assert hb.custom_mode == px4_custom_mode(Mode.HOLD) and hb.autopilot == m.MAV_AUTOPILOT_PX4  # PX4's ground


# ------------------------------------------------------------------------------------ FTP and metadata
def _ftp(v: Vehicle, seq: int, opcode: int, session: int = 0, offset: int = 0, data: bytes = b"", size=None):
    gcs = v.links[0]
    payload = ftp.HEADER.pack(seq, session, opcode, len(data) if size is None else size, 0, 0, 0, offset) + data
    gcs.feed(gcs.client.file_transfer_protocol_encode(0, 1, 1, list(payload.ljust(ftp.PAYLOAD, b"\0"))))
    pump(v)
    return [ftp.parse(x.payload) for x in gcs.sent("FILE_TRANSFER_PROTOCOL")]


def test_ftp_lists_directories_as_px4_does(make_vehicle):
    v = make_vehicle()
    (root,) = _ftp(v, 1, ftp.OP_LIST, data=b"/\0")
    assert root.opcode == ftp.OP_ACK and root.data.split(b"\0")[:-1] == [b"Detc"]
    (etc,) = _ftp(v, 3, ftp.OP_LIST, data=b"/etc\0")
    entries = etc.data.split(b"\0")[:-1]
    sizes = {e[1:].split(b"\t")[0].decode(): int(e.split(b"\t")[1]) for e in entries}
    assert all(e.startswith(b"F") for e in entries)
    assert sizes == {name.split("/")[1]: len(v.metadata.files[name]) for name in v.metadata.files}
    (end,) = _ftp(v, 5, ftp.OP_LIST, offset=len(entries), data=b"/etc\0")  # past the last entry: EOF
    assert end.opcode == ftp.OP_NAK and end.data[0] == ftp.ERR_EOF
    (none,) = _ftp(v, 7, ftp.OP_LIST, data=b"/nothing\0")
    assert none.opcode == ftp.OP_NAK and none.data[0] == ftp.ERR_FILE_NOT_FOUND
    (timed,) = _ftp(v, 9, 16, data=b"/\0")  # MAVSDK's ListDirectoryWithTime: unknown, it falls back
    assert timed.opcode == ftp.OP_NAK and timed.data[0] == ftp.ERR_UNKNOWN_COMMAND


def test_message_interval_and_the_hash_first(make_vehicle):
    v = make_vehicle()
    assert send_command(v, m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_MESSAGE_INTERVAL,
                        m.MAVLINK_MSG_ID_ATTITUDE) == m.MAV_RESULT_ACCEPTED
    (mi,) = v.links[0].sent("MESSAGE_INTERVAL")
    assert mi.message_id == m.MAVLINK_MSG_ID_ATTITUDE and mi.interval_us == pytest.approx(1e6 / 15, abs=1)
    assert send_command(v, m.MAV_CMD_GET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_GPS2_RAW) == m.MAV_RESULT_ACCEPTED
    assert v.links[0].sent("MESSAGE_INTERVAL")[-1].interval_us == -1  # not streamed
    gcs = v.links[0]
    gcs.feed(gcs.client.param_request_list_encode(1, 1))
    pump(v)
    values = gcs.sent("PARAM_VALUE")
    assert values[0].param_id == "_HASH_CHECK" and values[0].param_index == 65535
    assert len(values) == 1 + len(v.params.values)


def test_ftp_serves_the_metadata_and_refuses_what_it_has_not(make_vehicle):
    v = make_vehicle()
    assert send_command(v, m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_COMPONENT_METADATA) == m.MAV_RESULT_ACCEPTED
    cm = v.links[0].sent("COMPONENT_METADATA")[0]
    path = cm.uri[len("mftp://"):]
    (op,) = _ftp(v, 1, ftp.OP_OPEN_RO, data=path.encode())
    assert op.opcode == ftp.OP_ACK and op.seq == 2 and op.size == 4
    length = struct.unpack("<I", op.data)[0]
    burst = _ftp(v, 3, ftp.OP_BURST_READ, op.session, 0, size=ftp.DATA_MAX)
    content = b"".join(p.data for p in burst)
    assert len(content) == length and burst[-1].burst_complete == 1
    assert zlib.crc32(content) == cm.file_crc
    general = json.loads(content)
    assert general["version"] == 1 and general["metadataTypes"][0]["type"] == 1
    (eof,) = _ftp(v, 9, ftp.OP_READ, op.session, length, size=10)
    assert eof.opcode == ftp.OP_NAK and eof.data[0] == ftp.ERR_EOF
    (gone,) = _ftp(v, 11, ftp.OP_OPEN_RO, data=b"@PARAM/param.pck?withdefaults=1")
    assert gone.opcode == ftp.OP_NAK and gone.data[0] == ftp.ERR_FILE_NOT_FOUND  # MAVProxy falls back at once
    (wr,) = _ftp(v, 13, ftp.OP_CREATE, data=b"x")
    assert wr.data[0] == ftp.ERR_FILE_PROTECTED
    assert _ftp(v, 15, ftp.OP_TERMINATE, op.session)[0].opcode == ftp.OP_ACK
    assert _ftp(v, 17, ftp.OP_READ, op.session, 0, size=10)[0].data[0] == ftp.ERR_INVALID_SESSION


# ------------------------------------------------------------------------------------ formation upload
def test_upload_receiver_chunks_crc_membership_and_stall():
    text = read_text(str(builtin_path("thesis-6.1"))).encode()
    chunks = split_chunks(text)
    assert all(len(c) <= CHUNK_BYTES for c in chunks) and b"".join(chunks) == text
    a = m.MAVLink(None, 255, 190)
    rx = FormationReceiver(1)
    out = rx.on_upload(a.formation_upload_encode(1, 1, 7, len(text), zlib.crc32(text), len(chunks)), 0.0)
    assert out[0].get_type() == "FORMATION_REQUEST" and out[0].seq == 0
    for k, c in enumerate(chunks):
        out = rx.on_chunk(chunk_message(1, 7, k, c), 0.1)
    assert out[0].get_type() == "FORMATION_ACK" and out[0].result == m.FORMATION_RESULT_ACCEPTED
    assert rx.commit(7) == (m.FORMATION_RESULT_ACCEPTED, "") and rx.active[0] == 7
    # a corrupt transfer is refused by its CRC; a vehicle outside the formation says so
    rx.on_upload(a.formation_upload_encode(1, 1, 8, len(text), zlib.crc32(text) ^ 1, len(chunks)), 0.0)
    for k, c in enumerate(chunks):
        out = rx.on_chunk(chunk_message(1, 8, k, c), 0.1)
    assert out[0].result == m.FORMATION_RESULT_BAD_CRC
    stranger = FormationReceiver(42)
    stranger.on_upload(a.formation_upload_encode(42, 1, 9, len(text), zlib.crc32(text), len(chunks)), 0.0)
    for k, c in enumerate(chunks):
        out = stranger.on_chunk(chunk_message(42, 9, k, c), 0.1)
    assert out[0].result == m.FORMATION_RESULT_NOT_MEMBER
    # a transfer that stops is re-requested, then given up
    rx.on_upload(a.formation_upload_encode(1, 1, 10, len(text), zlib.crc32(text), len(chunks)), 0.0)
    results = [o for k in range(1, 40) for o in rx.tick(k * 0.3)]
    assert results[-1].get_type() == "FORMATION_ACK" and results[-1].result == m.FORMATION_RESULT_TIMEOUT
    assert rx.transfer is None and rx.active[0] == 7  # the active formation is kept


def test_upload_receiver_asks_a_window_ahead_and_asks_again_for_a_lost_chunk():
    text = read_text(str(builtin_path("thesis-6.1"))).encode() + b"\n# " + b"x" * 3000 + b"\n"
    chunks = split_chunks(text)
    assert len(chunks) > REQUEST_WINDOW + 2
    a = m.MAVLink(None, 255, 190)
    rx = FormationReceiver(1)
    out = rx.on_upload(a.formation_upload_encode(1, 1, 7, len(text), zlib.crc32(text), len(chunks)), 0.0)
    assert [o.seq for o in out] == list(range(REQUEST_WINDOW))
    # chunk 1 is lost: every other arrival asks for one more, up to the window past the hole
    asked = [o.seq for k in [0] + list(range(2, REQUEST_WINDOW + 1)) for o in rx.on_chunk(
        chunk_message(1, 7, k, chunks[k]), 0.1)]
    assert asked == [REQUEST_WINDOW]  # chunk 0 moved the window by one; the hole at 1 holds it
    assert [o.seq for o in rx.tick(0.4)] == [1]  # asked again
    out = rx.on_chunk(chunk_message(1, 7, 1, chunks[1]), 0.5)
    assert [o.seq for o in out] == list(range(REQUEST_WINDOW + 1, min(len(chunks), 1 + 2 * REQUEST_WINDOW)))
    for k in range(REQUEST_WINDOW + 1, len(chunks)):
        out = rx.on_chunk(chunk_message(1, 7, k, chunks[k]), 0.6)
    assert out[-1].get_type() == "FORMATION_ACK" and out[-1].result == m.FORMATION_RESULT_ACCEPTED
    assert rx.transfer is None


# ------------------------------------------------------------------------------------ ground link
def test_ground_link_builds_its_vehicle_table_from_datagrams():
    g = GroundLink(bind=False)
    veh = m.MAVLink(None, 3, 1)
    addr = ("127.0.0.1", 14543)
    frames = [veh.heartbeat_encode(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, 29 | 128,
                                   px4_custom_mode(Mode.MISSION), 4).pack(veh)]
    veh.seq += 1
    frames.append(veh.local_position_ned_encode(0, 1.0, 2.0, -3.0, 0.1, 0, 0).pack(veh))
    veh.seq += 3  # two frames lost on the way
    frames.append(veh.extended_sys_state_encode(0, m.MAV_LANDED_STATE_IN_AIR).pack(veh))
    msgs = g.ingest(b"".join(frames), addr, 0.0)  # one datagram with three frames, as PX4 packs them
    assert [x.get_type() for x in msgs] == ["HEARTBEAT", "LOCAL_POSITION_NED", "EXTENDED_SYS_STATE"]
    s = g.vehicles[3]
    assert s.mode == "MISSION" and s.armed and s.pos_ned_m == (1.0, 2.0, -3.0) and s.landed == "in air"
    assert s.lost == 2
    assert g.ingest(b"\xfd\x09garbage", addr, 0.0) == [] and g.bad_packets >= 1
    g.send(3, g.mav.command_long_encode(3, 1, m.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0))
    assert g.sent and g.sent[0][0] == addr


def test_ground_link_all_settles_a_heartbeat_period_after_the_last_new_vehicle():
    """``--all`` listens until every live vehicle has heartbeaten once (1.5 s after the last new
    one heard), not for its whole --wait: two senders over real UDP, the second 0.9 s behind."""
    import socket
    import threading
    import time

    g = GroundLink(port=0)
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
    stop = threading.Event()

    def vehicle(k: int, delay_s: float) -> None:
        mav = m.MAVLink(None, k + 1, 1)
        if stop.wait(delay_s):
            return
        while not stop.is_set():  # as a vehicle: a heartbeat a second, its position in the same datagram
            frames = mav.heartbeat_encode(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, 0, 0, 3).pack(mav)
            frames += mav.local_position_ned_encode(0, 0.0, 3.0 * k, 0.0, 0, 0, 0).pack(mav)
            socks[k].sendto(frames, ("127.0.0.1", g.port))
            stop.wait(1.0)

    threads = [threading.Thread(target=vehicle, args=(k, d), daemon=True) for k, d in ((0, 0.0), (1, 0.9))]
    try:
        t0 = time.monotonic()
        for t in threads:
            t.start()
        heard = g.discover(20.0, settle_s=1.5)
        took = time.monotonic() - t0
    finally:
        stop.set()
        for t in threads:
            t.join(timeout=5)
        for s in socks:
            s.close()
        g.close()
    assert sorted(heard) == [1, 2] and heard[2].pos_ned_m == (0.0, 3.0, 0.0)
    assert 0.9 + 1.5 <= took < 10.0  # settled after the second sender, far from the 20 s it was allowed
