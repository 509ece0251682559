"""A rigid body (Chapter 3) as a vehicle, in one process: its place in a formation, the bus row it
publishes (Q_j, Q^e_j and each neighbour's q^e_jk at that neighbour's place), what it reads from
its neighbours' rows, its heartbeat, and the refusal of a formation for the other body type."""

from __future__ import annotations

import time

import numpy as np
import pytest

from autopilot.control import attitude_sync as sync
from autopilot.dialect import vtol_formation as m
from autopilot.flight.modes import Mode
from autopilot.mavlink import streams
from autopilot.scenario import load_scenario
from autopilot.swarm.packet import encode


@pytest.fixture
def body2(make_vehicle):
    """Vehicle 2 of thesis-3.2 (neighbours 1 and 3 on the tree E2), at its initial attitude."""
    v = make_vehicle(2)
    v.formation.setup_formation(load_scenario("thesis-3.2"), 2, start="air")
    return v


def test_takes_its_place(body2):
    v = body2
    f, at = v.member.config, v.member.attitude
    me = v.scn.vehicles[1]
    assert v.rigid_body and v.member.active and v.modes.mode == Mode.FORMATION
    assert f.nb_sysids == [1, 3] and np.all(f.nb_weight == 10.0) and np.all(at.weight_d == 20.0)
    # vehicle 1's neighbours are [2, 4], vehicle 3's [2]: vehicle 2 is first in both
    assert at.slots.tolist() == [0, 0]
    # Theorem 3.2 sends Q_j, Q^e_j and one q^e_jk per neighbour of the widest vertex (2 links)
    assert f.msg_dim == 8 + 3 * 2 and at.first_entry == 8
    np.testing.assert_allclose(v.x, me.x0)
    np.testing.assert_allclose(v.aux, me.sync_aux0)
    np.testing.assert_allclose(at.link_qbar, np.tile(me.link_qbar0, (2, 1)))
    assert streams.heartbeat(v, v.links[0].mav).type == m.MAV_TYPE_SPACECRAFT_ORBITER


def test_publishes_each_neighbours_entry_at_its_place(body2):
    v = body2
    at = v.member.attitude
    at.views[:] = [[0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0]]  # Q_1(0), Q_3(0)
    at.link_qbar[:] = [[0.1, 0.2, 0.3, 0.927], [0.0, 0.6, 0.0, 0.8]]
    at.link_qbar /= np.linalg.norm(at.link_qbar, axis=1, keepdims=True)
    row = v.member.exchange(v.aux, v.x, v.body.inertia_kg_m2)
    q2 = v.x[6:10]
    np.testing.assert_allclose(row[0:4], q2)
    np.testing.assert_allclose(row[4:8], sync.qerr(v.aux[0:4], q2))
    for s in range(2):
        np.testing.assert_allclose(row[8 + 3 * s:11 + 3 * s], sync.link_mismatch(at.link_qbar[s], q2, at.views[s]))


def test_reads_its_own_entry_from_each_neighbours_row(body2):
    """Vehicle 1's row holds q^e_12 and q^e_14; vehicle 2 takes the first (its place), with Q_1, Q^e_1."""
    v = body2
    row1 = np.arange(14, dtype=float)
    rows = np.stack([row1, row1 + 100])[None]  # (1 period, 2 links, 14)
    out = sync.link_rows_from_bus(sync.LAW_THM3_2, rows, v.member.attitude.slots, 8)
    np.testing.assert_allclose(out[0, 0, 0:4], row1[0:4])
    np.testing.assert_allclose(out[0, 0, 4:7], row1[8:11])
    np.testing.assert_allclose(out[0, 0, 7:11], row1[4:8])


def test_flies_with_its_neighbours_rows_from_the_bus(body2):
    """Packets from vehicles 1 and 3 injected into the real session: the law uses them (torque
    non-zero, the bus row published every period) and the links turn fresh."""
    v = body2
    bus = v.member.bus
    law = sync.LAW_THM3_2
    for sender, q in ((1, [0, 0, 1, 0]), (3, [0, 1, 0, 0])):
        r = np.zeros((1, 14))
        r[0, 0:4] = q
        r[0, 7] = 1.0  # Q^e_j = identity
        bus.inject(encode(law, bus.law_version, sender, 1, time.time(), np.array([0.0]), r), f"{bus.prefix}/{sender}")
    v.formation_batch(20)
    assert np.linalg.norm(v.cmd[1:4]) > 1.0 and v.cmd[0] == 0.0
    assert bus.rx_invalid == 0 and all(nb.stats.received == 1 for nb in bus.neighbours.values())
    assert v.member.sync_error_rad == pytest.approx(np.pi, abs=0.05)  # a half turn from vehicle 1


def test_a_formation_for_the_other_body_is_refused(make_vehicle, body2):
    vtol = make_vehicle(1)
    with pytest.raises(ValueError, match="this vehicle is a vtol; thesis-3.4 flies rigid-body vehicles"):
        vtol.formation.fly_uploaded(1, load_scenario("thesis-3.4"))
    body2.leave_formation()
    with pytest.raises(ValueError, match="this vehicle is a rigid-body; thesis-5.1 flies vtol vehicles"):
        body2.formation.fly_uploaded(2, load_scenario("thesis-5.1"))
    assert streams.heartbeat(vtol, vtol.links[0].mav).type == m.MAV_TYPE_QUADROTOR


def test_outside_its_law_it_drifts_without_torque(body2):
    v = body2
    w0 = v.x[10:13].copy()
    v.leave_formation()
    v.control_batch(100)
    assert np.all(v.cmd == 0.0)
    # torque-free: the angular momentum in NED is kept
    h0 = np.asarray(sync.rot_t(v.scn.vehicles[1].x0[6:10], v.body.inertia_kg_m2 @ w0))
    h1 = np.asarray(sync.rot_t(v.x[6:10], v.body.inertia_kg_m2 @ v.x[10:13]))
    np.testing.assert_allclose(h1, h0, atol=1e-9)
