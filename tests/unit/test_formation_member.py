"""The formation member and the formation protocol's vehicle side, in one process: the real vehicle
over the real simulated plant, MemoryLinks for MAVLink, and a real zenoh session with no endpoints
(nothing leaves the process) into which the tests inject the neighbours' packets."""

from __future__ import annotations

import time

import numpy as np
import pytest

from autopilot.control import laws
from autopilot.control.registry import REGISTRY
from autopilot.dialect import vtol_formation as m
from autopilot.flight.member import FRESH, LINKS_PERIOD_S, LOST, STALE, WAITING
from autopilot.flight.modes import Mode
from autopilot.scenario import AIR_START_MIN_ALT_M, load_scenario
from autopilot.swarm.packet import encode
from autopilot.vehicle import Vehicle


@pytest.fixture
def vehicle(make_vehicle):
    """A vehicle (sysid 2) flying vehicle 2's place of thesis-5.1 from the document's initial state
    (a neighbour silent for 0.3 s is lost: FORM_NB_LOST_T at its floor plus a little)."""
    v = make_vehicle(2, FORM_NB_LOST_T=0.3)
    v.formation.setup_formation(load_scenario("thesis-5.1"), 2, start="air")
    return v


def _packet(law_id: int, sender: int, stamps: np.ndarray, values: np.ndarray, law_version: int | None = None) -> bytes:
    """A neighbour's packet of ``law_id``, by default at the version of that law's code here."""
    if law_version is None:
        law_version = laws.law_version(REGISTRY.by_law_id(law_id))
    return encode(law_id, law_version, sender, 1, time.time(), stamps, values)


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
    bus.inject(_packet(f.law_id + 1, 4, stamps, values, law_version=1), f"{bus.prefix}/4")  # another law's values
    bus.inject(_packet(f.law_id, 1, stamps, values, law_version=bus.law_version ^ 1), f"{bus.prefix}/1")  # other code
    bus.inject(b"\x00junk", f"{bus.prefix}/4")
    bus.drain(1.0)
    assert (bus.rx_foreign, bus.rx_bad, bus.rx_invalid, bus.rx_other_version) == (1, 1, 1, 1)
    assert bus.other_versions == {1: bus.law_version ^ 1}
    weight, nb = member.neighbour_inputs(np.array([0.05, 0.055]))
    r1 = f.nb_sysids.index(1)
    assert weight[r1] == 2.0 and np.count_nonzero(weight) == 1
    np.testing.assert_allclose(nb[:, r1, :], [[0.05] * f.msg_dim, [0.055] * f.msg_dim])  # thesis-5.1: no delay
    # data older than their delay bound by more than FORM_NB_STALE_T: the link is dropped from the law
    weight, _ = member.neighbour_inputs(np.array([0.1 + vehicle.params["FORM_NB_STALE_T"] + 0.01]))
    assert not np.any(weight)


def test_link_states_announced_and_a_vehicle_left_alone_holds_then_rejoins(vehicle):
    v = vehicle
    member = v.member
    bus = member.bus
    f = member.config
    seq0 = bus.seq
    for _ in range(3):
        v.formation_batch(5)
    assert v.sim_t == pytest.approx(0.015) and bus.seq == seq0 + 3  # published every batch
    assert np.all(np.isfinite(v.aux)) and np.all(np.isfinite(v.cmd))
    assert member.links == {1: WAITING, 3: WAITING, 4: WAITING} and not member.announced

    def send(sender: int, t0: float, t1: float) -> None:
        stamps = np.arange(t0, t1 + 1e-9, 0.005)
        bus.inject(_packet(f.law_id, sender, stamps, np.zeros((len(stamps), f.msg_dim))), f"{bus.prefix}/{sender}")

    send(1, 0.0, 0.02)
    time.sleep(LINKS_PERIOD_S)  # the links are looked at every LINKS_PERIOD_S of wall time
    v.formation_batch(5)
    assert member.links[1] == FRESH and member.announced == ["neighbour 1 fresh"]
    # 1 stops sending: stale once its data are FORM_NB_STALE_T (0.5 s) past the link's delay
    while v.sim_t < 0.6:
        v.formation_batch(5)
    time.sleep(LINKS_PERIOD_S)
    v.formation_batch(5)
    assert member.links[1] == STALE and "neighbour 1 silent" in member.announced[-1]
    time.sleep(0.35)
    v.formation_batch(5)
    # 3 and 4, never heard since the law started, are waited for: the vehicle stays in FORMATION
    assert member.links == {1: LOST, 3: WAITING, 4: WAITING} and v.modes.mode == Mode.FORMATION
    send(3, v.sim_t - 0.02, v.sim_t)
    send(4, v.sim_t - 0.02, v.sim_t)
    time.sleep(LINKS_PERIOD_S)
    v.formation_batch(5)
    assert member.links == {1: LOST, 3: FRESH, 4: FRESH}
    time.sleep(0.35)  # nothing from anyone for FORM_NB_LOST_T: every link lost, the vehicle is alone
    v.formation_batch(5)
    assert set(member.links.values()) == {LOST}
    assert v.modes.mode == Mode.HOLD and not member.active and member.wanted
    assert any("failsafe: no fresh neighbour: HOLD" in t for _, t in v.statustexts)
    seq = bus.seq
    v.control_batch(5)
    assert bus.seq == seq + 1  # waiting to rejoin, it says it is alive
    # neighbour 3 comes back: the vehicle rejoins at the swarm's reference time
    send(3, v.sim_t - 0.01, v.sim_t)
    bus.drain(1.0)
    time.sleep(LINKS_PERIOD_S)
    v.control_batch(5)
    assert v.modes.mode == Mode.FORMATION and member.active and member.config.t0 == 0.0
    assert any("neighbour back" in t for _, t in v.statustexts)
    # a mode change by the user ends the formation: no rejoin after that
    v.commander.request_mode(Mode.HOLD)
    assert not member.wanted
    send(3, v.sim_t - 0.01, v.sim_t)
    v.control_batch(5)
    assert v.modes.mode == Mode.HOLD
    assert set(v.loop_report()["bus"]["links"]) == {"1", "3", "4"}  # every link reported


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
    v.formation.setup_formation(load_scenario("thesis-5.1"), 1, start="ground")
    assert v.modes.landed and v.plant.x[2] == 0.0
    np.testing.assert_allclose(v.modes.home_ned_m, [14, 0, 0])  # below the initial position
    gcs = v.links[0]
    gcs.feed(gcs.client.formation_command_encode(1, 1, 0, m.FORMATION_STAGE_START, 0))
    for msg in gcs.receive(0.0):
        v.handle(msg, gcs, 0.0)
    ack = gcs.sent("FORMATION_ACK")[-1]
    assert ack.result == m.FORMATION_RESULT_DENIED and "not flying" in ack.text
    assert v.engage_formation() == (False, "formation refused: not flying")


def test_a_new_formation_on_the_same_endpoints_keeps_the_zenoh_session(vehicle):
    """A reload (a committed upload) declares the new formation's publisher and subscribers on the
    session the old one had: opening a new session waits for its peers (0.6 s of a 16-vehicle
    commit). The old bus no longer hears anything; the new one hears through the same session."""
    v = vehicle
    old = v.member.bus
    session = old.session
    v.formation.setup_formation(load_scenario("thesis-5.1"), 2, start="air")
    new = v.member.bus
    assert new is not old and new.session is session and old.session is None and old.subscribers == []
    stamps = np.array([0.0, 0.01])
    session.put(f"{new.prefix}/1", _packet(new.law_id, 1, stamps, np.zeros((2, new.msg_dim))))
    end = time.monotonic() + 5.0
    while not new._queue and time.monotonic() < end:  # zenoh delivers a session's own puts locally
        time.sleep(0.01)
    assert new.drain(1.0) == 1 and not old._queue
    old.close()  # released: closing it leaves the session open
    assert new.drain(1.0) == 0
    session.put(f"{new.prefix}/3", _packet(new.law_id, 3, stamps + 0.02, np.zeros((2, new.msg_dim))))
    end = time.monotonic() + 5.0
    while not new._queue and time.monotonic() < end:
        time.sleep(0.01)
    assert new.drain(1.0) == 1
