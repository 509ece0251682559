"""The lockstep clock's wire format (``sitl up --lockstep``): one place for both ends.

The clock (``sim.swarm.launcher.run_clock``) publishes GO(k, T_k) on ``sitl/SWARM/clock/go``: "fly to sim
time T_k (s)"; each vehicle answers DONE(k, sysid) on ``sitl/SWARM/clock/done/SYSID`` when it has
flown step k and published its samples (DONE(0) before the first GO means "ready"). Little-endian:
GO = uint32 k, float64 T_k; DONE = uint32 k, uint16 sysid; with the swarm's key, each followed by
its MAC (:mod:`autopilot.swarm.auth`).
"""

from __future__ import annotations

import math
import struct

from .auth import BusAuthError, Secret

GO = struct.Struct("<Id")
DONE = struct.Struct("<IH")


class ClockFormatError(ValueError):
    """A clock message that is not GO or DONE (counted and dropped by the receiver)."""


def go_key(swarm: str) -> str:
    return f"sitl/{swarm}/clock/go"


def done_key(swarm: str, sysid: int | str = "*") -> str:
    return f"sitl/{swarm}/clock/done/{sysid}"


def _open(data: bytes, key: Secret | None) -> bytes:
    if key is None:
        return data
    try:
        return key.open(data)
    except BusAuthError as e:
        raise ClockFormatError(f"clock message refused: {e}") from None


def encode_go(k: int, t_k_s: float, key: Secret | None = None) -> bytes:
    data = GO.pack(k, t_k_s)
    return data if key is None else key.seal(data)


def decode_go(data: bytes, key: Secret | None = None) -> tuple[int, float]:
    """-> (k, T_k in sim s); ClockFormatError on a wrong size, a non-finite time or (with the
    swarm's key) a missing or wrong MAC."""
    data = _open(data, key)
    if len(data) != GO.size:
        raise ClockFormatError(f"GO has {len(data)} bytes, not {GO.size}")
    k, t = GO.unpack(data)
    if not math.isfinite(t) or t < 0:
        raise ClockFormatError(f"GO time {t} is not a finite sim time")
    return k, t


def encode_done(k: int, sysid: int, key: Secret | None = None) -> bytes:
    data = DONE.pack(k, sysid)
    return data if key is None else key.seal(data)


def decode_done(data: bytes, key: Secret | None = None) -> tuple[int, int]:
    """-> (k, sysid); ClockFormatError on a wrong size or (with the swarm's key) a bad MAC."""
    data = _open(data, key)
    if len(data) != DONE.size:
        raise ClockFormatError(f"DONE has {len(data)} bytes, not {DONE.size}")
    return DONE.unpack(data)
