"""MAVLink FTP, read-only, over files the vehicle makes in memory (component metadata).

FILE_TRANSFER_PROTOCOL payload (251 bytes): uint16 seq, uint8 session, uint8 opcode, uint8 size,
uint8 req_opcode, uint8 burst_complete, uint8 padding, uint32 offset, data[239]. A reply carries
seq = request seq + 1 and the request's opcode in req_opcode; errors are a Nak with the error code
in data[0]. Supported: ListDirectory, OpenFileRO, ReadFile, BurstReadFile, CalcFileCRC32,
TerminateSession, ResetSessions; anything that writes is refused (FileProtected), other opcodes
UnknownCommand (MAVSDK's newer ListDirectoryWithTime, 16, then falls back to ListDirectory).
ListDirectory as PX4's ``_workList``: the entries from ``offset`` (an entry count), ``D<name>\0``
for a folder and ``F<name>\t<size>\0`` for a file, as many as fit in one reply; past the end
the Nak EOF; a path that is no folder FileNotFound.
A file that does not exist is FileNotFound at once: MAVProxy asks for ``@PARAM/param.pck`` first
and falls back to PARAM_REQUEST_LIST a second after that answer (about 10 s without one).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from autopilot.dialect import vtol_formation as m

HEADER = struct.Struct("<HBBBBBBI")  # seq, session, opcode, size, req_opcode, burst_complete, padding, offset
DATA_MAX = 239
PAYLOAD = HEADER.size + DATA_MAX  # 251

OP_NONE, OP_TERMINATE, OP_RESET, OP_LIST, OP_OPEN_RO, OP_READ = 0, 1, 2, 3, 4, 5
OP_CREATE, OP_WRITE, OP_REMOVE, OP_MKDIR, OP_RMDIR, OP_OPEN_WO, OP_TRUNCATE, OP_RENAME = 6, 7, 8, 9, 10, 11, 12, 13
OP_CRC32, OP_BURST_READ, OP_ACK, OP_NAK = 14, 15, 128, 129
WRITE_OPS = {OP_CREATE, OP_WRITE, OP_REMOVE, OP_MKDIR, OP_RMDIR, OP_OPEN_WO, OP_TRUNCATE, OP_RENAME}
ERR_FAIL, ERR_INVALID_SESSION, ERR_NO_SESSIONS, ERR_EOF = 1, 4, 5, 6
ERR_UNKNOWN_COMMAND, ERR_FILE_PROTECTED, ERR_FILE_NOT_FOUND = 7, 9, 10
MAX_SESSIONS = 4
BURST_PACKETS = 64  # data packets per BurstReadFile before burst_complete (15 kB)


@dataclass(frozen=True)
class Request:
    seq: int
    session: int
    opcode: int
    size: int
    req_opcode: int
    burst_complete: int
    offset: int
    data: bytes


def parse(payload: bytes | list[int]) -> Request:
    raw = bytes(payload)
    if len(raw) < HEADER.size:
        raise ValueError(f"FTP payload of {len(raw)} bytes")
    seq, session, opcode, size, req_op, burst, _pad, offset = HEADER.unpack_from(raw)
    data = raw[HEADER.size:HEADER.size + min(size, DATA_MAX)]
    return Request(seq, session, opcode, size, req_op, burst, offset, data)


def pack(seq: int, session: int, opcode: int, req_opcode: int, offset: int = 0, data: bytes = b"",
         burst_complete: int = 0) -> list[int]:
    body = HEADER.pack(seq & 0xFFFF, session, opcode, len(data), req_opcode, burst_complete, 0, offset) + data
    return list(body.ljust(PAYLOAD, b"\0"))


def listing(paths: Iterable[str], files: Callable[[str], bytes | None], folder: str) -> list[bytes] | None:
    """The entries of ``folder`` ('' or '/' the root) in a tree of file ``paths``: folders first,
    then files, each sorted; None if ``folder`` is no folder of the tree."""
    folder = folder.strip("/")
    prefix = folder + "/" if folder else ""
    dirs: set[str] = set()
    names: dict[str, int] = {}
    for path in paths:
        path = path.strip("/")
        if not path.startswith(prefix):
            continue
        rest = path[len(prefix):]
        head, sep, _ = rest.partition("/")
        if sep:
            dirs.add(head)
        elif head:
            names[head] = len(files(path) or b"")
    if folder and not dirs and not names:
        return None
    return [b"D" + d.encode() for d in sorted(dirs)] + [f"F{n}\t{size}".encode() for n, size in sorted(names.items())]


class FtpServer:
    """Serves ``files(path) -> bytes | None`` (path without its leading '/'), the tree of the paths
    ``paths()`` gives."""

    def __init__(self, files: Callable[[str], bytes | None], paths: Callable[[], Iterable[str]] = lambda: ()) -> None:
        self.files = files
        self.paths = paths
        self.sessions: dict[int, bytes] = {}
        self.requests = 0
        self.naks = 0

    def handle(self, msg, mav: m.MAVLink) -> list:
        """One FILE_TRANSFER_PROTOCOL request -> the replies (already encoded messages)."""
        self.requests += 1
        try:
            r = parse(msg.payload)
        except ValueError:
            return []
        dst = (msg.get_srcSystem(), msg.get_srcComponent())
        out: list[list[int]] = []

        def ack(data: bytes = b"", session: int = r.session, offset: int = 0) -> None:
            out.append(pack(r.seq + 1, session, OP_ACK, r.opcode, offset, data))

        def nak(code: int) -> None:
            self.naks += 1
            out.append(pack(r.seq + 1, r.session, OP_NAK, r.opcode, 0, bytes([code])))

        op = r.opcode
        if op == OP_OPEN_RO:
            path = r.data.split(b"\0", 1)[0].decode(errors="replace").lstrip("/")
            content = self.files(path)
            if content is None:
                nak(ERR_FILE_NOT_FOUND)
            elif len(self.sessions) >= MAX_SESSIONS:
                nak(ERR_NO_SESSIONS)
            else:
                sid = next(k for k in range(256) if k not in self.sessions)
                self.sessions[sid] = content
                ack(struct.pack("<I", len(content)), session=sid)
        elif op in (OP_READ, OP_BURST_READ):
            content = self.sessions.get(r.session)
            if content is None:
                nak(ERR_INVALID_SESSION)
            elif r.offset >= len(content):
                nak(ERR_EOF)
            elif op == OP_READ:
                ack(content[r.offset:r.offset + min(r.size or DATA_MAX, DATA_MAX)], offset=r.offset)
            else:
                off, seq = r.offset, r.seq + 1
                for k in range(BURST_PACKETS):
                    chunk = content[off:off + DATA_MAX]
                    last = k == BURST_PACKETS - 1 or off + len(chunk) >= len(content)
                    out.append(pack(seq, r.session, OP_ACK, OP_BURST_READ, off, chunk, 1 if last else 0))
                    seq += 1
                    off += len(chunk)
                    if last:
                        break
        elif op == OP_CRC32:
            path = r.data.split(b"\0", 1)[0].decode(errors="replace").lstrip("/")
            content = self.files(path)
            if content is None:
                nak(ERR_FILE_NOT_FOUND)
            else:
                ack(struct.pack("<I", zlib.crc32(content)))
        elif op == OP_TERMINATE:
            if self.sessions.pop(r.session, None) is None:
                nak(ERR_INVALID_SESSION)
            else:
                ack()
        elif op == OP_RESET:
            self.sessions.clear()
            ack()
        elif op in WRITE_OPS:
            nak(ERR_FILE_PROTECTED)
        elif op == OP_LIST:
            folder = r.data.split(b"\0", 1)[0].decode(errors="replace")
            entries = listing(self.paths(), self.files, folder)
            if entries is None:
                nak(ERR_FILE_NOT_FOUND)
            else:
                data = b""
                for e in entries[r.offset:]:
                    if len(data) + len(e) + 2 > DATA_MAX:
                        break
                    data += e + b"\0"
                if data:
                    ack(data, offset=r.offset)
                else:
                    nak(ERR_EOF)
        else:
            nak(ERR_UNKNOWN_COMMAND)
        return [mav.file_transfer_protocol_encode(0, dst[0], dst[1], p) for p in out]
