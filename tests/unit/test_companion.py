"""The companion's parts without processes: its MAVLink connection on frames packed by pymavlink
(through an in-memory transport, the bytes boundary), its parameters and takeoff height, and the
law's attitude and thrust setpoint (Lemma 4.1's q_d, what SET_ATTITUDE_TARGET carries)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.companion.companion import ATTITUDE_ONLY_MASK, TelemetryPlant, member_params, takeoff_altitude
from autopilot.companion.link import COMPANION_COMPID, VehicleConnection
from autopilot.control.controllers import FormationController
from autopilot.control.mixer import ideal
from autopilot.control.packed import AUX_ROWS, exchange_all, pack_gains
from autopilot.control.quaternion import quat_from_euler
from autopilot.dialect import vtol_formation as m
from autopilot.flight.modes import Mode
from autopilot.mavlink.connection import Transport
from autopilot.mavlink.px4_modes import px4_custom_mode
from autopilot.scenario import load_scenario


class MemoryTransport(Transport):
    """Bytes in and out of a list (a UDP-like transport: one datagram per read item)."""

    def __init__(self) -> None:
        self.inbox: list[bytes] = []
        self.outbox: list[bytes] = []

    def fileno(self) -> int:
        return -1

    def read(self):
        out, self.inbox = [(d, ("vehicle", 1)) for d in self.inbox], []
        return out

    def send(self, frame: bytes, peer=None) -> None:
        self.outbox.append(frame)

    def close(self) -> None:
        pass


def _vehicle(sysid: int = 7):
    v = m.MAVLink(None, srcSystem=sysid, srcComponent=m.MAV_COMP_ID_AUTOPILOT1)
    return v


def _pack(enc, msg) -> bytes:
    return bytes(msg.pack(enc))


def _connection() -> tuple[VehicleConnection, MemoryTransport]:
    c = VehicleConnection("udpin://127.0.0.1:0")
    c.transport = MemoryTransport()
    return c, c.transport


def _sent(t: MemoryTransport) -> list:
    p = m.MAVLink(None)
    out = []
    for d in t.outbox:
        out += p.parse_buffer(d) or []
    t.outbox.clear()
    return out


def test_the_connection_reads_its_vehicle_and_speaks_as_its_onboard_computer():
    c, t = _connection()
    veh = _vehicle(7)
    other = m.MAVLink(None, srcSystem=9, srcComponent=m.MAV_COMP_ID_AUTOPILOT1)
    gcs = m.MAVLink(None, srcSystem=255, srcComponent=m.MAV_COMP_ID_MISSIONPLANNER)
    t.inbox.append(_pack(gcs, gcs.heartbeat_encode(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0)))
    t.inbox.append(_pack(veh, veh.heartbeat_encode(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4,
                                                   m.MAV_MODE_FLAG_SAFETY_ARMED, px4_custom_mode(Mode.OFFBOARD), 4)))
    c.poll(0.0)
    tel = c.telemetry
    assert tel.sysid == 7 and tel.mode == "OFFBOARD" and tel.armed  # the GCS's heartbeat is no vehicle
    q = quat_from_euler(0.1, -0.2, 0.3)  # x, y, z, w
    t.inbox.append(_pack(veh, veh.local_position_ned_encode(1500, 1.0, 2.0, -3.0, 0.1, 0.2, -0.3))
                   + _pack(veh, veh.attitude_quaternion_encode(1500, q[3], q[0], q[1], q[2], 0.01, 0.02, 0.03)))
    t.inbox.append(_pack(other, other.local_position_ned_encode(1500, 99.0, 99.0, 99.0, 0, 0, 0)))  # not ours
    t.inbox.append(b"\xfd\x09garbage")
    c.poll(0.1)
    np.testing.assert_allclose(tel.sample[0:6], [1.0, 2.0, -3.0, 0.1, 0.2, -0.3], rtol=1e-6)
    np.testing.assert_allclose(tel.sample[6:10], q, rtol=1e-6)  # MAVLink's w, x, y, z -> x, y, z, w
    np.testing.assert_allclose(tel.sample[10:13], [0.01, 0.02, 0.03], rtol=1e-6)
    assert tel.has_sample and tel.pos_time_s == 1.5 and c.bad_frames == 1
    beats = [x for x in _sent(t) if x.get_type() == "HEARTBEAT"]
    assert beats and beats[0].get_srcSystem() == 7 and beats[0].get_srcComponent() == COMPANION_COMPID
    assert beats[0].type == m.MAV_TYPE_ONBOARD_CONTROLLER


def test_a_command_is_resent_until_acknowledged_then_reported():
    c, t = _connection()
    veh = _vehicle(3)
    t.inbox.append(_pack(veh, veh.heartbeat_encode(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, 0, 0, 3)))
    c.poll(0.0)
    _sent(t)
    c.command(m.MAV_CMD_COMPONENT_ARM_DISARM, [1], attempts=3, now_s=0.0)
    c.poll(0.1)  # not yet due again
    c.poll(0.6)
    cmds = [x for x in _sent(t) if x.get_type() == "COMMAND_LONG"]
    assert len(cmds) == 2 and all(x.target_system == 3 and x.param1 == 1 for x in cmds)
    assert c.pending(m.MAV_CMD_COMPONENT_ARM_DISARM)
    t.inbox.append(_pack(veh, veh.statustext_encode(m.MAV_SEVERITY_CRITICAL, b"Arming denied: not ready")))
    t.inbox.append(_pack(veh, veh.command_ack_encode(m.MAV_CMD_COMPONENT_ARM_DISARM, m.MAV_RESULT_DENIED)))
    c.poll(0.7)
    assert not c.pending(m.MAV_CMD_COMPONENT_ARM_DISARM)
    assert c.acks[m.MAV_CMD_COMPONENT_ARM_DISARM] == (m.MAV_RESULT_DENIED, "Arming denied: not ready")
    c.command(m.MAV_CMD_NAV_TAKEOFF, [], attempts=1, now_s=1.0)
    c.poll(1.6)
    c.poll(2.2)
    assert c.acks[m.MAV_CMD_NAV_TAKEOFF] == (-1, "no COMMAND_ACK")


def test_member_parameters_are_checked_against_the_table():
    assert member_params() == {"FORM_NB_STALE_T": 0.5, "FORM_NB_LOST_T": 2.0}
    assert member_params({"FORM_NB_LOST_T": 5.0})["FORM_NB_LOST_T"] == 5.0
    with pytest.raises(ValueError, match="out of range"):
        member_params({"FORM_NB_LOST_T": 0.0})
    with pytest.raises(ValueError, match="takes FORM_NB_STALE_T"):
        member_params({"MPC_XY_VEL_MAX": 3.0})


def test_takeoff_height_is_the_lifted_initial_position():
    from autopilot.scenario.model import AIR_START_MIN_ALT_M

    scn = load_scenario("thesis-6.1")  # (its reference is at rest: the lift is the lowest vehicle's)
    h = {v.vid: takeoff_altitude(scn, v.vid) for v in scn.vehicles}
    d = {v.vid: float(v.x0[2]) for v in scn.vehicles}
    for a in h:  # every vehicle keeps its height difference to the others; the lowest clears the ground
        for b in h:
            assert h[a] - h[b] == pytest.approx(d[b] - d[a], abs=0.01)
    assert min(h.values()) == pytest.approx(AIR_START_MIN_ALT_M, abs=0.01)


def test_the_law_gives_the_attitude_and_thrust_a_companion_sends():
    """On its slot at rest, with its neighbours on theirs: q_d level (yaw 0) and T = m g, so the
    setpoint's thrust is MPC_THR_HOVER; tilted east by a lateral error, q_d rolls toward it."""
    scn = load_scenario("thesis-6.1")
    me = scn.vehicles[0]
    b = me.body
    nb_off = np.array([me.slot_ned_m - scn.vehicles[1].slot_ned_m, me.slot_ned_m - scn.vehicles[2].slot_ned_m])
    ctl = FormationController(scn.law.law_id, pack_gains(me.gains), b.inertia_kg_m2, b.inertia_inv,
                              np.asarray(me.gains.k_omega_axis, float), ideal(), 1e-3, scn.law.msg_dim,
                              aux=np.zeros((AUX_ROWS, 3)), refs=scn.reference.array(0.0)[None],
                              weight=np.full(2, 0.5), nb_offset=nb_off)
    plant = TelemetryPlant()
    plant.sample[0:3] = (0.0, 0.0, -10.0)
    x_me = plant.sample[0:13].copy()
    nbs = []
    for off in nb_off:  # each neighbour at p_i - delta_ij, at rest, with the same law states
        xj = x_me.copy()
        xj[0:3] = x_me[0:3] - off
        nbs.append(exchange_all(scn.law.law_id, np.zeros((1, AUX_ROWS, 3)), xj[None], scn.reference.array(0.0),
                                pack_gains(me.gains)[None], b.inertia_kg_m2[None],
                                np.asarray(me.gains.k_omega_axis, float)[None], scn.law.msg_dim)[0])
    ctl.nb_msgs = np.array(nbs)[None]
    plant.run(ctl, 1)
    assert ctl.cmd[0] == pytest.approx(b.mass_kg * b.gravity_m_s2, rel=1e-6)
    np.testing.assert_allclose(ctl.quat_d_xyzw, [0, 0, 0, 1], atol=1e-9)
    hover = 0.42
    assert ctl.cmd[0] / (b.mass_kg * b.gravity_m_s2) * hover == pytest.approx(hover)
    # 1 m west of its slot (the neighbours on theirs): within 0.2 s the law accelerates east (its
    # position coupling goes through the auxiliary states), q_d rolls right (+x)
    ctl.aux = np.zeros((AUX_ROWS, 3))
    plant.sample[0:3] = (0.0, -1.0, -10.0)
    ctl.refs = np.repeat(scn.reference.array(0.0)[None], 200, axis=0)
    ctl.nb_msgs = np.repeat(np.array(nbs)[None], 200, axis=0)
    plant.run(ctl, 200)
    assert ctl.quat_d_xyzw[0] > 1e-3 and math.isclose(np.linalg.norm(ctl.quat_d_xyzw), 1.0, rel_tol=1e-9)
    assert ATTITUDE_ONLY_MASK == 0b111  # the three body rates ignored, the quaternion and thrust used
