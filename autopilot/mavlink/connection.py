"""MAVLink connection strings as MAVSDK and MAVProxy take them, and the transports behind them.

Accepted (MAVSDK's form first, pymavlink's and MAVProxy's after):

================================  ============================================================
``udpin://HOST:PORT``             bind HOST:PORT (0: any free port) and listen; reply to whoever spoke
``udpout://HOST:PORT``            send to HOST:PORT from an ephemeral port; hear the replies
``udp://HOST:PORT``               MAVSDK's old form: an empty host or 0.0.0.0 listens, else sends
``tcp://HOST:PORT``               a TCP client (``tcpout://`` the same)
``tcpin://HOST:PORT``             a TCP server, one peer at a time
``serial:///dev/ttyUSB0:57600``   a serial port at a baud rate (``serial://COM3:57600``)
``udpin:HOST:PORT`` ...           pymavlink's ``udpin:``, ``udpout:``, ``udp:`` (listens), ``tcp:``,
                                  ``tcpin:``, and a device path with ``,BAUD`` or ``:BAUD``
================================  ============================================================

A transport hands out ``(bytes, peer)`` pairs: datagrams (a frame never spans two) or pieces of
a byte stream (frames span reads: the reader keeps what is left). ``send(frame, peer)`` writes a
frame to a peer heard before (UDP in), or to the one peer there is. Nothing here parses MAVLink.
"""

from __future__ import annotations

import contextlib
import re
import select
import socket
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass

KINDS = ("udpin", "udpout", "tcp", "tcpin", "serial")
READ_BYTES = 65536


@dataclass(frozen=True)
class Endpoint:
    """A parsed connection string: ``kind`` one of KINDS; ``host``/``port`` for UDP and TCP,
    ``device``/``baud`` for a serial port."""

    kind: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 57600

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"serial://{self.device}:{self.baud}"
        return f"{self.kind}://{self.host}:{self.port}"


def _host_port(rest: str, url: str) -> tuple[str, int]:
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) < 65536:
        raise ValueError(f"connection {url!r}: expected HOST:PORT with a port 0-65535")
    return host.strip("[]"), int(port)


def parse_connection(url: str) -> Endpoint:
    """A connection string (module docstring) -> its Endpoint; anything else is a ValueError that
    says what is accepted."""
    u = url.strip()
    m = re.fullmatch(r"([a-z_]+)(://|:)(.*)", u)
    if m is None:
        if u.startswith("/") or re.fullmatch(r"COM\d+([,:]\d+)?", u):
            m = re.fullmatch(r"(.+?)(?:[,:](\d+))?", u)
            return Endpoint("serial", device=m.group(1), baud=int(m.group(2) or 57600))
        raise ValueError(f"connection {url!r}: expected udpin://HOST:PORT, udpout://HOST:PORT, tcp://HOST:PORT, "
                         "tcpin://HOST:PORT or serial:///dev/DEVICE:BAUD")
    scheme, sep, rest = m.groups()
    if scheme in ("serial", "serial_flowcontrol"):
        sm = re.fullmatch(r"(.+?)(?::(\d+))?", rest)
        if sm is None or not sm.group(1):
            raise ValueError(f"connection {url!r}: expected serial:///dev/DEVICE:BAUD")
        return Endpoint("serial", device=sm.group(1), baud=int(sm.group(2) or 57600))
    host, port = _host_port(rest, url)
    if scheme == "udp":  # MAVSDK: empty host or 0.0.0.0 listens; pymavlink's udp: listens too
        kind = "udpin" if sep == ":" or host in ("", "0.0.0.0") else "udpout"
    elif scheme in ("udpin", "udpout", "tcpin"):
        kind = scheme
    elif scheme in ("tcp", "tcpout"):
        kind = "tcp"
    else:
        raise ValueError(f"connection {url!r}: unknown scheme {scheme!r}; known: udpin, udpout, udp, tcp, tcpin, "
                         "serial")
    if kind in ("udpout", "tcp") and (host in ("", "0.0.0.0") or port == 0):
        raise ValueError(f"connection {url!r}: {kind} needs the peer's address and port, not "
                         f"{host or 'an empty host'}:{port}")
    return Endpoint(kind, host or "0.0.0.0", port)


class Transport(ABC):
    """A connection's bytes (module docstring). ``stream``: pieces of a byte stream, else datagrams.
    Its kinds are the classes below; :func:`open_transport` picks one."""

    stream = False
    peer_fixed: tuple | None = None  # the one peer there is (udpout, tcp, serial), else None

    @abstractmethod
    def fileno(self) -> int:
        """The descriptor to wait on in ``select`` (-1: none now)."""

    @abstractmethod
    def read(self) -> list[tuple[bytes, tuple]]:
        """What has arrived, without waiting: (bytes, peer) pairs."""

    @abstractmethod
    def send(self, frame: bytes, peer: tuple | None = None) -> None:
        """Write ``frame`` to ``peer`` (or the one peer there is); a failure drops it."""

    def wait(self, timeout_s: float) -> bool:
        """Block until something is readable or ``timeout_s`` has passed."""
        return bool(select.select([self], [], [], max(0.0, timeout_s))[0])

    @abstractmethod
    def close(self) -> None:
        """Release the socket or port."""


class UdpTransport(Transport):
    """``udpin``: bound where the peers send; ``udpout``: an ephemeral port that sends to one peer."""

    def __init__(self, ep: Endpoint) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if ep.kind == "udpin":
            self.sock.bind((ep.host, ep.port))
        else:
            # the reply comes back to this port; bound on loopback when the peer is there
            self.sock.bind(("127.0.0.1" if ep.host.startswith("127.") or ep.host == "localhost" else "0.0.0.0", 0))
            self.peer_fixed = (socket.gethostbyname(ep.host), ep.port)
        self.sock.setblocking(False)
        self.local = self.sock.getsockname()

    def fileno(self) -> int:
        return self.sock.fileno()

    def read(self) -> list[tuple[bytes, tuple]]:
        out = []
        for _ in range(1024):
            try:
                data, addr = self.sock.recvfrom(READ_BYTES)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # ICMP port unreachable of an earlier send (udpout to nobody yet)
                continue
            if self.peer_fixed is None or addr == self.peer_fixed:
                out.append((data, addr))
        return out

    def send(self, frame: bytes, peer: tuple | None = None) -> None:
        target = self.peer_fixed or peer
        if target is not None:
            with contextlib.suppress(OSError):
                self.sock.sendto(frame, target)

    def close(self) -> None:
        self.sock.close()


class TcpTransport(Transport):
    """``tcp``: a client of HOST:PORT (connected within ``timeout_s``); ``tcpin``: a server on
    HOST:PORT with one peer at a time (a second waits in the backlog until the first leaves)."""

    stream = True

    def __init__(self, ep: Endpoint, timeout_s: float = 10.0) -> None:
        self.ep = ep
        self.conn: socket.socket | None = None
        self.listener: socket.socket | None = None
        if ep.kind == "tcpin":
            self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.listener.bind((ep.host, ep.port))
            self.listener.listen(4)
            self.listener.setblocking(False)
            self.local = self.listener.getsockname()
            return
        end = time.monotonic() + timeout_s
        while True:
            try:
                self._use(socket.create_connection((ep.host, ep.port), timeout=max(0.1, end - time.monotonic())))
                break
            except OSError as e:
                if time.monotonic() >= end:
                    raise ConnectionError(f"no MAVLink server at {ep}: {e}") from None
                time.sleep(0.2)
        self.peer_fixed = (ep.host, ep.port)

    def _use(self, conn: socket.socket) -> None:
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.setblocking(False)
        self.conn = conn
        self.local = conn.getsockname()

    def fileno(self) -> int:
        if self.conn is not None:
            return self.conn.fileno()
        if self.listener is not None:
            return self.listener.fileno()
        return -1

    def read(self) -> list[tuple[bytes, tuple]]:
        if self.conn is None:
            if self.listener is None:
                return []
            try:
                conn, addr = self.listener.accept()
            except (BlockingIOError, InterruptedError):
                return []
            self._use(conn)
            self.peer_fixed = addr
        try:
            data = self.conn.recv(READ_BYTES)
        except (BlockingIOError, InterruptedError):
            return []
        except OSError:
            data = b""
        if not data:  # the peer left: a server takes the next, a client is closed
            self.conn.close()
            self.conn = None
            if self.listener is None:
                raise ConnectionError(f"{self.ep}: the peer closed the connection")
            return []
        return [(data, self.peer_fixed)]

    def send(self, frame: bytes, peer: tuple | None = None) -> None:
        if self.conn is None:
            return
        try:
            self.conn.sendall(frame)
        except BlockingIOError:
            pass  # the peer is not reading: drop rather than stall the loop
        except OSError:
            self.conn.close()
            self.conn = None

    def close(self) -> None:
        for s in (self.conn, self.listener):
            if s is not None:
                s.close()


class SerialTransport(Transport):
    """A serial port (pyserial) at a baud rate."""

    stream = True

    def __init__(self, ep: Endpoint) -> None:
        try:
            import serial  # pyserial: only a serial connection needs it
        except ImportError:
            raise ValueError("a serial connection needs pyserial (pip install pyserial)") from None
        try:
            self.port = serial.Serial(ep.device, ep.baud, timeout=0, write_timeout=0)
        except (OSError, serial.SerialException) as e:
            raise ConnectionError(f"{ep}: {e}") from None
        self.peer_fixed = (ep.device, ep.baud)

    def fileno(self) -> int:
        return self.port.fileno()

    def read(self) -> list[tuple[bytes, tuple]]:
        data = self.port.read(self.port.in_waiting or 1)
        return [(bytes(data), self.peer_fixed)] if data else []

    def send(self, frame: bytes, peer: tuple | None = None) -> None:
        with contextlib.suppress(Exception):
            self.port.write(frame)

    def close(self) -> None:
        self.port.close()


def open_transport(url: str | Endpoint, timeout_s: float = 10.0) -> Transport:
    """The transport of a connection string (a TCP client waits up to ``timeout_s`` for its server)."""
    ep = url if isinstance(url, Endpoint) else parse_connection(url)
    if ep.kind in ("udpin", "udpout"):
        return UdpTransport(ep)
    if ep.kind in ("tcp", "tcpin"):
        return TcpTransport(ep, timeout_s)
    return SerialTransport(ep)
