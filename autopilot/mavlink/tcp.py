"""MAVLink 2 over one TCP stream: the transport of PX4's simulator protocol (SimulatorMavlink).

PX4 connects to the simulator as a TCP client (``tcp://127.0.0.1:4560``); the simulator listens.
A stream carries frames back to back: a frame may span reads, so the parser keeps what is left
between reads. Bad frames (CRC, garbage) and unknown ids are counted and dropped, never acted on.
"""

from __future__ import annotations

import select
import socket
import time
from dataclasses import dataclass
from urllib.parse import urlparse

from autopilot.dialect import vtol_formation as m

from .link import pack_v2

READ_BYTES = 65536


def parse_tcp_url(url: str) -> tuple[str, int]:
    """``tcp://HOST:PORT`` -> (host, port); anything else is a clear error."""
    u = urlparse(url)
    if u.scheme != "tcp" or not u.hostname or not u.port:
        raise ValueError(f"a simulator address must be tcp://HOST:PORT, got {url!r}")
    return u.hostname, u.port


@dataclass
class StreamStats:
    rx_messages: int = 0
    rx_bad: int = 0  # bad CRC, garbage
    rx_unknown: int = 0  # valid frame, unknown message id
    tx_messages: int = 0


class StreamClosed(ConnectionError):
    """The peer closed the stream (or it broke)."""


class MavStream:
    """Frames in and out of one connected TCP socket (TCP_NODELAY: a lockstep round trip per period)."""

    def __init__(self, sock: socket.socket, sysid: int = 1, compid: int = m.MAV_COMP_ID_AUTOPILOT1) -> None:
        self.sock = sock
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.setblocking(False)
        self.mav = m.MAVLink(self, srcSystem=sysid, srcComponent=compid)
        self._rx = m.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._rx.robust_parsing = True
        self.stats = StreamStats()
        self._out = bytearray()
        self.closed = False

    @classmethod
    def connect(cls, url: str, timeout_s: float = 10.0, sysid: int = 1) -> MavStream:
        """Connect to a listening simulator, retrying until ``timeout_s`` (PX4 retries too)."""
        host, port = parse_tcp_url(url)
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                sock = socket.create_connection((host, port), timeout=1.0)
                return cls(sock, sysid)
            except OSError as e:
                if time.monotonic() >= deadline:
                    raise ConnectionError(f"no simulator at {url} after {timeout_s:g} s: {e}") from None
                time.sleep(0.1)

    def fileno(self) -> int:
        return self.sock.fileno()

    # pymavlink writes packed frames here
    def write(self, buf: bytes) -> None:
        self._out += buf

    def send(self, msg: m.MAVLink_message) -> None:
        """Queue and send one message (blocking until the kernel took all of it)."""
        msg._pack = pack_v2.__get__(msg)  # noqa: SLF001 - pymavlink's bytes, without its per-frame objects
        self.mav.send(msg)
        self.stats.tx_messages += 1
        self.flush()

    def flush(self) -> None:
        while self._out:
            try:
                sent = self.sock.send(self._out)
            except BlockingIOError:
                select.select([], [self.sock], [], 1.0)
                continue
            except OSError as e:
                self.closed = True
                raise StreamClosed(str(e)) from None
            del self._out[:sent]

    def receive(self, timeout_s: float = 0.0) -> list[m.MAVLink_message]:
        """The messages that arrived (waiting up to ``timeout_s`` for the first bytes)."""
        if timeout_s > 0 and not select.select([self.sock], [], [], timeout_s)[0]:
            return []
        try:
            data = self.sock.recv(READ_BYTES)
        except BlockingIOError:
            return []
        except OSError as e:
            self.closed = True
            raise StreamClosed(str(e)) from None
        if not data:
            self.closed = True
            raise StreamClosed("the peer closed the stream")
        try:
            msgs = self._rx.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - a parser exception is one more bad frame
            self.stats.rx_bad += 1
            msgs = []
        out = []
        for msg in msgs:
            t = msg.get_type()
            if t == "BAD_DATA":
                self.stats.rx_bad += 1
            elif t == "UNKNOWN" or msg.get_msgId() < 0:
                self.stats.rx_unknown += 1
            else:
                self.stats.rx_messages += 1
                out.append(msg)
        return out

    def close(self) -> None:
        self.closed = True
        try:
            self.sock.close()
        except OSError:
            pass


def listen(url: str) -> socket.socket:
    """A listening socket at ``tcp://HOST:PORT`` (the simulator's side)."""
    host, port = parse_tcp_url(url)
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind((host, port))
    srv.listen(1)
    return srv
