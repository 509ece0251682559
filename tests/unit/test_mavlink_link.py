"""The vehicle's MAVLink framing: the fast MAVLink 2 packer gives pymavlink's bytes, and held frames
leave as shared datagrams that pymavlink parses back frame by frame."""

from __future__ import annotations

import socket
from types import MethodType

import numpy as np

from autopilot.dialect import vtol_formation as mavlink2
from autopilot.mavlink import link as mavlink_link
from autopilot.mavlink.link import MavLink
from autopilot.mavlink.streams import STREAMS
from sim.swarm.vehicle_process import build_vehicle


def _both(msg, mav) -> tuple[bytes, bytes]:
    msg._pack = MethodType(mavlink_link.pack_v2, msg)  # noqa: SLF001 - as MavLink.send binds it
    fast = msg.pack(mav)
    attrs = (msg._payload, msg._crc, msg._header.mlen, msg._header.seq)  # noqa: SLF001
    del msg._pack  # pymavlink's own
    slow = msg.pack(mav)
    assert attrs == (msg._payload, msg._crc, msg._header.mlen, msg._header.seq)  # noqa: SLF001
    return fast, slow


def test_pymavlink_is_not_patched():
    # the vehicle's fast packer is bound per message; a ground station in the same process packs
    # with pymavlink's own code
    assert mavlink2.MAVLink_message._pack.__module__ == mavlink2.__name__  # noqa: SLF001


def test_fast_pack_gives_pymavlinks_bytes(tmp_path):
    v = build_vehicle(0, state_dir=tmp_path, log=False, gcs_url="udp://127.0.0.1:9", api_url="udp://127.0.0.1:9")
    try:
        link = v.links[0]
        mav = link.mav
        rng = np.random.default_rng(1)
        ids = list(STREAMS)
        assert mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION in ids
        for trial in range(40):
            # a state that moves, including the all-zero one (payloads that end in zeros)
            v.x[:] = 0.0 if trial == 0 else rng.normal(0, 3, v.x.shape)
            v.x[6:10] = [0, 0, 0, 1] if trial == 0 else v.x[6:10] / np.linalg.norm(v.x[6:10])
            for msg_id in ids:
                msg = v.encode(link, msg_id)
                if msg is None:
                    continue
                mav.seq = (mav.seq + 37) % 256
                fast, slow = _both(msg, mav)
                assert fast == slow, msg.get_type()
        for msg in (mav.mission_current_encode(0), mav.heartbeat_encode(0, 0, 0, 0, 0),
                    mav.statustext_encode(6, b"hello"), mav.param_value_encode(b"MPC_XY_VEL_MAX", 0.0, 9, 300, 7),
                    mav.command_ack_encode(400, 0)):
            fast, slow = _both(msg, mav)
            assert fast == slow, msg.get_type()
        assert mav.mission_current_encode(0).pack(mav)[1] == 1  # all-zero payload keeps one byte
    finally:
        v.close()


def test_held_frames_share_datagrams_and_parse_back():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    link = MavLink("gcs", f"udp://127.0.0.1:{rx.getsockname()[1]}", sysid=3)
    try:
        link.hold()
        for k in range(60):  # about 1.7 kB of frames: two datagrams
            link.send(link.mav.attitude_encode(k, 0.1 * k, 0.2, 0.3, 0.0, 0.0, 0.0))
        link.flush()
        link.send(link.mav.heartbeat_encode(2, 12, 0, 0, 3))  # not held: its own datagram
        parser = mavlink2.MAVLink(None)
        got, sizes = [], []
        while len(got) < 61:
            data = rx.recv(65535)
            sizes.append(len(data))
            got += parser.parse_buffer(data) or []
        assert [m.get_type() for m in got] == ["ATTITUDE"] * 60 + ["HEARTBEAT"]
        assert [m.time_boot_ms for m in got[:60]] == list(range(60))
        assert [m.get_seq() for m in got] == [k % 256 for k in range(61)]
        assert len(sizes) == 3 and max(sizes) <= mavlink_link.MAX_DATAGRAM
    finally:
        link.close()
        rx.close()
