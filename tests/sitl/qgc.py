"""A ground station that talks to the vehicle as QGroundControl does (its own sources: the request
coordinator's 1200 ms ack timeout and 3 sends, then 1000 ms for the message; SET_MODE validated
from the heartbeat, 3 sends 1.3 s apart; FTP with 1000 ms ack timeouts and 3 retries; PlanManager's
1500 ms / 250 ms timeouts and resends), over the project's MAVLink 2 dialect."""

from __future__ import annotations

import json
import math
import socket
import struct
import time
from collections import deque

from autopilot.dialect import vtol_formation as m
from autopilot.mavlink import ftp
from autopilot.mavlink.params_protocol import from_wire

NAN = math.nan
ACK_TIMEOUT_S = 1.2
ACK_SENDS = 3
MESSAGE_AFTER_ACK_S = 1.0
FTP_ACK_TIMEOUT_S = 1.0
FTP_RETRIES = 3
PLAN_ACK_TIMEOUT_S = 1.5
PLAN_ITEM_TIMEOUT_S = 0.25
PLAN_RESENDS = 6


class _Out:
    def __init__(self, q: Qgc) -> None:
        self.q = q

    def write(self, buf: bytes) -> None:
        if self.q.vehicle_addr is not None:
            self.q.sock.sendto(buf, self.q.vehicle_addr)


class Qgc:
    """Listens on the vehicle's ground-station port (udpin), answers to the first vehicle heard."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.02)
        self.vehicle_addr: tuple[str, int] | None = None
        self.mav = m.MAVLink(_Out(self), srcSystem=255, srcComponent=m.MAV_COMP_ID_MISSIONPLANNER)
        self.mav.robust_parsing = True
        self.parser = m.MAVLink(None)
        self.parser.robust_parsing = True
        self.inbox: deque = deque(maxlen=20000)
        self.last: dict[str, object] = {}
        self.sysid = 1
        self._hb_next = 0.0
        self.ftp_seq = 0

    # ------------------------------------------------------------------------------ transport
    def pump(self, seconds: float = 0.0) -> None:
        end = time.monotonic() + seconds
        while True:
            now = time.monotonic()
            if now >= self._hb_next and self.vehicle_addr is not None:  # QGC's 1 Hz GCS heartbeat
                self._hb_next = now + 1.0
                self.mav.heartbeat_send(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, m.MAV_MODE_MANUAL_ARMED, 0,
                                        m.MAV_STATE_ACTIVE)
            try:
                data, addr = self.sock.recvfrom(65535)
            except (TimeoutError, BlockingIOError):
                data = None
            if data:
                if self.vehicle_addr is None:
                    self.vehicle_addr = addr
                for msg in self.parser.parse_buffer(data) or []:
                    if msg.get_type() == "BAD_DATA":
                        continue
                    self.inbox.append(msg)
                    self.last[msg.get_type()] = msg
                    if msg.get_type() == "HEARTBEAT":
                        self.sysid = msg.get_srcSystem()
            if time.monotonic() >= end and not data:
                return

    def wait(self, kind: str | tuple, timeout: float, cond=None):
        """The next message of ``kind`` (after those already seen) for which cond holds, or None."""
        kinds = (kind,) if isinstance(kind, str) else kind
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            while self.inbox:
                msg = self.inbox.popleft()
                if msg.get_type() in kinds and (cond is None or cond(msg)):
                    return msg
            self.pump(0.01)
        return None

    def drain(self) -> None:
        self.pump(0.0)
        self.inbox.clear()

    def heartbeat(self, timeout: float = 30.0):
        return self.wait("HEARTBEAT", timeout)

    def close(self) -> None:
        self.sock.close()

    # ------------------------------------------------------------------------------ commands
    def command_long(self, cmd: int, *params: float, sends: int = 1, timeout: float = ACK_TIMEOUT_S) -> int | None:
        """COMMAND_LONG; QGC sends a non-request command once and waits 1200 ms for its ack."""
        p = list(params) + [0.0] * (7 - len(params))
        for attempt in range(sends):
            self.mav.command_long_send(self.sysid, 1, cmd, attempt, *p)
            ack = self.wait("COMMAND_ACK", timeout, cond=lambda a: a.command == cmd)
            if ack is not None:
                return ack.result
        return None

    def command_int(self, cmd: int, frame: int, p1: float, p2: float, p3: float, p4: float, x: int, y: int,
                    z: float) -> int | None:
        self.mav.command_int_send(self.sysid, 1, frame, cmd, 0, 0, p1, p2, p3, p4, x, y, z)
        ack = self.wait("COMMAND_ACK", ACK_TIMEOUT_S, cond=lambda a: a.command == cmd)
        return None if ack is None else ack.result

    def request_message(self, msg_id: int, p2: float = 0.0, kind: str | None = None):
        """REQUEST_MESSAGE as QGC's RequestMessageCoordinator sends it: (result, message)."""
        name = kind or m.mavlink_map[msg_id].msgname
        for attempt in range(ACK_SENDS):
            self.mav.command_long_send(self.sysid, 1, m.MAV_CMD_REQUEST_MESSAGE, attempt, msg_id, p2, 0, 0, 0, 0, 0)
            ack = None
            got = None
            end = time.monotonic() + ACK_TIMEOUT_S
            while time.monotonic() < end and ack is None:
                msg = self.wait(("COMMAND_ACK", name), max(0.01, end - time.monotonic()))
                if msg is None:
                    break
                if msg.get_type() == name:
                    got = msg  # before the ack: held until the ack comes
                elif msg.command == m.MAV_CMD_REQUEST_MESSAGE:
                    ack = msg
            if ack is None:
                continue
            if ack.result != m.MAV_RESULT_ACCEPTED:
                return ack.result, None
            if got is None:
                got = self.wait(name, MESSAGE_AFTER_ACK_S, cond=lambda x: True)
            return ack.result, got
        return None, None

    def set_mode(self, custom_mode: int) -> bool:
        """SET_MODE (QGC never uses DO_SET_MODE for PX4), validated from the heartbeat."""
        for _ in range(3):
            self.mav.set_mode_send(self.sysid, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode)
            if self.wait("HEARTBEAT", 1.3, cond=lambda h: h.custom_mode == custom_mode) is not None:
                return True
        return False

    # ------------------------------------------------------------------------------ FTP
    def _ftp(self, opcode: int, session: int = 0, offset: int = 0, data: bytes = b"", size: int | None = None):
        """One FTP request with QGC's retries; the replies with seq = request + 1 (a burst: several)."""
        for _ in range(FTP_RETRIES + 1):
            self.ftp_seq = (self.ftp_seq + 1) & 0xFFFF
            seq = self.ftp_seq
            payload = ftp.HEADER.pack(seq, session, opcode, len(data) if size is None else size, 0, 0, 0, offset)
            self.mav.file_transfer_protocol_send(0, self.sysid, 1, list((payload + data).ljust(ftp.PAYLOAD, b"\0")))
            r = self.wait("FILE_TRANSFER_PROTOCOL", FTP_ACK_TIMEOUT_S,
                          cond=lambda x, s=seq: ftp.parse(x.payload).seq == (s + 1) & 0xFFFF)
            if r is not None:
                reply = ftp.parse(r.payload)
                self.ftp_seq = reply.seq  # the next request is the last incoming + 1
                return reply
        raise TimeoutError(f"FTP opcode {opcode}: no answer")

    def ftp_download(self, path: str) -> bytes:
        """OpenFileRO, BurstReadFile until EOF (gaps read with ReadFile), ResetSessions: QGC's FTPManager."""
        r = self._ftp(ftp.OP_OPEN_RO, data=path.encode())
        if r.opcode != ftp.OP_ACK or r.size != 4:
            raise FileNotFoundError(f"{path}: FTP open refused (error {r.data[:1].hex()})")
        length = struct.unpack("<I", r.data[:4])[0]
        session = r.session
        buf = bytearray(length)
        have = 0
        offset = 0
        while offset < length:
            first = self._ftp(ftp.OP_BURST_READ, session, offset, size=ftp.DATA_MAX)
            pkt = first
            while True:
                if pkt.opcode == ftp.OP_NAK:
                    if pkt.data[:1] == bytes([ftp.ERR_EOF]):
                        offset = length
                        break
                    raise OSError(f"FTP burst read error {pkt.data[:1].hex()}")
                buf[pkt.offset:pkt.offset + pkt.size] = pkt.data[:pkt.size]
                have += pkt.size
                offset = pkt.offset + pkt.size
                if pkt.burst_complete or offset >= length:
                    break
                nxt = self.wait("FILE_TRANSFER_PROTOCOL", FTP_ACK_TIMEOUT_S)
                if nxt is None:
                    break
                pkt = ftp.parse(nxt.payload)
                self.ftp_seq = pkt.seq
        self._ftp(ftp.OP_RESET)
        if have != length:
            raise OSError(f"{path}: {have} of {length} bytes")
        return bytes(buf)

    def component_metadata(self) -> dict[int, object]:
        """COMPONENT_METADATA -> general.json -> each listed file (parsed JSON), by metadata type."""
        result, msg = self.request_message(m.MAVLINK_MSG_ID_COMPONENT_METADATA)
        if result != m.MAV_RESULT_ACCEPTED or msg is None:
            raise OSError(f"COMPONENT_METADATA refused: {result}")
        uri = msg.uri if isinstance(msg.uri, str) else msg.uri.decode()
        general = json.loads(self.ftp_download(uri[len("mftp:/"):]))
        out: dict[int, object] = {0: general}
        for entry in general["metadataTypes"]:
            out[entry["type"]] = json.loads(self.ftp_download(entry["uri"][len("mftp:/"):]))
        return out

    # ------------------------------------------------------------------------------ parameters
    def parameters(self) -> tuple[dict[str, tuple[float, int]], int | None]:
        """QGC's PX4 parameter load: _HASH_CHECK read (1 s), then PARAM_REQUEST_LIST (5 s, 4 resends),
        3 s without a PARAM_VALUE -> the missing indices re-read. -> ({name: (value, type)}, hash)."""
        self.mav.param_request_read_send(self.sysid, 1, b"_HASH_CHECK", -1)
        h = self.wait("PARAM_VALUE", 1.0, cond=lambda p: p.param_id == "_HASH_CHECK")
        hash_value = None if h is None else struct.unpack("<I", struct.pack("<f", h.param_value))[0]
        values: dict[int, tuple[str, float, int]] = {}
        count = None
        for _ in range(5):
            self.mav.param_request_list_send(self.sysid, 0)
            first = self.wait("PARAM_VALUE", 5.0, cond=lambda p: p.param_id != "_HASH_CHECK")
            if first is not None:
                break
        else:
            raise TimeoutError("vehicle did not respond to request for parameters")
        pv = first
        while True:
            count = pv.param_count
            values[pv.param_index] = (pv.param_id, from_wire(pv.param_value, pv.param_type), pv.param_type)
            if len(values) >= count:
                break
            pv = self.wait("PARAM_VALUE", 3.0, cond=lambda p: p.param_id != "_HASH_CHECK")
            if pv is None:
                for idx in [k for k in range(count) if k not in values][:10]:
                    self.mav.param_request_read_send(self.sysid, 1, b"", idx)
                pv = self.wait("PARAM_VALUE", 1.0, cond=lambda p: p.param_id != "_HASH_CHECK")
                if pv is None:
                    raise TimeoutError(f"parameters missing: {sorted(set(range(count)) - set(values))}")
        return {name: (v, t) for name, v, t in values.values()}, hash_value

    # ------------------------------------------------------------------------------ plans
    def download(self, mission_type: int) -> list:
        """MISSION_REQUEST_LIST -> MISSION_REQUEST_INT per item -> MISSION_ACK (PlanManager)."""
        cnt = None
        for _ in range(PLAN_RESENDS + 1):
            self.mav.mission_request_list_send(self.sysid, 1, mission_type)
            cnt = self.wait("MISSION_COUNT", PLAN_ACK_TIMEOUT_S, cond=lambda c: c.mission_type == mission_type)
            if cnt is not None:
                break
        if cnt is None:
            raise TimeoutError(f"no MISSION_COUNT for type {mission_type}")
        items = []
        for seq in range(cnt.count):
            for _ in range(PLAN_RESENDS + 1):
                self.mav.mission_request_int_send(self.sysid, 1, seq, mission_type)
                it = self.wait("MISSION_ITEM_INT", PLAN_ITEM_TIMEOUT_S, cond=lambda i, s=seq: i.seq == s)
                if it is not None:
                    items.append(it)
                    break
            else:
                raise TimeoutError(f"item {seq} of type {mission_type} not received")
        self.mav.mission_ack_send(self.sysid, 1, m.MAV_MISSION_ACCEPTED, mission_type)
        return items

    def upload(self, items: list[tuple], mission_type: int = 0) -> int:
        """Items (frame, command, p1..p4, lat_e7, lon_e7, alt) as QGC's plan editor writes them;
        answer the vehicle's MISSION_REQUEST(_INT)s with MISSION_ITEM_INT; -> the final MISSION_ACK type."""
        self.drain()
        for _ in range(PLAN_RESENDS + 1):
            self.mav.mission_count_send(self.sysid, 1, len(items), mission_type)
            first = self.wait(("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), PLAN_ACK_TIMEOUT_S)
            if first is not None:
                break
        else:
            raise TimeoutError("vehicle did not request item 0")
        msg = first
        while msg is not None:
            if msg.get_type() == "MISSION_ACK":
                return msg.type
            frame, cmd, p1, p2, p3, p4, x, y, z = items[msg.seq]
            self.mav.mission_item_int_send(self.sysid, 1, msg.seq, frame, cmd, int(msg.seq == 0), 1, p1, p2, p3,
                                           p4, x, y, z, mission_type)
            msg = self.wait(("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), PLAN_ACK_TIMEOUT_S)
        raise TimeoutError("vehicle failed to send final ack")
