"""The formation member and the formation protocol's vehicle side, in one process: the real vehicle
over the real simulated plant, MemoryLinks for MAVLink, and a real zenoh session with no endpoints
(nothing leaves the process) into which the tests inject the neighbours' packets."""

from __future__ import annotations

import time

import numpy as np
import pytest

from autopilot.dialect import vtol_formation as m
from autopilot.flight.member import STALE_NEIGHBOUR_S
from autopilot.flight.modes import Mode
from autopilot.spec import AIR_START_MIN_ALT_M, load_scenario
from autopilot.swarm.packet import encode
from autopilot.vehicle import Vehicle


@pytest.fixture
def vehicle(make_vehicle):
    """A vehicle (sysid 2) flying vehicle 2's place of thesis-5.1 from the document's initial state."""
    v = make_vehicle(2)
    v.setup_formation(load_scenario("thesis-5.1"), 2, start="air")
    return v


def _packet(law_id: int, sender: int, stamps: np.ndarray, values: np.ndarray) -> bytes:
    return encode(law_id, sender, 1, time.time(), stamps, values)


def test_member_takes_its_place_engages_and_leaves(vehicle):
    v = vehicle
    scn = v.scn
    me = next(x for x in scn.vehicles if x.vid == 2)
    f = v.member.config
    # vehicle 2's links of the document's graph {(1,2),(1,3),(2,3),(2,4)}, k = 2, delta_2j = slot_2 - slot_j
    assert sorted(f.nb_sysids) == [1, 3, 4] and np.all(f.nb_weight == 2.0)
    offsets = dict(zip(f.nb_sysids, f.nb_offset, strict=True))
    np.testing.assert_allclose(offsets[1], [-4, 0, 0])
    np.testing.assert_allclose(offsets[3], [0, 4, 0])
    np.testing.assert_allclose(offsets[4], [-4, 4, 0])
    assert v.member.active and v.modes.mode == Mode.FORMATION and v.modes.armed and not v.modes.landed
    np.testing.assert_allclose(v.x, me.x0)
    # the document's initial state (10, -1, 2), the swarm lifted above the homes (each below its vehicle)
    lift = 2 + 40 + AIR_START_MIN_ALT_M  # deepest vehicle, the reference's 40 m descent, the margin
    np.testing.assert_allclose(me.x0[0:3], [10, -1, 2 - lift])
    np.testing.assert_allclose(v.modes.home_ned_m, [10, -1, 0])
    assert f.dt_ctrl == pytest.approx(1e-3) and f.t0 == 0.0
    v.leave_formation()
    assert not v.member.active
    np.testing.assert_allclose(v.ref[0], v.est[0:3])
    np.testing.assert_allclose(v.ref[1], v.est[3:6])
    assert not np.any(v.aux)
    v.modes.mode = Mode.HOLD
    ok, why = v.engage_formation()
    assert ok and v.member.active and v.member.config.t0 == v.sim_t, why
    for r in f.aux_pos_rows:  # the law's "pos" states start where the vehicle is
        np.testing.assert_allclose(v.aux[r], v.x[0:3])


def test_a_link_is_used_only_while_it_is_fresh(vehicle):
    member = vehicle.member
    f = member.config
    bus = member.bus
    weight, _ = member.neighbour_inputs(np.array([0.05]))
    assert not np.any(weight)  # nothing received: no link is used
    stamps = np.arange(0.0, 0.101, 0.01)
    values = np.repeat(stamps[:, None], f.msg_dim, axis=1)
    bus.inject(_packet(f.law_id, 1, stamps, values), f"{bus.prefix}/1")
    bus.inject(_packet(f.law_id, 1, stamps, values), f"{bus.prefix}/3")  # vehicle 1 speaking under 3's key
    bus.inject(_packet(f.law_id + 1, 4, stamps, values), f"{bus.prefix}/4")  # another law's values
    bus.inject(b"\x00junk", f"{bus.prefix}/4")
    bus.drain(1.0)
    assert (bus.rx_foreign, bus.rx_bad, bus.rx_invalid) == (1, 1, 1)
    weight, nb = member.neighbour_inputs(np.array([0.05, 0.055]))
    r1 = f.nb_sysids.index(1)
    assert weight[r1] == 2.0 and np.count_nonzero(weight) == 1
    np.testing.assert_allclose(nb[:, r1, :], [[0.05] * f.msg_dim, [0.055] * f.msg_dim])  # thesis-5.1: no delay
    # data older than their delay bound by more than STALE_NEIGHBOUR_S: the link is dropped from the law
    weight, _ = member.neighbour_inputs(np.array([0.1 + STALE_NEIGHBOUR_S + 0.01]))
    assert not np.any(weight)


def test_formation_periods_publish_and_report_a_silent_neighbour_once(vehicle):
    v = vehicle
    seq0 = v.member.bus.seq
    for _ in range(3):
        v.formation_batch(5)
    assert v.sim_t == pytest.approx(0.015) and v.member.bus.seq == seq0 + 3
    assert np.all(np.isfinite(v.aux)) and np.all(np.isfinite(v.cmd))
    silent = [t for _, t in v.statustexts if "silent" in t]
    assert sorted(silent) == [f"neighbour {j} silent for 0.5 s" for j in (1, 3, 4)]
    assert v.loop_report()["bus"]["silent_reported"] == [1, 3, 4]


def _command(v: Vehicle, version: int, stage: int, start_time_us: int = 0):
    gcs = v.links[0]
    gcs.feed(gcs.client.formation_command_encode(2, 1, version, stage, start_time_us))
    for msg in gcs.receive(0.0):
        v.handle(msg, gcs, 0.0)
    acks = gcs.sent("FORMATION_ACK")
    assert acks, "no FORMATION_ACK"
    return acks[-1]


def test_formation_commands_start_and_stop_at_a_common_time(vehicle):
    v = vehicle
    ack = _command(v, 0, m.FORMATION_STAGE_COMMIT)
    assert ack.result == m.FORMATION_RESULT_DENIED  # in FORMATION: a new version must wait
    assert _command(v, 9, m.FORMATION_STAGE_START).result == m.FORMATION_RESULT_NO_SUCH_VERSION
    v.commander.request_mode(Mode.HOLD)
    v.control_batch(1)
    assert not v.member.active and v.modes.mode == Mode.HOLD
    # START 50 ms of wall time ahead (speed 1): pending until the vehicle's sim clock gets there
    start_us = int((time.time() + 0.05) * 1e6)
    assert _command(v, 0, m.FORMATION_STAGE_START, start_us).result == m.FORMATION_RESULT_ACCEPTED
    t_start = v.formation_server.pending[1]
    assert t_start == pytest.approx(v.sim_t + 0.05, abs=0.02)
    v.serve([], 0.0)
    assert not v.member.active
    v.control_batch(int((t_start - v.sim_t) / v.dt_ctrl) + 1)
    v.serve([], 0.0)
    assert v.member.active and v.modes.mode == Mode.FORMATION and v.member.config.t0 == t_start
    # ABORT calls off a pending STOP; a STOP now leaves to HOLD
    _command(v, 0, m.FORMATION_STAGE_STOP, int((time.time() + 10) * 1e6))
    _command(v, 0, m.FORMATION_STAGE_ABORT)
    assert v.formation_server.pending is None
    _command(v, 0, m.FORMATION_STAGE_STOP)
    v.serve([], 0.0)
    assert v.modes.mode == Mode.HOLD


def test_formation_start_on_the_ground_is_refused(make_vehicle):
    v = make_vehicle()
    v.setup_formation(load_scenario("thesis-5.1"), 1, start="ground")
    assert v.modes.landed and v.x[2] == 0.0
    np.testing.assert_allclose(v.modes.home_ned_m, [14, 0, 0])  # below the initial position
    gcs = v.links[0]
    gcs.feed(gcs.client.formation_command_encode(1, 1, 0, m.FORMATION_STAGE_START, 0))
    for msg in gcs.receive(0.0):
        v.handle(msg, gcs, 0.0)
    ack = gcs.sent("FORMATION_ACK")[-1]
    assert ack.result == m.FORMATION_RESULT_DENIED and "not flying" in ack.text
    assert v.engage_formation() == (False, "formation refused: not flying")
