"""The formation bus's packet: one schema, versioned and time-stamped, defined once.

A vehicle publishes, per batch of control periods, the variables its theorem exchanges: k samples
of d float64 values, each stamped with the swarm's sim time (s), after a header (schema version,
law id, law version, sender sysid, sequence number, wall send time). Little-endian. :func:`parse` refuses what
is not such a packet (BusFormatError); :func:`plausible` refuses non-finite or absurd values.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from autopilot.control.jit import njit

SCHEMA_VERSION = 3
# version, law id (autopilot.control.registry.stable_law_id, 31 bits), law version (32 bits of its
# sources' hash: autopilot.control.laws.law_version), sender sysid, seq, wall send time (s), samples
# k, values per sample d; then k x (sim time, d values), little-endian float64
_HEADER = struct.Struct("<BIIHIdBB")
MAX_ABS_VALUE = 1.0e5  # metres or m/s: anything larger is not a vehicle state


class BusFormatError(ValueError):
    """A packet that is not a formation-bus sample (counted and dropped by the receiver)."""


@dataclass(frozen=True)
class Packet:
    """A decoded packet: k samples of d values, stamped in the swarm's sim time (s)."""

    sysid: int
    law_id: int
    law_version: int
    seq: int
    wall_t: float
    sim_t: np.ndarray  # (k,)
    values: np.ndarray  # (k, d)


_FLOATS: dict[int, struct.Struct] = {}


def _floats(n: int) -> struct.Struct:
    """The (cached) struct of n little-endian float64."""
    st = _FLOATS.get(n)
    if st is None:
        st = _FLOATS[n] = struct.Struct(f"<{n}d")
    return st


def encode(law_id: int, law_version: int, sysid: int, seq: int, wall_t: float, sim_t: np.ndarray,
           values: np.ndarray) -> bytes:
    """One packet of k time-stamped samples of d values (the batch a vehicle computed) of law
    ``law_id`` at ``law_version``."""
    values = np.asarray(values, dtype=float).reshape(len(sim_t), -1)
    k, d = values.shape
    body = np.empty((k, d + 1), dtype="<f8")
    body[:, 0] = sim_t
    body[:, 1:] = values
    return _HEADER.pack(SCHEMA_VERSION, law_id, law_version, sysid, seq & 0xFFFFFFFF, wall_t, k, d) + body.tobytes()


def _header(buf: bytes) -> tuple[int, int, int, int, float, int, int]:
    """(law_id, law_version, sysid, seq, wall_t, k, d) of a packet whose length matches them."""
    if len(buf) < _HEADER.size:
        raise BusFormatError(f"short packet ({len(buf)} bytes)")
    version, law_id, law_version, sysid, seq, wall_t, k, d = _HEADER.unpack_from(buf)
    if version != SCHEMA_VERSION:
        raise BusFormatError(f"schema version {version}, expected {SCHEMA_VERSION}")
    if k == 0 or len(buf) != _HEADER.size + 8 * k * (d + 1):
        raise BusFormatError(f"length {len(buf)} does not match {k} samples of {d} values")
    return law_id, law_version, sysid, seq, wall_t, k, d


def parse(buf: bytes) -> tuple[int, int, int, int, float, int, int, tuple[float, ...]]:
    """(law_id, law_version, sysid, seq, wall_t, k, d, the k*(d+1) floats: stamp then d values per
    sample); BusFormatError if the packet is malformed."""
    law_id, law_version, sysid, seq, wall_t, k, d = _header(buf)
    return law_id, law_version, sysid, seq, wall_t, k, d, _floats(k * (d + 1)).unpack_from(buf, _HEADER.size)


def parse_body(buf: bytes) -> tuple[int, int, int, int, float, int, int, np.ndarray]:
    """As :func:`parse`, the samples as an array (k, d + 1): the stamp, then the d values (the
    receiver's path: no Python float per value)."""
    law_id, law_version, sysid, seq, wall_t, k, d = _header(buf)
    body = np.frombuffer(buf, dtype="<f8", offset=_HEADER.size).reshape(k, d + 1).astype(float)
    return law_id, law_version, sysid, seq, wall_t, k, d, body


def decode(buf: bytes) -> Packet:
    law_id, law_version, sysid, seq, wall_t, k, d, body = parse_body(buf)
    return Packet(sysid, law_id, law_version, seq, wall_t, body[:, 0].copy(), body[:, 1:].copy())


def plausible(stamps: Sequence[float], rows: Sequence[Sequence[float]]) -> bool:
    """Finite stamps and, in every row, finite values within MAX_ABS_VALUE (NaN fails every comparison)."""
    return all(map(math.isfinite, stamps)) and all(-MAX_ABS_VALUE <= v <= MAX_ABS_VALUE for r in rows for v in r)


@njit
def _plausible_body(body: np.ndarray, max_abs: float) -> bool:
    for s in range(body.shape[0]):
        if not math.isfinite(body[s, 0]):
            return False
        for c in range(1, body.shape[1]):
            if not (-max_abs <= body[s, c] <= max_abs):
                return False
    return True


def plausible_body(body: np.ndarray) -> bool:
    """:func:`plausible` of a packet's samples (k, d + 1) as :func:`parse_body` gives them."""
    return bool(_plausible_body(body, MAX_ABS_VALUE))
