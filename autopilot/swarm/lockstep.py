"""The lockstep clock's wire format (``sitl up --lockstep``): one place for both ends.

The clock (``sim.launcher.run_clock``) publishes GO(k, T_k) on ``sitl/SWARM/clock/go``: "fly to sim
time T_k (s)"; each vehicle answers DONE(k, sysid) on ``sitl/SWARM/clock/done/SYSID`` when it has
flown step k and published its samples (DONE(0) before the first GO means "ready"). Little-endian:
GO = uint32 k, float64 T_k; DONE = uint32 k, uint16 sysid.
"""

from __future__ import annotations

import math
import struct

GO = struct.Struct("<Id")
DONE = struct.Struct("<IH")


class ClockFormatError(ValueError):
    """A clock message that is not GO or DONE (counted and dropped by the receiver)."""


def go_key(swarm: str) -> str:
    return f"sitl/{swarm}/clock/go"


def done_key(swarm: str, sysid: int | str = "*") -> str:
    return f"sitl/{swarm}/clock/done/{sysid}"


def encode_go(k: int, t_k_s: float) -> bytes:
    return GO.pack(k, t_k_s)


def decode_go(data: bytes) -> tuple[int, float]:
    """-> (k, T_k in sim s); ClockFormatError on a wrong size or a non-finite time."""
    if len(data) != GO.size:
        raise ClockFormatError(f"GO has {len(data)} bytes, not {GO.size}")
    k, t = GO.unpack(data)
    if not math.isfinite(t) or t < 0:
        raise ClockFormatError(f"GO time {t} is not a finite sim time")
    return k, t


def encode_done(k: int, sysid: int) -> bytes:
    return DONE.pack(k, sysid)


def decode_done(data: bytes) -> tuple[int, int]:
    """-> (k, sysid); ClockFormatError on a wrong size."""
    if len(data) != DONE.size:
        raise ClockFormatError(f"DONE has {len(data)} bytes, not {DONE.size}")
    return DONE.unpack(data)
