"""Shared secrets: key files, and the message authentication code of the formation bus.

A key file holds a passphrase on its first line (or ``hex:`` and 64 hex digits, a raw key); the key
is its sha256 (32 bytes), as MAVProxy and QGroundControl derive MAVLink signing keys. A key file
must not be readable by group or others (mode 0600). Keys are never printed (:class:`Secret`'s repr
hides them).

The bus appends to every packet (state samples, lockstep GO and DONE) the first MAC_LEN bytes of
HMAC-SHA256(swarm key, packet): a session without the swarm's key cannot inject anything a vehicle
uses. Every vehicle of the swarm holds the same key, so this authenticates the swarm, not one
vehicle within it (a vehicle that holds the key could speak for another; the key expression's sysid
must match the packet's, which stops mistakes, not a member turned hostile).
"""

from __future__ import annotations

import hashlib
import hmac
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path

MAC_LEN = 16


class BusAuthError(ValueError):
    """A packet without a valid MAC (counted and dropped by the receiver)."""


@dataclass(frozen=True)
class Secret:
    """32 bytes of key material (never printed)."""

    key: bytes = field(repr=False)

    def __post_init__(self) -> None:
        if len(self.key) != 32:
            raise ValueError("a key has 32 bytes")

    @classmethod
    def from_passphrase(cls, passphrase: str) -> Secret:
        if not passphrase:
            raise ValueError("empty passphrase")
        return cls(hashlib.sha256(passphrase.encode("utf-8")).digest())

    @classmethod
    def from_file(cls, path: Path) -> Secret:
        """The key of a key file; refused if group or others may read it."""
        path = Path(path)
        st = os.stat(path)
        if st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise ValueError(f"key file {path} is readable by others (mode {stat.S_IMODE(st.st_mode):o}): "
                             f"chmod 600 {path}")
        lines = path.read_text(encoding="utf-8").splitlines()
        line = lines[0].strip() if lines else ""
        if line.startswith("hex:"):
            try:
                return cls(bytes.fromhex(line[4:]))
            except ValueError:
                raise ValueError(f"key file {path}: 'hex:' must be followed by 64 hex digits") from None
        return cls.from_passphrase(line)

    def mac(self, data: bytes) -> bytes:
        return hmac.new(self.key, data, hashlib.sha256).digest()[:MAC_LEN]

    def seal(self, data: bytes) -> bytes:
        """``data`` with its MAC appended."""
        return data + self.mac(data)

    def open(self, sealed: bytes) -> bytes:
        """The data of a sealed packet; BusAuthError if its MAC is missing or wrong."""
        if len(sealed) < MAC_LEN:
            raise BusAuthError("packet shorter than its MAC")
        data, tag = sealed[:-MAC_LEN], sealed[-MAC_LEN:]
        if not hmac.compare_digest(self.mac(data), tag):
            raise BusAuthError("bad MAC")
        return data


def write_key_file(path: Path, text: str) -> None:
    """A new key file holding ``text`` (mode 0600 from the start, written atomically)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text + "\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
