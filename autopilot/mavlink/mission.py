"""The vehicle side of the MAVLink mission protocol: upload, download, clear, set current.

Upload (MISSION_COUNT -> MISSION_REQUEST_INT / MISSION_ITEM_INT ... -> MISSION_ACK) builds the new
mission aside and replaces the stored one only when the last item has arrived and every item is
valid, so a failed or abandoned upload leaves the previous mission in place. Requests are retried
on timeout (the vehicle drives the upload, as the protocol says).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.dialect import vtol_formation as m

SUPPORTED_NAV = {m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_TAKEOFF, m.MAV_CMD_NAV_LAND, m.MAV_CMD_NAV_RETURN_TO_LAUNCH}
SUPPORTED_DO = {m.MAV_CMD_DO_CHANGE_SPEED}
GLOBAL_FRAMES = {
    m.MAV_FRAME_GLOBAL, m.MAV_FRAME_GLOBAL_INT, m.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
}
REQUEST_TIMEOUT_S = 0.5
REQUEST_RETRIES = 6


@dataclass
class Item:
    """One stored item, as MISSION_ITEM_INT carries it (x, y in degE7 for global frames)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float


def validate_item(it: Item) -> str | None:
    """None if the vehicle can fly this item, else why not (becomes a MISSION_ACK error)."""
    if it.command in SUPPORTED_DO:
        return None
    if it.command not in SUPPORTED_NAV:
        return f"command {it.command} not supported"
    if it.frame not in GLOBAL_FRAMES and it.frame != m.MAV_FRAME_LOCAL_NED:
        return f"frame {it.frame} not supported"
    if it.command in (m.MAV_CMD_NAV_WAYPOINT,) and not (math.isfinite(it.z) and abs(it.z) < 10000):
        return f"item {it.seq}: altitude {it.z} invalid"
    if it.frame in GLOBAL_FRAMES and it.command == m.MAV_CMD_NAV_WAYPOINT:
        if not (-90e7 <= it.x <= 90e7 and -180e7 <= it.y <= 180e7) or (it.x == 0 and it.y == 0):
            return f"item {it.seq}: latitude/longitude {it.x}, {it.y} invalid"
    return None


class MissionServer:
    """Holds the mission and runs the protocol; ``send`` is called with a built message."""

    def __init__(self, mav: m.MAVLink) -> None:
        self.mav = mav  # only used to build messages (encode), never to send
        self.items: list[Item] = []
        self.current = 0
        self.version = 0  # bumped on every accepted change
        self._up: list[Item] | None = None
        self._up_count = 0
        self._up_link = None
        self._up_target = (0, 0)
        self._up_deadline = 0.0
        self._up_retries = 0
        self.uploads_failed = 0

    # -------------------------------------------------------------------------------- messages
    def handle(self, msg, link, now: float) -> list[str]:
        """Process one mission-protocol message from ``link``; returns STATUSTEXT-worthy notes."""
        t = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", 0)
        notes: list[str] = []
        if t == "MISSION_COUNT":
            if mtype != m.MAV_MISSION_TYPE_MISSION:
                link.send(self.mav.mission_ack_encode(src[0], src[1], m.MAV_MISSION_ACCEPTED if msg.count == 0
                                                      else m.MAV_MISSION_UNSUPPORTED, mtype))
                return notes
            if msg.count == 0:
                self.items, self.current = [], 0
                self.version += 1
                link.send(self.mav.mission_ack_encode(src[0], src[1], m.MAV_MISSION_ACCEPTED, 0))
                return ["mission cleared"]
            if msg.count > 1000:
                link.send(self.mav.mission_ack_encode(src[0], src[1], m.MAV_MISSION_NO_SPACE, 0))
                return notes
            self._up, self._up_count, self._up_link, self._up_target = [], msg.count, link, src
            self._request(now)
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            if self._up is None or link is not self._up_link or mtype != m.MAV_MISSION_TYPE_MISSION:
                return notes
            if msg.seq != len(self._up):
                self._request(now)  # duplicate or out of order: ask again for the one we need
                return notes
            if t == "MISSION_ITEM_INT":
                x, y = int(msg.x), int(msg.y)
            else:
                x, y = int(round(msg.x * 1e7)), int(round(msg.y * 1e7))
            item = Item(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1, msg.param2,
                        msg.param3, msg.param4, x, y, float(msg.z))
            err = validate_item(item)
            if err is not None:
                code = m.MAV_MISSION_UNSUPPORTED if "supported" in err else m.MAV_MISSION_INVALID
                link.send(self.mav.mission_ack_encode(src[0], src[1], code, 0))
                self._up = None
                self.uploads_failed += 1
                return [f"mission refused: {err}"]
            self._up.append(item)
            if len(self._up) == self._up_count:
                self.items, self.current = self._up, 0
                self.version += 1
                self._up = None
                link.send(self.mav.mission_ack_encode(src[0], src[1], m.MAV_MISSION_ACCEPTED, 0))
                notes.append(f"mission of {len(self.items)} items accepted")
            else:
                self._request(now)
        elif t == "MISSION_REQUEST_LIST":
            count = len(self.items) if mtype == m.MAV_MISSION_TYPE_MISSION else 0
            link.send(self.mav.mission_count_encode(src[0], src[1], count, mtype))
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if mtype != m.MAV_MISSION_TYPE_MISSION or not (0 <= msg.seq < len(self.items)):
                link.send(self.mav.mission_ack_encode(src[0], src[1], m.MAV_MISSION_INVALID_SEQUENCE, mtype))
                return notes
            it = self.items[msg.seq]
            cur = 1 if it.seq == self.current else 0
            if t == "MISSION_REQUEST_INT":
                link.send(self.mav.mission_item_int_encode(src[0], src[1], it.seq, it.frame, it.command, cur,
                                                           it.autocontinue, it.param1, it.param2, it.param3,
                                                           it.param4, it.x, it.y, it.z, 0))
            else:
                link.send(self.mav.mission_item_encode(src[0], src[1], it.seq, it.frame, it.command, cur,
                                                       it.autocontinue, it.param1, it.param2, it.param3, it.param4,
                                                       it.x / 1e7, it.y / 1e7, it.z, 0))
        elif t == "MISSION_CLEAR_ALL":
            if mtype in (m.MAV_MISSION_TYPE_MISSION, m.MAV_MISSION_TYPE_ALL):
                self.items, self.current = [], 0
                self.version += 1
                notes.append("mission cleared")
            link.send(self.mav.mission_ack_encode(src[0], src[1], m.MAV_MISSION_ACCEPTED, mtype))
        elif t == "MISSION_SET_CURRENT":
            if 0 <= msg.seq < len(self.items):
                self.current = msg.seq
                self.version += 1
            link.send(self.mav.mission_current_encode(self.current))
        return notes

    def _request(self, now: float) -> None:
        self._up_deadline = now + REQUEST_TIMEOUT_S
        self._up_retries = 0
        self._send_request()

    def _send_request(self) -> None:
        assert self._up is not None
        s, c = self._up_target
        self._up_link.send(self.mav.mission_request_int_encode(s, c, len(self._up), 0))

    def tick(self, now: float) -> list[str]:
        """Retry a pending request, or give the upload up (keeping the old mission)."""
        if self._up is None or now < self._up_deadline:
            return []
        if self._up_retries >= REQUEST_RETRIES:
            s, c = self._up_target
            self._up_link.send(self.mav.mission_ack_encode(s, c, m.MAV_MISSION_OPERATION_CANCELLED, 0))
            self._up = None
            self.uploads_failed += 1
            return ["mission upload timed out; previous mission kept"]
        self._up_retries += 1
        self._up_deadline = now + REQUEST_TIMEOUT_S
        self._send_request()
        return []
