"""MAVLink 2 message signing (mavlink.io "Message signing"), verified in the order the C library
and the specification use: the signature first, then the timestamp, and only a correctly signed
frame moves a stream's timestamp.

pymavlink's ``check_signature`` stores a stream's timestamp *before* it compares the signature: one
forged frame stamped far in the future locks every genuine frame of that (link, system, component)
out as a replay. This module verifies raw frames itself and hands pymavlink only the frames it
accepted (with no key on the parsing side, pymavlink takes signed frames as they are).

Keys: 32 bytes, ``sha256(passphrase)`` as MAVProxy's ``signing key PASSPHRASE`` and
QGroundControl derive them. A key file holds the passphrase (one line); it must not be readable by
group or others (mode 0600). A key is never logged: :class:`SigningKey`'s repr hides it.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
import time
from dataclasses import dataclass

from autopilot.swarm.auth import Secret

EPOCH_2015 = 1420070400  # the signing timestamp counts 10 us units since 2015-01-01 00:00 UTC
NEW_STREAM_BEHIND = 6_000_000  # a new stream may start at most 1 minute behind the local timestamp
STX_V2 = 0xFD
STX_V1 = 0xFE
IFLAG_SIGNED = 0x01
SIGNATURE_LEN = 13  # link id (1) + timestamp (6) + signature (6)
# Messages a signed vehicle accepts unsigned (the specification's example, as ArduPilot): the radio's
# own status, which the radio cannot sign
UNSIGNED_OK = frozenset({109})  # RADIO_STATUS
SETUP_SIGNING_ID = 256


def timestamp_now() -> int:
    """The signing timestamp of the wall clock now (10 us units since 2015)."""
    return int((max(time.time(), EPOCH_2015) - EPOCH_2015) * 100_000)


class SigningKey(Secret):
    """A 32-byte MAVLink signing key (never printed); key files as :class:`autopilot.swarm.auth.Secret`."""

    def sign(self, frame_without_signature: bytes, link_id: int, timestamp: int) -> bytes:
        """The 13 signature bytes for a frame (header through CRC) with the signed flag set."""
        tail = struct.pack("<BQ", link_id, timestamp)[:7]
        digest = hashlib.sha256(self.key + frame_without_signature + tail).digest()[:6]
        return tail + digest

    @property
    def secret(self) -> bytes:
        return self.key


def split_frames(data: bytes) -> tuple[list[bytes], int]:
    """A datagram -> (its complete MAVLink 1/2 frames, bytes that are not part of one)."""
    frames = []
    i, junk, n = 0, 0, len(data)
    while i < n:
        stx = data[i]
        if stx == STX_V2 and i + 10 <= n:
            length = data[i + 1]
            size = 10 + length + 2 + (SIGNATURE_LEN if data[i + 2] & IFLAG_SIGNED else 0)
        elif stx == STX_V1 and i + 6 <= n:
            size = 6 + data[i + 1] + 2
        else:
            i += 1
            junk += 1
            continue
        if i + size > n:
            junk += n - i
            break
        frames.append(data[i:i + size])
        i += size
    return frames, junk


def frame_msgid(frame: bytes) -> int:
    if frame[0] == STX_V2:
        return frame[7] | frame[8] << 8 | frame[9] << 16
    return frame[5]


@dataclass
class SigningStats:
    accepted: int = 0
    unsigned: int = 0  # unsigned (or MAVLink 1) frames refused
    bad_signature: int = 0
    replayed: int = 0  # a timestamp not newer than its stream's, or a new stream too far behind


class Verifier:
    """Incoming frames of one link under a key: which may pass, per (link id, system, component) stream."""

    def __init__(self, key: SigningKey) -> None:
        self.key = key
        self.streams: dict[tuple[int, int, int], int] = {}
        self.stats = SigningStats()
        self.local_timestamp = timestamp_now()

    def check(self, frame: bytes) -> str | None:
        """None if the frame may be used, else why not ("unsigned", "bad signature", "replay")."""
        if frame[0] != STX_V2 or not frame[2] & IFLAG_SIGNED:
            if frame_msgid(frame) in UNSIGNED_OK:
                return None
            self.stats.unsigned += 1
            return "unsigned"
        body, sig = frame[:-SIGNATURE_LEN], frame[-SIGNATURE_LEN:]
        link_id = sig[0]
        ts = int.from_bytes(sig[1:7], "little")
        expected = self.key.sign(body, link_id, ts)
        if not hmac.compare_digest(expected[7:], sig[7:]):
            self.stats.bad_signature += 1
            return "bad signature"  # nothing of the frame is trusted, its timestamp included
        stream = (link_id, frame[5], frame[6])
        last = self.streams.get(stream)
        self.local_timestamp = max(self.local_timestamp, timestamp_now())
        if (last is not None and ts <= last) or (last is None and ts + NEW_STREAM_BEHIND < self.local_timestamp):
            self.stats.replayed += 1
            return "replay"
        self.streams[stream] = ts
        self.local_timestamp = max(self.local_timestamp, ts)
        self.stats.accepted += 1
        return None


def enable_outgoing(mav, key: SigningKey, link_id: int) -> None:
    """Sign every frame ``mav`` (a pymavlink MAVLink) packs from now on; keep its timestamp at least the
    wall clock's with :func:`advance`."""
    mav.signing.secret_key = key.secret
    mav.signing.link_id = link_id
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = timestamp_now()


def advance(mav) -> None:
    """The outgoing timestamp never behind the wall clock (pymavlink adds 1 per frame only)."""
    now = timestamp_now()
    if mav.signing.timestamp < now:
        mav.signing.timestamp = now
