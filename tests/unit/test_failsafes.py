"""The failsafes (PX4's parameters and meanings), each on its own with a commander over the real mode
machine, then in the vehicle: a battery drained to its critical level lands it, an empty one stops
the motors, a breach of GF_MAX_HOR_DIST acts with GF_ACTION and a reposition beyond it is refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.dialect import vtol_formation as m
from autopilot.flight.commander import Commander
from autopilot.flight.failsafe import BatteryFailsafe, DataLinkLoss, GeofenceFailsafe, max_distance_breach
from autopilot.flight.modes import FlightModes, Mode
from autopilot.flight.params import BY_NAME, TABLE
from autopilot.mavlink.geodesy import Home
from tests.unit.drive import fly, pump, send_command

NAN = math.nan
DEFAULTS = {p.name: p.default for p in TABLE}


def _flying(params: dict | None = None) -> Commander:
    p = dict(DEFAULTS, **(params or {}))
    c = Commander(FlightModes(), p, lambda: (True, ""), lambda: np.zeros(3), lambda: np.zeros(3), lambda: None,
                  lambda: (False, "no formation"), lambda: None, lambda: 0.0)
    assert c.arm()[0] and c.takeoff(5.0)[0]
    return c


def test_link_loss_acts_once_after_com_dl_loss_t_and_only_once_a_gcs_was_seen():
    for act, mode in ((1, Mode.HOLD), (2, Mode.RTL), (3, Mode.LAND)):
        c = _flying({"NAV_DLL_ACT": act, "COM_DL_LOSS_T": 10})
        clock = {"wall": 100.0, "hb": None}
        c.failsafes.append(DataLinkLoss(c.params, lambda clock=clock: clock["hb"], lambda clock=clock: clock["wall"]))
        clock["wall"] = 500.0
        assert c.tick(1.0) == [] and c.modes.mode == Mode.TAKEOFF  # no GCS ever: nothing to lose
        clock["hb"] = 500.0
        clock["wall"] = 509.9
        assert c.tick(2.0) == []
        clock["wall"] = 510.1
        ev = c.tick(3.0)
        assert c.modes.mode == mode and "connection to GCS lost" in ev[0].text and ev[0].kind == "critical"
        c.request_mode(Mode.HOLD)  # the user takes over: the failsafe does not act again while lost
        clock["wall"] = 600.0
        assert c.tick(4.0) == [] and c.modes.mode == Mode.HOLD
        clock["hb"] = 600.0
        ev = c.tick(5.0)
        assert ev[0].text == "GCS connection regained" and c.modes.mode == Mode.HOLD  # the action is kept
    # disabled (PX4's default), or exempt in MISSION (COM_DLL_EXCEPT bit 0): said, not acted on
    c = _flying()
    c.failsafes.append(DataLinkLoss(c.params, lambda: 0.0, lambda: 100.0))
    ev = c.tick(1.0)
    assert ev[0].kind == "warning" and c.modes.mode == Mode.TAKEOFF
    # terminate: the motors stop, the vehicle falls
    c = _flying({"NAV_DLL_ACT": 5})
    c.failsafes.append(DataLinkLoss(c.params, lambda: 0.0, lambda: 100.0))
    ev = c.tick(1.0)
    assert not c.modes.armed and not c.modes.landed and "falling" in ev[0].text


def test_battery_levels_and_com_low_bat_act():
    charge = {"r": 1.0}
    for act, critical_mode, emergency_mode in ((0, Mode.TAKEOFF, Mode.TAKEOFF), (2, Mode.LAND, Mode.LAND),
                                               (3, Mode.RTL, Mode.LAND)):
        c = _flying({"COM_LOW_BAT_ACT": act})
        c.failsafes.append(BatteryFailsafe(c.params, lambda: charge["r"]))
        charge["r"] = 0.5
        assert c.tick(0.0) == []
        charge["r"] = 0.149  # below BAT_LOW_THR 0.15: a warning only
        ev = c.tick(1.0)
        assert ev[0].kind == "warning" and "low battery" in ev[0].text and c.modes.mode == Mode.TAKEOFF
        charge["r"] = 0.2  # armed, the level does not fall back: nothing new
        assert c.tick(2.0) == []
        charge["r"] = 0.069
        c.tick(3.0)
        assert c.modes.mode == critical_mode
        charge["r"] = 0.049
        c.tick(4.0)
        assert c.modes.mode == emergency_mode
    # a vehicle armed already at the critical level is only warned there, and acted on at the next level
    charge["r"] = 0.06
    c = _flying({"COM_LOW_BAT_ACT": 3})
    c.failsafes.append(BatteryFailsafe(c.params, lambda: charge["r"]))
    assert c.tick(0.0) == [] and c.modes.mode == Mode.TAKEOFF
    charge["r"] = 0.04
    assert c.tick(1.0)[0].kind == "critical" and c.modes.mode == Mode.LAND


def test_geofence_max_distances_and_gf_action():
    p = dict(DEFAULTS, GF_MAX_HOR_DIST=50.0, GF_MAX_VER_DIST=30.0)
    home = np.array([10.0, 0.0, 0.0])
    assert max_distance_breach(p, np.array([50.0, 0.0, -5.0]), home) is None
    assert "GF_MAX_HOR_DIST" in max_distance_breach(p, np.array([60.0, 0.0, -5.0]), home)
    assert "GF_MAX_VER_DIST" in max_distance_breach(p, np.array([10.0, 0.0, -30.0]), home)
    assert max_distance_breach(DEFAULTS, np.array([1e4, 0.0, -1e3]), home) is None  # 0: no limit
    for act, mode in ((2, Mode.HOLD), (3, Mode.RTL), (5, Mode.LAND)):
        pos = {"p": np.array([0.0, 0.0, -5.0])}
        c = _flying(dict(p, GF_ACTION=act))
        c.failsafes.append(GeofenceFailsafe(c.params, lambda pos=pos: max_distance_breach(p, pos["p"], home)))
        assert c.tick(0.0) == []
        pos["p"] = np.array([70.0, 0.0, -5.0])
        ev = c.tick(1.0)
        assert c.modes.mode == mode and "geofence breached" in ev[0].text
        pos["p"] = np.array([0.0, 0.0, -5.0])
        assert c.tick(2.0)[0].text == "back inside the geofence"


def test_failsafe_parameters_are_pxs_enumerations():
    assert BY_NAME["NAV_DLL_ACT"].check(4) is not None and BY_NAME["NAV_DLL_ACT"].check(5) is None
    assert BY_NAME["COM_LOW_BAT_ACT"].check(1) is not None  # PX4's deprecated "Return"
    assert BY_NAME["GF_ACTION"].default == 2 and BY_NAME["NAV_DLL_ACT"].default == 0


def test_a_battery_drained_to_critical_lands_and_an_empty_one_stops_the_motors(make_vehicle):
    # 100 mAh at about 20 A of hover, critical at 45 %: after some 10 s, 8 s of charge left to land
    v = make_vehicle(BAT_CAPACITY=100, COM_LOW_BAT_ACT=2, BAT_LOW_THR=0.5, BAT_CRIT_THR=0.45)
    assert send_command(v, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
    assert send_command(v, m.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, Home().alt_m + 4) == m.MAV_RESULT_ACCEPTED
    for _ in range(60):
        fly(v, 0.5)
        if v.modes.mode == Mode.LAND:
            break
    assert v.modes.mode == Mode.LAND and 0.4 < v.battery_remaining() < 0.45
    texts = [t for _, t in v.statustexts]
    assert any("low battery" in t for t in texts) and any("critical battery" in t for t in texts)
    fly(v, 10)
    assert v.modes.landed and not v.modes.armed and v.battery_remaining() > 0.05
    assert not any("battery empty" in t for _, t in v.statustexts)  # landed and disarmed on its own
    # a vehicle flown on with warnings only: the motors stop at 0 % and it falls
    v = make_vehicle(BAT_CAPACITY=100)
    assert send_command(v, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
    assert send_command(v, m.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, Home().alt_m + 5) == m.MAV_RESULT_ACCEPTED
    fly(v, 25)
    assert not v.modes.armed and v.modes.landed and any("battery empty" in t for _, t in v.statustexts)


def test_a_breach_acts_and_a_reposition_beyond_the_fence_is_refused(make_vehicle):
    v = make_vehicle(GF_MAX_HOR_DIST=20, GF_ACTION=3)
    home = Home()
    assert send_command(v, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
    assert send_command(v, m.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, home.alt_m + 5) == m.MAV_RESULT_ACCEPTED
    fly(v, 6)
    lat, lon, _ = home.to_geodetic(40.0, 0.0, -5.0)
    assert send_command(v, m.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, home.alt_m + 5) == m.MAV_RESULT_DENIED
    assert any("outside the geofence" in t for _, t in v.statustexts)
    # a breach in flight (the fence tightened under the vehicle) returns it
    lat, lon, _ = home.to_geodetic(15.0, 0.0, -5.0)
    assert send_command(v, m.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, home.alt_m + 5) == m.MAV_RESULT_ACCEPTED
    fly(v, 10)
    assert v.params.set("GF_MAX_HOR_DIST", 10)[0]
    fly(v, 0.5)
    assert v.modes.mode == Mode.RTL and any("geofence breached" in t for _, t in v.statustexts)
    assert pytest.approx(v.modes.home_ned_m) == np.zeros(3)


def test_a_mission_beyond_the_fence_is_refused_whole(make_vehicle):
    v = make_vehicle(GF_MAX_HOR_DIST=30)
    home = Home()
    gcs = v.links[0]
    c = gcs.client
    wps = [(0.0, 0.0, 5.0), (20.0, 0.0, 5.0), (45.0, 0.0, 5.0)]  # the third one 45 m from home

    def upload(points):
        gcs.feed(c.mission_count_encode(1, 1, len(points), 0))
        pump(v)
        for k, (n, e, up) in enumerate(points):
            lat, lon, _ = home.to_geodetic(n, e, -up)
            cmd = m.MAV_CMD_NAV_TAKEOFF if k == 0 else m.MAV_CMD_NAV_WAYPOINT
            gcs.feed(c.mission_item_int_encode(1, 1, k, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 1, 0, 0, 0, NAN,
                                               int(lat * 1e7), int(lon * 1e7), up, 0))
            pump(v)
        return gcs.sent("MISSION_ACK")[-1].type

    assert upload(wps) == m.MAV_MISSION_DENIED and v.mission.items == []
    assert any("geofence violation for item 2" in t for _, t in v.statustexts)
    assert upload(wps[:2]) == m.MAV_MISSION_ACCEPTED and len(v.mission.items) == 2


def test_battery_levels_out_of_order_are_refused(make_vehicle):
    v = make_vehicle()
    gcs = v.links[0]
    gcs.feed(gcs.client.param_set_encode(1, 1, b"BAT_CRIT_THR", 0.2, m.MAV_PARAM_TYPE_REAL32))
    pump(v)
    echo = gcs.sent("PARAM_VALUE")[-1]
    assert echo.param_id == "BAT_CRIT_THR" and echo.param_value == pytest.approx(0.07)  # refused: the old value
    assert any("battery levels" in t for _, t in v.statustexts)
    assert v.pre_arm_ok()[0]


def _upload(v, mtype: int, items: list[tuple]) -> int:
    """Upload (command, param1, north, east, up) items of ``mtype`` as QGC does (MISSION_ITEM_INT,
    MAV_FRAME_GLOBAL for fences, GLOBAL_RELATIVE_ALT for rally points); the MISSION_ACK's type."""
    gcs, home = v.links[0], Home()
    c = gcs.client
    frame = m.MAV_FRAME_GLOBAL if mtype == m.MAV_MISSION_TYPE_FENCE else m.MAV_FRAME_GLOBAL_RELATIVE_ALT
    gcs.feed(c.mission_count_encode(1, 1, len(items), mtype))
    pump(v)
    for k, (cmd, p1, n, e, up) in enumerate(items):
        lat, lon, _ = home.to_geodetic(n, e, -up)
        gcs.feed(c.mission_item_int_encode(1, 1, k, frame, cmd, 0, 0, p1, 0, 0, 0, int(lat * 1e7), int(lon * 1e7),
                                           up, mtype))
        pump(v)
    return gcs.sent("MISSION_ACK")[-1].type


def test_fence_polygons_and_circles_uploaded_as_qgc_does_refuse_and_act(make_vehicle):
    v = make_vehicle()
    incl, excl = m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, m.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
    square = [(incl, 4, n, e, 0) for n, e in ((-30, -30), (-30, 30), (30, 30), (30, -30))]
    # a fence that leaves home outside is refused whole (PX4 would drop it)
    away = [(incl, 4, n + 100, e, 0) for _, _, n, e, _ in square]
    assert _upload(v, m.MAV_MISSION_TYPE_FENCE, away) == m.MAV_MISSION_DENIED and v.fence.empty
    assert any("home is outside inclusion polygon 1" in t for _, t in v.statustexts)
    assert _upload(v, m.MAV_MISSION_TYPE_FENCE, square[:3] + [(excl, 5, 15, 0, 0)]) == m.MAV_MISSION_DENIED  # 3 of 4
    assert _upload(v, m.MAV_MISSION_TYPE_FENCE, square + [(excl, 5, 15, 0, 0)]) == m.MAV_MISSION_ACCEPTED
    assert len(v.fence.include_polygons) == 1 and len(v.fence.exclude_circles) == 1
    # downloaded back as it went up (QGC's Plan view reads it)
    gcs = v.links[0]
    gcs.feed(gcs.client.mission_request_list_encode(1, 1, m.MAV_MISSION_TYPE_FENCE))
    pump(v)
    assert gcs.sent("MISSION_COUNT")[-1].count == 5
    gcs.feed(gcs.client.mission_request_int_encode(1, 1, 4, m.MAV_MISSION_TYPE_FENCE))
    pump(v)
    it = gcs.sent("MISSION_ITEM_INT")[-1]
    assert it.command == excl and it.param1 == 5 and it.mission_type == m.MAV_MISSION_TYPE_FENCE
    # rally points likewise
    assert _upload(v, m.MAV_MISSION_TYPE_RALLY, [(m.MAV_CMD_NAV_RALLY_POINT, 0, 10, 10, 15)]) == m.MAV_MISSION_ACCEPTED
    assert len(v.mission.stores[m.MAV_MISSION_TYPE_RALLY]) == 1
    home = Home()
    assert send_command(v, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
    assert send_command(v, m.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, home.alt_m + 5) == m.MAV_RESULT_ACCEPTED
    fly(v, 6)
    for n, e in ((15.0, 2.0), (45.0, 0.0)):  # into the exclusion circle; out of the square
        lat, lon, _ = home.to_geodetic(n, e, -5)
        assert send_command(v, m.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, home.alt_m + 5) == m.MAV_RESULT_DENIED
    lat, lon, _ = home.to_geodetic(-20.0, 0.0, -5)
    assert send_command(v, m.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, home.alt_m + 5) == m.MAV_RESULT_ACCEPTED
    fly(v, 10)
    # the fence moved under the vehicle (a new one without it inside is refused while it flies)
    tight = [(incl, 4, n / 3, e / 3, 0) for _, _, n, e, _ in square]
    assert _upload(v, m.MAV_MISSION_TYPE_FENCE, tight) == m.MAV_MISSION_DENIED
    assert any("the vehicle is outside" in t for _, t in v.statustexts)
    # clearing everything (MISSION_CLEAR_ALL, type ALL) clears the fence and the rally points too
    gcs.feed(gcs.client.mission_clear_all_encode(1, 1, m.MAV_MISSION_TYPE_ALL))
    pump(v)
    v.sync_mission()
    assert v.fence.empty and not v.mission.stores[m.MAV_MISSION_TYPE_RALLY]


def _rtl_from(v, n_m: float, e_m: float) -> tuple[np.ndarray, list[str]]:
    """Fly out to (n_m, e_m) at 5 m, command RTL, fly until landed: (where it landed NE, what it said)."""
    home = Home()
    assert send_command(v, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
    assert send_command(v, m.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, home.alt_m + 5) == m.MAV_RESULT_ACCEPTED
    fly(v, 6)
    lat, lon, _ = home.to_geodetic(n_m, e_m, -5.0)
    assert send_command(v, m.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, home.alt_m + 5) == m.MAV_RESULT_ACCEPTED
    fly(v, 15)
    said = len(v.statustexts)
    assert send_command(v, m.MAV_CMD_NAV_RETURN_TO_LAUNCH) == m.MAV_RESULT_ACCEPTED
    for _ in range(60):
        fly(v, 1)
        if v.modes.landed:
            break
    assert v.modes.landed
    return v.x[0:2].copy(), [t for _, t in v.statustexts[said:]]


def test_rtl_goes_to_the_closest_safe_point_as_rtl_type_says(make_vehicle):
    rally = [(m.MAV_CMD_NAV_RALLY_POINT, 0, 30.0, 10.0, 5.0), (m.MAV_CMD_NAV_RALLY_POINT, 0, -30.0, 0.0, 5.0)]
    # RTL_TYPE 0: the closest of home and the rally points -- from (25, 5) the first rally point
    v = make_vehicle()
    assert _upload(v, m.MAV_MISSION_TYPE_RALLY, rally) == m.MAV_MISSION_ACCEPTED
    where, said = _rtl_from(v, 25.0, 5.0)
    assert np.linalg.norm(where - [30.0, 10.0]) < 1.0, where
    assert any("rally point 1" in t for t in said), said
    # ... and from (5, 0) home
    v = make_vehicle()
    assert _upload(v, m.MAV_MISSION_TYPE_RALLY, rally) == m.MAV_MISSION_ACCEPTED
    where, said = _rtl_from(v, 5.0, 0.0)
    assert np.linalg.norm(where) < 1.0 and any("returning to launch" in t for t in said), (where, said)
    # RTL_TYPE 1: a rally point even when home is closer (the second one, 30 m south)
    v = make_vehicle(RTL_TYPE=1)
    assert _upload(v, m.MAV_MISSION_TYPE_RALLY, rally) == m.MAV_MISSION_ACCEPTED
    where, said = _rtl_from(v, -5.0, 0.0)
    assert np.linalg.norm(where - [-30.0, 0.0]) < 1.0, where
    # no rally points: home whatever the type
    v = make_vehicle(RTL_TYPE=1)
    where, _ = _rtl_from(v, 10.0, 0.0)
    assert np.linalg.norm(where) < 1.0
    assert BY_NAME["RTL_TYPE"].check(2) is not None  # mission-landing returns: refused, not ignored


def test_rtl_climbs_to_its_return_altitude_first_or_returns_at_the_altitude_it_has(make_vehicle):
    """As PX4's RTL: below RTL_RETURN_ALT it climbs to it before it flies home; above it, it flies
    home at the altitude it has; then it descends and lands at home (the process-level RTL tests
    fly with a low RTL_RETURN_ALT to save the climb)."""
    home = Home()
    for return_alt, peak in ((10.0, 10.0), (3.0, 5.0)):
        v = make_vehicle(RTL_RETURN_ALT=return_alt)
        assert send_command(v, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
        assert send_command(v, m.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, home.alt_m + 5) == m.MAV_RESULT_ACCEPTED
        fly(v, 6)
        lat, lon, _ = home.to_geodetic(20.0, 0.0, -5.0)
        reposition = (m.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, home.alt_m + 5)
        assert send_command(v, *reposition) == m.MAV_RESULT_ACCEPTED
        fly(v, 12)
        assert send_command(v, m.MAV_CMD_NAV_RETURN_TO_LAUNCH) == m.MAV_RESULT_ACCEPTED
        track = []
        for _ in range(600):
            fly(v, 0.1)
            track.append(v.x[0:3].copy())
            if v.modes.landed:
                break
        track = np.array(track)
        assert v.modes.landed and np.hypot(*track[-1, :2]) < 0.5
        assert -track[:, 2].min() == pytest.approx(peak, abs=0.3), return_alt
        # no homeward leg before the climb is done: still out at 20 m north when it reaches the top
        top = int(np.argmax(-track[:, 2] > peak - 0.3))
        assert track[top, 0] > 19.0, (return_alt, track[top])
        halfway = int(np.argmax(track[:, 0] < 10.0))  # halfway home it flies at its return altitude
        assert -track[halfway, 2] == pytest.approx(peak, abs=0.3), return_alt
