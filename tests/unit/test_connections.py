"""MAVLink connection strings (autopilot/mavlink/connection.py) and the stream links over real
loopback sockets: frames cut from a TCP stream whatever the reads, garbage counted and dropped."""

from __future__ import annotations

import socket
import time

import pytest

from autopilot.dialect import vtol_formation as m
from autopilot.mavlink.connection import Endpoint, open_transport, parse_connection
from autopilot.mavlink.link import StreamLink, open_link


@pytest.mark.parametrize("url, ep", [
    ("udpin://127.0.0.1:14550", Endpoint("udpin", "127.0.0.1", 14550)),
    ("udpin://0.0.0.0:14550", Endpoint("udpin", "0.0.0.0", 14550)),
    ("udpout://127.0.0.1:14540", Endpoint("udpout", "127.0.0.1", 14540)),
    ("udp://:14540", Endpoint("udpin", "0.0.0.0", 14540)),  # MAVSDK's old listening form
    ("udp://127.0.0.1:14540", Endpoint("udpout", "127.0.0.1", 14540)),
    ("tcp://127.0.0.1:5760", Endpoint("tcp", "127.0.0.1", 5760)),
    ("tcpout://127.0.0.1:5760", Endpoint("tcp", "127.0.0.1", 5760)),
    ("tcpin://127.0.0.1:5760", Endpoint("tcpin", "127.0.0.1", 5760)),
    ("serial:///dev/ttyUSB0:57600", Endpoint("serial", device="/dev/ttyUSB0", baud=57600)),
    ("serial://COM3:115200", Endpoint("serial", device="COM3", baud=115200)),
    ("serial:///dev/ttyACM0", Endpoint("serial", device="/dev/ttyACM0", baud=57600)),
    ("udpin:127.0.0.1:14550", Endpoint("udpin", "127.0.0.1", 14550)),  # pymavlink / MAVProxy
    ("udp:127.0.0.1:14550", Endpoint("udpin", "127.0.0.1", 14550)),  # MAVProxy's --master udp: listens
    ("udpout:127.0.0.1:14550", Endpoint("udpout", "127.0.0.1", 14550)),
    ("tcp:127.0.0.1:5760", Endpoint("tcp", "127.0.0.1", 5760)),
    ("/dev/ttyUSB0,921600", Endpoint("serial", device="/dev/ttyUSB0", baud=921600)),
])
def test_connection_strings_as_mavsdk_and_mavproxy_take_them(url, ep):
    assert parse_connection(url) == ep


@pytest.mark.parametrize("url, why", [
    ("udpin://127.0.0.1", "HOST:PORT"), ("udpin://127.0.0.1:70000", "port 0-65535"),
    ("udpout://127.0.0.1:0", "peer's address and port"), ("udpout://0.0.0.0:14550", "peer"),
    ("tcp://:5760", "peer"), ("http://127.0.0.1:80", "unknown scheme"), ("14550", "expected udpin"),
])
def test_bad_connection_strings_say_what_is_accepted(url, why):
    with pytest.raises(ValueError, match=why):
        parse_connection(url)


def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _drain(link, until, timeout_s=3.0) -> list:
    got = []
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not until(got):
        got += link.receive(time.time())
        time.sleep(0.005)
    return got


def test_a_tcp_stream_link_cuts_frames_across_reads_and_drops_garbage():
    port = _free_tcp_port()
    link = open_link("gcs", f"tcpin://127.0.0.1:{port}", 1)
    assert isinstance(link, StreamLink)
    client = socket.create_connection(("127.0.0.1", port))
    try:
        enc = m.MAVLink(None, srcSystem=255, srcComponent=190)
        frames = [bytes(enc.heartbeat_encode(6, 8, 0, 0, 4).pack(enc)) for _ in range(3)]
        frames.append(bytes(enc.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(enc)))
        data = frames[0] + b"\x00junk\x01" + b"".join(frames[1:])
        _drain(link, lambda g: link.transport.conn is not None, 1.0)  # accepted
        for k in range(0, len(data), 7):  # seven bytes a write: every frame spans reads
            client.sendall(data[k:k + 7])
            time.sleep(0.001)
        got = _drain(link, lambda g: len(g) >= 4)
        assert [x.get_type() for x in got] == ["HEARTBEAT"] * 3 + ["COMMAND_LONG"]
        assert link.stats.rx_bad == 1 and link.stats.rx_packets == 4
        # replies go back down the same stream
        link.send(link.mav.heartbeat_encode(2, 12, 0, 0, 4))
        client.settimeout(2)
        back = m.MAVLink(None)
        msgs = back.parse_buffer(client.recv(4096))
        assert msgs and msgs[0].get_type() == "HEARTBEAT" and msgs[0].get_srcSystem() == 1
    finally:
        client.close()
        link.close()


def test_ground_link_over_tcp_and_udpout_hears_the_vehicle_and_is_heard():
    from gcs.link import GroundLink

    port = _free_tcp_port()
    veh = open_link("gcs", f"tcpin://127.0.0.1:{port}", 3)
    g = GroundLink(connect=f"tcp://127.0.0.1:{port}")
    try:
        heard = []
        end = time.monotonic() + 3
        while time.monotonic() < end and not (heard and 3 in g.vehicles):
            heard += veh.receive(time.time())  # the GCS's heartbeat: it is known to the vehicle
            veh.send(veh.mav.heartbeat_encode(2, 12, 0, 0, 4))
            g.poll(0.02)
        assert any(x.get_type() == "HEARTBEAT" and x.get_srcSystem() == 255 for x in heard)
        assert 3 in g.vehicles
    finally:
        g.close()
        veh.close()
    # udpout: the GCS speaks first (its heartbeat), the vehicle's udpin link answers it
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        uport = s.getsockname()[1]
    veh = open_link("gcs", f"udpin://127.0.0.1:{uport}", 4)
    g = GroundLink(connect=f"udpout://127.0.0.1:{uport}")
    try:
        end = time.monotonic() + 3
        while time.monotonic() < end and 4 not in g.vehicles:
            g.poll(0.02)
            if veh.receive(time.time()) or veh.targets():
                veh.send(veh.mav.heartbeat_encode(2, 12, 0, 0, 4))
                veh.flush()
        assert 4 in g.vehicles
    finally:
        g.close()
        veh.close()


def test_a_udp_transport_and_a_serial_one_without_pyserial_say_why():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t = open_transport(f"udpin://127.0.0.1:{port}")
    assert not t.stream and t.read() == [] and t.local == ("127.0.0.1", port)
    t.close()
    try:
        import serial  # noqa: F401
    except ImportError:
        with pytest.raises(ValueError, match="pyserial"):
            open_transport("serial:///dev/ttyUSB0:57600")
    else:
        with pytest.raises(ConnectionError, match="ttyNOPE"):
            open_transport("serial:///dev/ttyNOPE:57600")
