"""The MAVLink parameter protocol, PX4's way: PARAM_REQUEST_LIST / _READ / PARAM_SET -> PARAM_VALUE.

Integer parameters travel as MAV_PARAM_TYPE_INT32 with their bits in the float field (PX4's
bytewise encoding, which QGroundControl, MAVSDK and MAVProxy decode for a PX4 autopilot); the
others as REAL32. A PARAM_SET is decoded by the type it carries (a REAL32 set of an integer
parameter, as plain pymavlink scripts send it, is taken by value), validated against the table
and the vehicle's conditions, and answered with the value kept (the old one when refused, with a
STATUSTEXT saying why); the other links hear the change too. ``_HASH_CHECK`` (QGroundControl's
parameter cache) is answered with the CRC32 QGroundControl computes over the sorted names and
value bytes, so a reconnecting QGC can skip the download.
"""

from __future__ import annotations

import math
import struct
import zlib
from collections.abc import Callable

from autopilot.dialect import vtol_formation as m
from autopilot.flight.params import BY_NAME, ParamDef, ParamStore

HASH_CHECK = "_HASH_CHECK"
INT_TYPES = {m.MAV_PARAM_TYPE_INT32, m.MAV_PARAM_TYPE_INT16, m.MAV_PARAM_TYPE_INT8, m.MAV_PARAM_TYPE_UINT32,
             m.MAV_PARAM_TYPE_UINT16, m.MAV_PARAM_TYPE_UINT8}
_F = struct.Struct("<f")
_I = struct.Struct("<i")
_U = struct.Struct("<I")


def param_type(d: ParamDef) -> int:
    return m.MAV_PARAM_TYPE_INT32 if d.integer else m.MAV_PARAM_TYPE_REAL32


def to_wire(d: ParamDef, value: float) -> float:
    """The PARAM_VALUE float field for ``value`` (an integer's int32 bits, bytewise)."""
    if d.integer:
        return _F.unpack(_I.pack(int(value)))[0]
    return float(value)


def from_wire(wire: float, ptype: int) -> float:
    """A PARAM_VALUE / PARAM_SET value field of type ``ptype`` -> the number it carries."""
    if ptype in INT_TYPES:
        raw = _F.pack(wire)
        return float(_U.unpack(raw)[0] if ptype in (m.MAV_PARAM_TYPE_UINT32, m.MAV_PARAM_TYPE_UINT16,
                                                   m.MAV_PARAM_TYPE_UINT8) else _I.unpack(raw)[0])
    return float(wire)


def _crc32_raw(data: bytes, state: int) -> int:
    """CRC-32 (reflected, 0xEDB88320) without the initial and final inversion: QGC's and PX4's crc32part."""
    return zlib.crc32(data, state ^ 0xFFFFFFFF) ^ 0xFFFFFFFF


def params_hash(store: ParamStore) -> int:
    """QGroundControl's parameter-cache hash: over the names in sorted order, each name's bytes then
    its 4 value bytes as sent (int32 or float32)."""
    h = 0
    for name in sorted(store.values):
        d = BY_NAME[name]
        h = _crc32_raw(name.encode(), h)
        v = store.values[name]
        h = _crc32_raw(_I.pack(int(v)) if d.integer else _F.pack(v), h)
    return h


class ParamProtocol:
    """Serves ``store`` on the vehicle's links. ``validate(name, value)`` vetoes a value in range
    that the vehicle cannot take (a reason, or None); ``on_change(name)`` applies an accepted one;
    ``say(severity, text)`` reports."""

    def __init__(self, store: ParamStore, links: list, validate: Callable[[str, float], str | None],
                 on_change: Callable[[str], None], say: Callable[[int, str], None]) -> None:
        self.store = store
        self.links = links
        self.validate = validate
        self.on_change = on_change
        self.say = say
        self.names = list(store.values)
        self.index = {name: k for k, name in enumerate(self.names)}

    def value_message(self, mav: m.MAVLink, name: str):
        d = BY_NAME[name]
        return mav.param_value_encode(name.encode(), to_wire(d, self.store[name]), param_type(d), len(self.names),
                                      self.index[name])

    def hash_message(self, mav: m.MAVLink):
        h = _F.unpack(_U.pack(params_hash(self.store)))[0]
        return mav.param_value_encode(HASH_CHECK.encode(), h, m.MAV_PARAM_TYPE_UINT32, len(self.names), 65535)

    def handle(self, msg, link) -> None:
        """PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET from ``link``."""
        t = msg.get_type()
        if t == "PARAM_REQUEST_LIST":
            # PX4 sends _HASH_CHECK first: QGroundControl's newest loader waits for it as the first
            # PARAM_VALUE (within 1 s) and loads its cache on a match; older ones take it anywhere
            link.send(self.hash_message(link.mav))
            for name in self.names:
                link.send(self.value_message(link.mav, name))
        elif t == "PARAM_REQUEST_READ":
            if msg.param_index < 0 or msg.param_index == 65535:
                if msg.param_id == HASH_CHECK:
                    link.send(self.hash_message(link.mav))
                elif msg.param_id in self.store.values:
                    link.send(self.value_message(link.mav, msg.param_id))
            elif msg.param_index < len(self.names):
                link.send(self.value_message(link.mav, self.names[msg.param_index]))
        elif t == "PARAM_SET":
            self._set(msg, link)

    def _set(self, msg, link) -> None:
        name = msg.param_id
        if name == HASH_CHECK:
            return  # QGC: "my cache matches, stop streaming" (we stream only on request)
        if name not in self.store.values:
            self.say(m.MAV_SEVERITY_WARNING, f"unknown parameter {name}")
            return
        value = from_wire(msg.param_value, msg.param_type)
        if not math.isfinite(value):
            reason = f"{name}: {value} is not finite"
            ok = False
        else:
            ok, _kept, reason = self.store.set(name, value, self.validate)
        if ok:
            self.on_change(name)
        else:
            self.say(m.MAV_SEVERITY_WARNING, reason)
        link.send(self.value_message(link.mav, name))  # the sender first, then every other link
        for ln in self.links:
            if ln is not link:
                ln.send(self.value_message(ln.mav, name))
