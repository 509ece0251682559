"""MAVLink 2 over UDP for one vehicle: links, framing, counters.

Links behave like PX4 SITL's: the vehicle binds a local loopback port and sends to a remote port
(``udp://127.0.0.1:14550`` for ground stations, ``udp://127.0.0.1:14540+N`` for MAVSDK-style API
clients), and answers every peer that writes to it. ``udpin://HOST:PORT`` instead binds that port
and waits for peers.

Every datagram is parsed on its own (a frame never spans datagrams on UDP): bad CRCs, truncated or
garbage frames and unknown message ids are counted and dropped, never acted upon. Outgoing, the
frames of one loop pass can share a datagram (:meth:`MavLink.hold` / :meth:`MavLink.flush`), as
PX4 packs its UDP link, and frames are packed by :func:`pack_v2` (pymavlink's ``_pack`` with the
same bytes, a fifth of the time). PX4's mode encoding is in :mod:`autopilot.mavlink.px4_modes`,
the geodesy of the local frame in :mod:`autopilot.mavlink.geodesy`.

A link may also be a byte stream (:class:`StreamLink`): a TCP server (``tcpin://HOST:PORT``, as
ArduPilot SITL serves 5760) or a serial port (``serial:///dev/ttyUSB0:57600``); its frames are cut
from the stream and then handled as datagrams are. :func:`open_link` picks the kind from the URL.
"""

from __future__ import annotations

import math
import socket
import struct
from dataclasses import dataclass
from types import MethodType
from urllib.parse import urlparse

from autopilot.dialect import vtol_formation as mavlink2

from .signing import SigningKey, Verifier, advance, enable_outgoing, split_frames

_HEADER_V2 = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_pymavlink_pack = mavlink2.MAVLink_message._pack  # noqa: SLF001


def pack_v2(self: mavlink2.MAVLink_message, mav: mavlink2.MAVLink, crc_extra: int, payload: bytes,
            force_mavlink1: bool = False) -> bytes:
    """MAVLink_message._pack for unsigned MAVLink 2 frames: the same bytes and message attributes as
    pymavlink's (tests/unit/test_mavlink_link.py compares them), without its per-frame objects; every
    other case goes to pymavlink's. Bound to each message this link sends (never patched into
    pymavlink's class: a ground station in the same process keeps pymavlink's own packing)."""
    if force_mavlink1 or mav.signing.sign_outgoing or mavlink2.mcrf4xx is None:
        return _pymavlink_pack(self, mav, crc_extra, payload, force_mavlink1)
    # MAVLink 2 drops the payload's trailing zero bytes, keeping at least one
    body = payload.rstrip(b"\0") or payload[:1]
    msg_id = self._header.msgId
    header = _HEADER_V2.pack(253, len(body), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent, msg_id & 0xFFFF,
                             msg_id >> 16)
    crc = mavlink2.mcrf4xx(header[1:] + body + bytes((crc_extra,)), 0xFFFF)
    self._payload = body
    self._header = mavlink2.MAVLink_header(msg_id, 0, 0, len(body), mav.seq, mav.srcSystem, mav.srcComponent)
    self._crc = crc
    frame = header + body + _CRC.pack(crc)
    self._msgbuf = bytearray(frame)
    return frame


# ----------------------------------------------------------------------------------- links
def parse_url(url: str) -> tuple[str, tuple[str, int]]:
    """``udp://h:p`` / ``udpout://h:p`` -> ("out", (h, p)); ``udpin://h:p`` -> ("in", (h, p))."""
    u = urlparse(url)
    if u.scheme not in ("udp", "udpout", "udpin") or not u.hostname or not u.port:
        raise ValueError(f"MAVLink URL must be udp://HOST:PORT, udpout://HOST:PORT or udpin://HOST:PORT; got {url!r}")
    return ("in" if u.scheme == "udpin" else "out"), (u.hostname, u.port)


MAX_DATAGRAM = 1200  # bytes of frames per datagram: below any loopback or Ethernet MTU


class _Sender:
    """File-like object pymavlink writes packed frames to: held for a shared datagram, or emitted."""

    def __init__(self, link: Link) -> None:
        self.link = link

    def write(self, buf: bytes) -> None:
        link = self.link
        if link.held is not None:
            if len(link.held) + len(buf) > MAX_DATAGRAM:
                link.flush()
                link.held = bytearray()
            link.held += buf
            return
        link.emit(buf)


MAX_PEERS = 8  # answered peers of one link (besides its configured remote): the most recent ones
PEER_TIMEOUT_S = 30.0  # a peer with no valid message for this long is no longer sent telemetry


@dataclass
class LinkStats:
    rx_packets: int = 0
    rx_bad: int = 0  # bad CRC, truncated, garbage
    rx_unknown: int = 0  # valid frame, unknown message id
    rx_handler_errors: int = 0  # a decoded message whose handling raised (bug guard)
    rx_refused_signing: int = 0  # unsigned, badly signed or replayed frames on a signed link


class Link:
    """What the vehicle needs of a MAVLink link: framing, counters, per-link stream intervals;
    the transport (``emit`` and the datagrams handed to ``parse_datagram``) is the subclass's."""

    def __init__(self, name: str, sysid: int, compid: int = mavlink2.MAV_COMP_ID_AUTOPILOT1) -> None:
        self.name = name
        self.mav = mavlink2.MAVLink(_Sender(self), srcSystem=sysid, srcComponent=compid)
        # parsing has its own pymavlink object: it never holds a key (signatures are checked here, by
        # autopilot.mavlink.signing, before a frame reaches pymavlink)
        self._rx = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._rx.robust_parsing = True
        self.signing: Verifier | None = None
        self.stats = LinkStats()
        self.tx_bytes = 0
        self.tx_errors = 0
        self.intervals_s: dict[int, float] = {}  # per-link SET_MESSAGE_INTERVAL overrides (<0: off)
        self.last_rx_wall: float = -math.inf
        self.peer_sysids: set[int] = set()
        self.held: bytearray | None = None  # frames waiting for flush() (hold() was called)

    def emit(self, buf: bytes) -> None:
        raise NotImplementedError

    def enable_signing(self, key: SigningKey, link_id: int) -> None:
        """Sign every frame sent, and accept only frames signed with ``key`` (but RADIO_STATUS)."""
        self.signing = Verifier(key)
        enable_outgoing(self.mav, key, link_id)

    def parse_datagram(self, data: bytes, addr, now_wall: float, out: list) -> int:
        """One datagram's frames -> ``out`` (valid messages); the rest counted and dropped. Returns
        how many valid messages it held."""
        self.last_rx_wall = now_wall
        if self.signing is not None:
            frames, junk = split_frames(data)
            if junk:
                self.stats.rx_bad += 1
            kept = [f for f in frames if self.signing.check(f) is None]
            self.stats.rx_refused_signing += len(frames) - len(kept)
            if not kept:
                return 0
            data = b"".join(kept)
        msgs, bad = parse_frames(self._rx, data)
        self.stats.rx_bad += bad
        n0 = len(out)
        for msg in msgs:
            if msg.get_type() == "UNKNOWN" or msg.get_msgId() < 0:
                self.stats.rx_unknown += 1
            else:
                self.stats.rx_packets += 1
                self.peer_sysids.add(msg.get_srcSystem())
                msg._link_addr = addr  # noqa: SLF001 - reply-to address
                out.append(msg)
        return len(out) - n0

    def send(self, msg: mavlink2.MAVLink_message) -> None:
        if self.signing is not None:
            advance(self.mav)
        msg._pack = MethodType(pack_v2, msg)  # noqa: SLF001 - this message only
        self.mav.send(msg)

    def hold(self) -> None:
        """Collect the frames sent from now on into datagrams of up to MAX_DATAGRAM bytes, sent by flush()."""
        if self.held is None:
            self.held = bytearray()

    def flush(self) -> None:
        """Send the held frames (one datagram per peer) and stop holding."""
        held, self.held = self.held, None
        if held:
            self.emit(bytes(held))

    def close(self) -> None:
        pass


class MavLink(Link):
    """One UDP MAVLink endpoint of a vehicle."""

    def __init__(self, name: str, url: str, sysid: int, compid: int = mavlink2.MAV_COMP_ID_AUTOPILOT1) -> None:
        super().__init__(name, sysid, compid)
        self.url = url
        direction, addr = parse_url(url)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        # where telemetry goes: the configured remote (always), and peers that sent a valid message
        # (the MAX_PEERS most recent, each until PEER_TIMEOUT_S without one)
        self.peers: dict[tuple[str, int], float] = {}
        if direction == "in":
            self.sock.bind(addr)
            self.fixed_peer = None
        else:
            self.sock.bind(("127.0.0.1", 0))
            self.fixed_peer = addr
        self.sock.setblocking(False)
        self.local_port = self.sock.getsockname()[1]
        self.remote = addr

    def fileno(self) -> int:
        return self.sock.fileno()

    def targets(self) -> list[tuple[str, int]]:
        """Where telemetry goes now."""
        out = [] if self.fixed_peer is None else [self.fixed_peer]
        return out + [p for p in self.peers if p != self.fixed_peer]

    def emit(self, buf: bytes) -> None:
        for peer in self.targets():
            try:
                self.sock.sendto(buf, peer)
                self.tx_bytes += len(buf)
            except OSError:
                self.tx_errors += 1

    def receive(self, now_wall: float, max_datagrams: int = 256) -> list[mavlink2.MAVLink_message]:
        """Drain the socket (at most ``max_datagrams`` per call: a flooding peer cannot hold the loop);
        returns the valid decoded messages, counting and dropping the rest."""
        out: list[mavlink2.MAVLink_message] = []
        for _ in range(max_datagrams):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            if self.parse_datagram(data, addr, now_wall, out):
                self._seen_peer(addr, now_wall)
        return out

    def _seen_peer(self, addr: tuple[str, int], now_wall: float) -> None:
        peers = self.peers
        peers.pop(addr, None)
        peers[addr] = now_wall  # most recent last
        for old in [p for p, t in peers.items() if now_wall - t > PEER_TIMEOUT_S]:
            del peers[old]
        while len(peers) > MAX_PEERS:
            del peers[next(iter(peers))]

    def close(self) -> None:
        self.sock.close()


class MemoryLink(Link):
    """A link in memory: ``feed()`` hands the vehicle frames as a client would send them,
    ``sent()`` returns what the vehicle sent since the last call, decoded. For unit tests and for
    embedding a vehicle in another program without sockets."""

    def __init__(self, name: str, sysid: int, client_sysid: int = 255,
                 client_compid: int = mavlink2.MAV_COMP_ID_MISSIONPLANNER) -> None:
        super().__init__(name, sysid)
        self.url = f"memory://{name}"
        self.local_port = 0
        self.remote = ("memory", 0)
        self.peers = {self.remote: math.inf}
        self.inbox: list[bytes] = []
        self.outbox: list[bytes] = []
        self.client = mavlink2.MAVLink(None, srcSystem=client_sysid, srcComponent=client_compid)
        self._reader = mavlink2.MAVLink(None)
        self._reader.robust_parsing = True
        self._unread: list[mavlink2.MAVLink_message] = []

    def emit(self, buf: bytes) -> None:
        self.outbox.append(bytes(buf))
        self.tx_bytes += len(buf)

    def feed(self, msg_or_bytes) -> None:
        """Queue one datagram: a message (packed as the client, MAVLink 2) or raw bytes."""
        if isinstance(msg_or_bytes, bytes | bytearray):
            self.inbox.append(bytes(msg_or_bytes))
        else:
            self.inbox.append(bytes(msg_or_bytes.pack(self.client)))
            self.client.seq = (self.client.seq + 1) % 256

    def receive(self, now_wall: float, max_datagrams: int = 256) -> list[mavlink2.MAVLink_message]:
        out: list[mavlink2.MAVLink_message] = []
        batch, self.inbox = self.inbox[:max_datagrams], self.inbox[max_datagrams:]
        for data in batch:
            self.parse_datagram(data, self.remote, now_wall, out)
        return out

    def sent(self, kind: str | None = None) -> list[mavlink2.MAVLink_message]:
        """The messages sent and not read yet (of type ``kind`` if given, which are then read), in order."""
        for data in self.outbox:
            self._unread += [x for x in self._reader.parse_buffer(data) or [] if x.get_type() != "BAD_DATA"]
        self.outbox = []
        out = [x for x in self._unread if kind is None or x.get_type() == kind]
        self._unread = [x for x in self._unread if not (kind is None or x.get_type() == kind)]
        return out


def parse_frames(parser: mavlink2.MAVLink, data: bytes, datagram: bool = True) -> tuple[list, int]:
    """The messages pymavlink's ``parser`` finds in ``data``, and how many malformed pieces it held
    (the parser raising, BAD_DATA frames, a datagram's unfinished frame). A datagram holds whole
    frames: what is left of one is dropped; a stream's rest stays in the parser for the next read.
    The vehicle's links, the ground station's and the companion's share it."""
    bad = 0
    try:
        msgs = parser.parse_buffer(data) or []
    except Exception:  # noqa: BLE001 - a parser exception is one more malformed piece
        msgs, bad = [], 1
    if datagram:
        if len(parser.buf) - parser.buf_index > 0:
            bad += 1  # a truncated frame at the end of the datagram
        parser.buf = bytearray()
        parser.buf_index = 0
        parser.expected_length = mavlink2.HEADER_LEN_V1 + 2
    good = [x for x in msgs if x.get_type() != "BAD_DATA"]
    return good, bad + len(msgs) - len(good)


def _frame_length(buf: bytearray, i: int) -> int:
    """The length of the MAVLink frame starting at ``buf[i]`` (a magic byte), 0 if its header is not
    all there yet."""
    if buf[i] == 0xFD:
        if len(buf) - i < 3:
            return 0
        return 12 + buf[i + 1] + (13 if buf[i + 2] & 0x01 else 0)
    if len(buf) - i < 2:
        return 0
    return 8 + buf[i + 1]


class StreamLink(Link):
    """A vehicle's MAVLink link over a byte stream: a TCP server with one peer at a time
    (``tcpin://HOST:PORT``) or a serial port (``serial://DEVICE:BAUD``). Frames are cut from the
    stream at their magic bytes (bytes between frames are counted as bad and dropped) and each is
    handled as a datagram (signature, parsing, counters)."""

    def __init__(self, name: str, url: str, sysid: int, compid: int = mavlink2.MAV_COMP_ID_AUTOPILOT1) -> None:
        from .connection import open_transport, parse_connection

        super().__init__(name, sysid, compid)
        ep = parse_connection(url)
        if ep.kind not in ("tcpin", "serial"):
            raise ValueError(f"a vehicle's stream link serves TCP (tcpin://) or a serial port, not {url!r}")
        self.url = url
        self.transport = open_transport(ep)
        self.local_port = getattr(self.transport, "local", ("", 0))[1]
        self._pending = bytearray()

    def fileno(self) -> int:
        return self.transport.fileno()

    def targets(self) -> list:
        return [] if self.transport.peer_fixed is None else [self.transport.peer_fixed]

    def emit(self, buf: bytes) -> None:
        self.transport.send(buf)
        self.tx_bytes += len(buf)

    def receive(self, now_wall: float, max_datagrams: int = 256) -> list[mavlink2.MAVLink_message]:
        out: list[mavlink2.MAVLink_message] = []
        for data, addr in self.transport.read():
            buf = self._pending
            buf += data
            i = 0
            while i < len(buf):
                if buf[i] not in (0xFD, 0xFE):
                    j = i
                    while j < len(buf) and buf[j] not in (0xFD, 0xFE):
                        j += 1
                    self.stats.rx_bad += 1  # a run of bytes that is no frame
                    i = j
                    continue
                n = _frame_length(buf, i)
                if n == 0 or len(buf) - i < n:
                    break  # the rest of this frame is still on its way
                self.parse_datagram(bytes(buf[i:i + n]), addr, now_wall, out)
                i += n
            del buf[:i]
        return out

    def close(self) -> None:
        self.transport.close()


def open_link(name: str, url: str, sysid: int) -> Link:
    """A vehicle's link for ``url``: UDP (``udp://``, ``udpout://``, ``udpin://``) or a stream
    (``tcpin://``, ``serial://``)."""
    if url.startswith(("tcpin:", "serial:", "/")):
        return StreamLink(name, url, sysid)
    return MavLink(name, url, sysid)
