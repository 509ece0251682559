"""Vehicle side of the formation-upload protocol (``autopilot/dialect/vtol_formation.xml``).

Modelled on the mission protocol: the ground station announces a formation (FORMATION_UPLOAD:
version, size, CRC-32, chunk count), the vehicle requests each chunk (FORMATION_REQUEST), checks
the CRC, parses and validates the text with the scenario parser (every condition of the theorem,
its own membership) and stages it (FORMATION_ACK stage UPLOAD). A FORMATION_COMMAND then commits
or aborts the staged version; only a committed version can be flown, and only when a START
naming it (or 0, "the active one") arrives; START and STOP take a common wall-clock time.

Pure bookkeeping: the vehicle process sends and receives; this class says what to send.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field

from autopilot.dialect import vtol_formation as m
from autopilot.scenario import ScenarioError, parse_text

REQUEST_RETRY_S = 0.25
MAX_RETRIES = 12
# chunks asked for ahead of the one that arrived (the mission protocol asks for one at a time: a
# round trip per 200 bytes, for every vehicle of a swarm at once, was most of an upload's time)
REQUEST_WINDOW = 8
_CHUNK_FIELDS = m.MAVLink_formation_chunk_message
# bytes of formation text per FORMATION_CHUNK: the dialect's data[] length (vtol_formation.xml)
CHUNK_BYTES = dict(zip(_CHUNK_FIELDS.ordered_fieldnames, _CHUNK_FIELDS.array_lengths, strict=True))["data"]
MAX_CHUNKS = 2000  # 400 kB of text: far beyond any formation file


def split_chunks(data: bytes) -> list[bytes]:
    """The formation text as the FORMATION_CHUNKs carry it (at least one, possibly empty)."""
    return [data[k:k + CHUNK_BYTES] for k in range(0, len(data), CHUNK_BYTES)] or [b""]


def chunk_message(target_system: int, version: int, seq: int, chunk: bytes) -> m.MAVLink_formation_chunk_message:
    """FORMATION_CHUNK ``seq`` of ``version`` (data zero-padded to CHUNK_BYTES)."""
    return m.MAVLink_formation_chunk_message(target_system, 1, version, seq, len(chunk),
                                             list(chunk.ljust(CHUNK_BYTES, b"\0")))


@dataclass
class Transfer:
    version: int
    size: int
    crc32: int
    count: int
    chunks: dict[int, bytes] = field(default_factory=dict)
    next_retry: float = 0.0
    retries: int = 0
    asked: int = 0  # chunks 0..asked-1 have been requested

    def missing(self) -> int | None:
        for k in range(self.count):
            if k not in self.chunks:
                return k
        return None

    def ask_more(self) -> list:
        """FORMATION_REQUESTs for the next chunks not yet asked for, up to REQUEST_WINDOW ahead of
        the first missing one."""
        first = self.missing()
        if first is None:
            return []
        out = []
        while self.asked < min(self.count, first + REQUEST_WINDOW):
            out.append(m.MAVLink_formation_request_message(255, 0, self.version, self.asked))
            self.asked += 1
        return out


class FormationReceiver:
    """Transfers, the staged formation and the active one (as scenario objects)."""

    def __init__(self, sysid: int) -> None:
        self.sysid = sysid
        self.transfer: Transfer | None = None
        self.staged: tuple[int, object, str] | None = None  # (version, scenario, text)
        self.active: tuple[int, object, str] | None = None
        self.refusals: list[str] = []  # the reasons of refused uploads, in full, not yet reported

    def on_upload(self, msg, now: float) -> list:
        """FORMATION_UPLOAD: start (or restart) a transfer; returns the messages to send."""
        if msg.version == 0 or msg.count == 0 or msg.size > CHUNK_BYTES * msg.count or msg.count > MAX_CHUNKS:
            return [self._ack(msg.version, m.FORMATION_STAGE_UPLOAD, m.FORMATION_RESULT_INVALID,
                              "bad upload header")]
        self.transfer = Transfer(msg.version, msg.size, msg.crc32, msg.count, next_retry=now + REQUEST_RETRY_S)
        return self.transfer.ask_more()

    def on_chunk(self, msg, now: float) -> list:
        t = self.transfer
        if t is None or msg.version != t.version or not (0 <= msg.seq < t.count) or msg.len > CHUNK_BYTES:
            return []
        t.chunks[msg.seq] = bytes(msg.data[: msg.len])
        t.retries = 0
        t.next_retry = now + REQUEST_RETRY_S
        if t.missing() is not None:
            return t.ask_more()
        self.transfer = None
        text = b"".join(t.chunks[k] for k in range(t.count))
        if len(text) != t.size or zlib.crc32(text) != t.crc32:
            return [self._ack(t.version, m.FORMATION_STAGE_UPLOAD, m.FORMATION_RESULT_BAD_CRC,
                              f"crc/size mismatch ({len(text)} bytes)")]
        result, why, scn = self.validate(text)
        if result == m.FORMATION_RESULT_ACCEPTED:
            self.staged = (t.version, scn, text.decode())
        else:
            self.refusals.append(why)  # in full (the ACK carries 50 characters): the vehicle says it
        return [self._ack(t.version, m.FORMATION_STAGE_UPLOAD, result, why)]

    def validate(self, text: bytes) -> tuple[int, str, object]:
        try:
            scn = parse_text(text, source="upload")
        except ScenarioError as e:
            # the field is the ACK's 50 characters' worth least: the reason first when it is long
            return m.FORMATION_RESULT_INVALID, str(e) if len(str(e)) <= 50 else f"{e.message} ({e.field})", None
        except ValueError as e:
            return m.FORMATION_RESULT_INVALID, str(e), None
        bad = [v for v in scn.verdicts if not v.passed]
        if bad:
            return m.FORMATION_RESULT_INVALID, f"{bad[0].equation}: {bad[0].detail}", None
        if not scn.law.formation:
            return m.FORMATION_RESULT_INVALID, f"{scn.law.name} is not a formation law", None
        if self.sysid not in [v.vid for v in scn.vehicles]:
            return m.FORMATION_RESULT_NOT_MEMBER, f"sysid {self.sysid} not in the formation", None
        return m.FORMATION_RESULT_ACCEPTED, "", scn

    def tick(self, now: float) -> list:
        """Re-request the missing chunks (those asked for, REQUEST_WINDOW at most); give the transfer
        up after MAX_RETRIES."""
        t = self.transfer
        if t is None or now < t.next_retry:
            return []
        t.retries += 1
        if t.retries > MAX_RETRIES:
            self.transfer = None
            return [self._ack(t.version, m.FORMATION_STAGE_UPLOAD, m.FORMATION_RESULT_TIMEOUT, "upload stalled")]
        t.next_retry = now + REQUEST_RETRY_S
        lost = [k for k in range(t.asked) if k not in t.chunks][:REQUEST_WINDOW]
        return [m.MAVLink_formation_request_message(255, 0, t.version, k) for k in lost] + t.ask_more()

    def commit(self, version: int) -> tuple[int, str]:
        if self.active is not None and self.active[0] == version and (self.staged is None
                                                                      or self.staged[0] != version):
            return m.FORMATION_RESULT_ACCEPTED, "already active"  # a repeated COMMIT
        if self.staged is None or self.staged[0] != version:
            return m.FORMATION_RESULT_NO_SUCH_VERSION, f"version {version} not staged"
        self.active, self.staged = self.staged, None
        return m.FORMATION_RESULT_ACCEPTED, ""

    def abort(self, version: int) -> tuple[int, str]:
        if self.staged is not None and self.staged[0] == version:
            self.staged = None
        return m.FORMATION_RESULT_ACCEPTED, ""

    def _ack(self, version: int, stage: int, result: int, text: str):
        return m.MAVLink_formation_ack_message(255, 0, version, stage, result, text[:50].encode())


def wall_to_sim(t_wall: float, now_wall: float, now_sim: float, speed: float) -> float:
    """The sim time (s) at which this vehicle's clock will read wall time ``t_wall``."""
    if not math.isfinite(t_wall):
        return now_sim
    return now_sim + (t_wall - now_wall) * speed
