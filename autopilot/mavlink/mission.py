"""The vehicle side of the MAVLink mission protocol: upload, download, clear, set current; and the
conversion of stored items into the flight software's local-NED mission.

Upload (MISSION_COUNT -> MISSION_REQUEST_INT / MISSION_ITEM_INT ... -> MISSION_ACK) builds the new
mission aside and replaces the stored one only when the last item has arrived and every item is
valid, so a failed or abandoned upload leaves the previous mission in place. Requests are retried
on timeout (the vehicle drives the upload, as the protocol says).

Items as QGroundControl's plan editor and MAVSDK write them: TAKEOFF, WAYPOINT (hold time),
LOITER_TIME, LOITER_UNLIM, LAND, RETURN_TO_LAUNCH, DELAY, DO_CHANGE_SPEED, in the global frames
(altitude AMSL or above home), LOCAL_NED, or MAV_FRAME_MISSION for items without a position.
Terrain-relative frames are refused (no terrain model). Altitudes must be finite and within
MAX_ALT_M of home.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from autopilot.dialect import vtol_formation as m
from autopilot.flight.geofence import Fence
from autopilot.flight.modes import MissionItem

POSITIONED = {m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_LOITER_TIME, m.MAV_CMD_NAV_LOITER_UNLIM}  # need lat/lon
SUPPORTED_NAV = POSITIONED | {m.MAV_CMD_NAV_TAKEOFF, m.MAV_CMD_NAV_LAND, m.MAV_CMD_NAV_RETURN_TO_LAUNCH,
                              m.MAV_CMD_NAV_DELAY}
SUPPORTED_DO = {m.MAV_CMD_DO_CHANGE_SPEED}
RELATIVE_FRAMES = {m.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
GLOBAL_FRAMES = {m.MAV_FRAME_GLOBAL, m.MAV_FRAME_GLOBAL_INT} | RELATIVE_FRAMES
TERRAIN_FRAMES = {m.MAV_FRAME_GLOBAL_TERRAIN_ALT, m.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
MAX_ALT_M = 1000.0  # an item's altitude above (or below) home beyond this is refused
HOME_AMSL_RANGE_M = (-500.0, 9000.0)  # an AMSL altitude must lie here to be one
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


def validate_item(it: Item, home_alt_m: float) -> str | None:
    """None if the vehicle can fly this item, else why not (becomes a MISSION_ACK error)."""
    where = f"item {it.seq}"
    if it.command not in SUPPORTED_NAV | SUPPORTED_DO:
        return f"{where}: command {it.command} not supported"
    params = (it.param1, it.param2, it.param3)
    if it.command == m.MAV_CMD_DO_CHANGE_SPEED:
        if not all(math.isfinite(v) for v in params[:2]) or int(it.param1) not in (0, 1, 2, 3):
            return f"{where}: change speed needs speed type 0..3 and a finite speed"
        return None
    if it.frame in TERRAIN_FRAMES:
        return f"{where}: frame {it.frame} (terrain) not supported"
    if it.frame not in GLOBAL_FRAMES | {m.MAV_FRAME_LOCAL_NED, m.MAV_FRAME_MISSION}:
        return f"{where}: frame {it.frame} not supported"
    if it.command in (m.MAV_CMD_NAV_LOITER_TIME, m.MAV_CMD_NAV_DELAY, m.MAV_CMD_NAV_WAYPOINT) and not (
            math.isfinite(it.param1) and 0 <= it.param1 <= 86400):
        if not (it.command == m.MAV_CMD_NAV_DELAY and it.param1 == -1):
            return f"{where}: time {it.param1} s invalid"
        return f"{where}: a delay until a time of day is not supported"
    if it.command in (m.MAV_CMD_NAV_RETURN_TO_LAUNCH, m.MAV_CMD_NAV_DELAY):
        return None  # no position
    if it.frame == m.MAV_FRAME_MISSION:
        if it.command in POSITIONED or it.command == m.MAV_CMD_NAV_TAKEOFF:
            return f"{where}: command {it.command} needs a position frame, got MAV_FRAME_MISSION"
        return None
    if it.command != m.MAV_CMD_NAV_LAND:
        if not math.isfinite(it.z):
            return f"{where}: altitude {it.z} not finite"
        above = it.z if it.frame in RELATIVE_FRAMES else (-it.z if it.frame == m.MAV_FRAME_LOCAL_NED
                                                          else it.z - home_alt_m)
        if it.frame in (m.MAV_FRAME_GLOBAL, m.MAV_FRAME_GLOBAL_INT) and not (
                HOME_AMSL_RANGE_M[0] <= it.z <= HOME_AMSL_RANGE_M[1]):
            return f"{where}: altitude {it.z:g} m AMSL out of range"
        if abs(above) > MAX_ALT_M:
            return f"{where}: altitude {above:g} m above home out of range (|h| <= {MAX_ALT_M:g})"
        if it.command == m.MAV_CMD_NAV_TAKEOFF and above <= 0:
            return f"{where}: takeoff altitude {above:g} m above home must be > 0"
    if it.frame in GLOBAL_FRAMES:
        if not (-90e7 <= it.x <= 90e7 and -180e7 <= it.y <= 180e7):
            return f"{where}: latitude/longitude {it.x}, {it.y} invalid"
        if it.command in POSITIONED and it.x == 0 and it.y == 0:
            return f"{where}: latitude/longitude 0, 0"
    return None


def to_mission_items(items: list[Item], home, home_ned_m: np.ndarray, takeoff_alt_m: float,
                     rtl_alt_m: float) -> list[MissionItem]:
    """Stored items -> the flight software's mission in local NED about home (``home``: the
    geodetic origin; ``home_ned_m``: where RTL and takeoff happen). A takeoff or land item without
    lat/lon (0, 0 or MAV_FRAME_MISSION) acts where the vehicle is (takeoff: above home)."""
    out: list[MissionItem] = []
    last_d = float(home_ned_m[2]) - takeoff_alt_m
    for it in items:
        cmd = it.command
        if cmd == m.MAV_CMD_DO_CHANGE_SPEED:
            if it.param2 != -1 and it.param2 > 0:
                out.append(MissionItem("speed", np.full(3, np.nan), it.seq, speed_m_s=float(it.param2),
                                       speed_kind=int(it.param1)))
            continue
        if cmd == m.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            out.append(MissionItem("rtl", np.array([home_ned_m[0], home_ned_m[1], home_ned_m[2] - rtl_alt_m]), it.seq))
            continue
        if cmd == m.MAV_CMD_NAV_DELAY:
            out.append(MissionItem("delay", np.full(3, np.nan), it.seq, hold_s=float(it.param1)))
            continue
        no_xy = it.frame == m.MAV_FRAME_MISSION or (it.frame in GLOBAL_FRAMES and it.x == 0 and it.y == 0)
        if it.frame == m.MAV_FRAME_LOCAL_NED:
            n, e, d = it.x / 1e4, it.y / 1e4, it.z
        elif no_xy:
            n, e = math.nan, math.nan
            d = last_d if it.frame == m.MAV_FRAME_MISSION else (
                home_ned_m[2] - it.z if it.frame in RELATIVE_FRAMES else home.alt_m - it.z)
        else:
            alt = it.z + home.alt_m - home_ned_m[2] if it.frame in RELATIVE_FRAMES else it.z
            n, e, d = home.to_ned(it.x / 1e7, it.y / 1e7, alt)
        if cmd == m.MAV_CMD_NAV_TAKEOFF:
            n, e = home_ned_m[0], home_ned_m[1]
            out.append(MissionItem("takeoff", np.array([n, e, d]), it.seq))
        elif cmd == m.MAV_CMD_NAV_LAND:
            out.append(MissionItem("land", np.array([n, e, home_ned_m[2]]), it.seq))
            continue
        else:
            kind = "waypoint" if cmd == m.MAV_CMD_NAV_WAYPOINT else "loiter"
            hold = math.inf if cmd == m.MAV_CMD_NAV_LOITER_UNLIM else float(it.param1)
            out.append(MissionItem(kind, np.array([n, e, d]), it.seq, hold_s=hold))
        last_d = d
    return out


KINDS = {m.MAV_MISSION_TYPE_MISSION: "mission", m.MAV_MISSION_TYPE_FENCE: "fence", m.MAV_MISSION_TYPE_RALLY: "rally"}
FENCE_POLYGON = {m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION}
FENCE_CIRCLE = {m.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, m.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION}
MAX_ITEMS = 1000


def _latlon_ok(it: Item) -> bool:
    return -90e7 <= it.x <= 90e7 and -180e7 <= it.y <= 180e7 and not (it.x == 0 and it.y == 0)


def validate_fence_item(it: Item) -> str | None:
    """A FENCE item as QGC's GeoFence editor and MAVSDK write them: polygon vertices (param1 = the
    polygon's vertex count, >= 3), circles (param1 = radius, m), the breach return point."""
    where = f"fence item {it.seq}"
    if it.frame not in GLOBAL_FRAMES:
        return f"{where}: frame {it.frame} not supported (global frames only)"
    if it.command not in FENCE_POLYGON | FENCE_CIRCLE | {m.MAV_CMD_NAV_FENCE_RETURN_POINT}:
        return f"{where}: command {it.command} not supported in a fence"
    if not _latlon_ok(it):
        return f"{where}: latitude/longitude {it.x}, {it.y} invalid"
    if it.command in FENCE_POLYGON and not (math.isfinite(it.param1) and it.param1 >= 3):
        return f"{where}: a polygon needs 3 or more vertices (param1 = {it.param1})"
    if it.command in FENCE_CIRCLE and not (math.isfinite(it.param1) and 0 < it.param1 <= 100000):
        return f"{where}: circle radius {it.param1} m invalid"
    return None


def validate_rally_item(it: Item) -> str | None:
    where = f"rally item {it.seq}"
    if it.command != m.MAV_CMD_NAV_RALLY_POINT:
        return f"{where}: command {it.command} not supported (NAV_RALLY_POINT only)"
    if it.frame not in GLOBAL_FRAMES:
        return f"{where}: frame {it.frame} not supported (global frames only)"
    if not _latlon_ok(it) or not math.isfinite(it.z) or abs(it.z) > HOME_AMSL_RANGE_M[1]:
        return f"{where}: position invalid"
    return None


def fence_polygons_consistent(items: list[Item]) -> str | None:
    """Each polygon's vertices consecutive, as many as each of them says."""
    k = 0
    while k < len(items):
        it = items[k]
        if it.command in FENCE_POLYGON:
            n = int(round(it.param1))
            run = items[k:k + n]
            if len(run) < n or any(x.command != it.command or int(round(x.param1)) != n for x in run):
                return f"fence item {it.seq}: polygon of {n} vertices is not {n} consecutive items"
            k += n
        else:
            k += 1
    return None


def to_rally(items: list[Item], home) -> np.ndarray:
    """Stored RALLY items -> their north/east positions (K, 2) in metres about ``home``."""
    ne = [home.to_ned(it.x / 1e7, it.y / 1e7, home.alt_m)[:2] for it in items]
    return np.array(ne, float).reshape(-1, 2)


def to_fence(items: list[Item], home) -> Fence:
    """Stored FENCE items -> the shapes in local north/east metres about ``home`` (the geodetic origin)."""
    fence = Fence()
    k = 0
    while k < len(items):
        it = items[k]
        if it.command in FENCE_POLYGON:
            n = int(round(it.param1))
            poly = np.array([home.to_ned(x.x / 1e7, x.y / 1e7, home.alt_m)[:2] for x in items[k:k + n]])
            (fence.include_polygons if it.command == m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
             else fence.exclude_polygons).append(poly)
            k += n
            continue
        if it.command in FENCE_CIRCLE:
            cn, ce, _ = home.to_ned(it.x / 1e7, it.y / 1e7, home.alt_m)
            (fence.include_circles if it.command == m.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
             else fence.exclude_circles).append((cn, ce, float(it.param1)))
        k += 1
    return fence


class MissionServer:
    """Holds the mission, the fence and the rally points, and runs the protocol for each (mission
    type MISSION, FENCE, RALLY); ``send`` is called with a built message."""

    def __init__(self, mav: m.MAVLink, home_alt_m: float = 0.0,
                 feasible: Callable[[list[Item], int], str | None] | None = None) -> None:
        """``feasible(items, mission_type)`` -> None, or why the vehicle cannot take the whole
        uploaded list (a waypoint beyond the geofence, a fence without home inside): checked before
        the upload is accepted."""
        self.mav = mav  # only used to build messages (encode), never to send
        self.home_alt_m = home_alt_m  # AMSL altitude of home (validates AMSL item altitudes)
        self.feasible = feasible
        self.stores: dict[int, list[Item]] = {t: [] for t in KINDS}
        self.current = 0
        self.version = 0  # bumped on every accepted change of the mission
        self.fence_version = 0  # of the fence and the rally points
        self._up: list[Item] | None = None
        self._up_type = m.MAV_MISSION_TYPE_MISSION
        self._up_count = 0
        self._up_link = None
        self._up_target = (0, 0)
        self._up_deadline = 0.0
        self._up_retries = 0
        self.uploads_failed = 0

    @property
    def items(self) -> list[Item]:
        """The mission's items."""
        return self.stores[m.MAV_MISSION_TYPE_MISSION]

    @items.setter
    def items(self, value: list[Item]) -> None:
        self.stores[m.MAV_MISSION_TYPE_MISSION] = value

    def _store(self, mtype: int, items: list[Item]) -> None:
        self.stores[mtype] = items
        if mtype == m.MAV_MISSION_TYPE_MISSION:
            self.current = 0
            self.version += 1
        else:
            self.fence_version += 1

    def _validate(self, item: Item, mtype: int) -> str | None:
        if mtype == m.MAV_MISSION_TYPE_FENCE:
            return validate_fence_item(item)
        if mtype == m.MAV_MISSION_TYPE_RALLY:
            return validate_rally_item(item)
        return validate_item(item, self.home_alt_m)

    # -------------------------------------------------------------------------------- messages
    def handle(self, msg, link, now: float) -> list[str]:
        """Process one mission-protocol message from ``link``; returns STATUSTEXT-worthy notes."""
        t = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", 0)
        notes: list[str] = []
        kind = KINDS.get(mtype)

        def ack(result: int) -> None:
            link.send(self.mav.mission_ack_encode(src[0], src[1], result, mtype))

        if t == "MISSION_COUNT":
            if kind is None:
                ack(m.MAV_MISSION_UNSUPPORTED)
                return notes
            if msg.count == 0:
                self._store(mtype, [])
                ack(m.MAV_MISSION_ACCEPTED)
                return [f"{kind} cleared"]
            if msg.count > MAX_ITEMS:
                ack(m.MAV_MISSION_NO_SPACE)
                return notes
            self._up, self._up_type, self._up_count, self._up_link, self._up_target = [], mtype, msg.count, link, src
            self._request(now)
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            if self._up is None or link is not self._up_link or mtype != self._up_type:
                return notes
            if msg.seq != len(self._up):
                self._request(now)  # duplicate or out of order: ask again for the one we need
                return notes
            if t == "MISSION_ITEM_INT":  # (QGC sends fence items as MISSION_ITEM_INT in MAV_FRAME_GLOBAL)
                x, y = int(msg.x), int(msg.y)
            else:
                x, y = int(round(msg.x * 1e7)), int(round(msg.y * 1e7))
            item = Item(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1, msg.param2,
                        msg.param3, msg.param4, x, y, float(msg.z))
            err = self._validate(item, mtype)
            if err is not None:
                ack(m.MAV_MISSION_UNSUPPORTED if "supported" in err else m.MAV_MISSION_INVALID)
                self._up = None
                self.uploads_failed += 1
                return [f"{kind} refused: {err}"]
            self._up.append(item)
            if len(self._up) < self._up_count:
                self._request(now)
                return notes
            why = fence_polygons_consistent(self._up) if mtype == m.MAV_MISSION_TYPE_FENCE else None
            if why is None and self.feasible is not None:
                why = self.feasible(self._up, mtype)
            if why is not None:
                ack(m.MAV_MISSION_DENIED)
                self._up = None
                self.uploads_failed += 1
                return [f"{kind} refused: {why}"]
            self._store(mtype, self._up)
            self._up = None
            ack(m.MAV_MISSION_ACCEPTED)
            notes.append(f"{kind} of {len(self.stores[mtype])} items accepted")
        elif t == "MISSION_REQUEST_LIST":
            count = len(self.stores.get(mtype, []))
            link.send(self.mav.mission_count_encode(src[0], src[1], count, mtype))
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            store = self.stores.get(mtype, [])
            if not (0 <= msg.seq < len(store)):
                ack(m.MAV_MISSION_INVALID_SEQUENCE)
                return notes
            it = store[msg.seq]
            cur = 1 if mtype == m.MAV_MISSION_TYPE_MISSION and it.seq == self.current else 0
            if t == "MISSION_REQUEST_INT":
                link.send(self.mav.mission_item_int_encode(src[0], src[1], it.seq, it.frame, it.command, cur,
                                                           it.autocontinue, it.param1, it.param2, it.param3,
                                                           it.param4, it.x, it.y, it.z, mtype))
            else:
                link.send(self.mav.mission_item_encode(src[0], src[1], it.seq, it.frame, it.command, cur,
                                                       it.autocontinue, it.param1, it.param2, it.param3, it.param4,
                                                       it.x / 1e7, it.y / 1e7, it.z, mtype))
        elif t == "MISSION_CLEAR_ALL":
            for tp in (KINDS if mtype == m.MAV_MISSION_TYPE_ALL else [mtype] if kind else []):
                if self.stores[tp]:
                    self._store(tp, [])
                    notes.append(f"{KINDS[tp]} cleared")
            ack(m.MAV_MISSION_ACCEPTED if kind or mtype == m.MAV_MISSION_TYPE_ALL else m.MAV_MISSION_UNSUPPORTED)
        elif t == "MISSION_SET_CURRENT":
            if 0 <= msg.seq < len(self.items):
                self.current = msg.seq
                self.version += 1
            notes.append("current item changed")  # the vehicle answers with its full MISSION_CURRENT
        return notes

    def _request(self, now: float) -> None:
        self._up_deadline = now + REQUEST_TIMEOUT_S
        self._up_retries = 0
        self._send_request()

    def _send_request(self) -> None:
        assert self._up is not None
        s, c = self._up_target
        self._up_link.send(self.mav.mission_request_int_encode(s, c, len(self._up), self._up_type))

    def tick(self, now: float) -> list[str]:
        """Retry a pending request, or give the upload up (keeping the old mission)."""
        if self._up is None or now < self._up_deadline:
            return []
        if self._up_retries >= REQUEST_RETRIES:
            s, c = self._up_target
            self._up_link.send(self.mav.mission_ack_encode(s, c, m.MAV_MISSION_OPERATION_CANCELLED, self._up_type))
            self._up = None
            self.uploads_failed += 1
            return [f"{KINDS[self._up_type]} upload timed out; the previous one kept"]
        self._up_retries += 1
        self._up_deadline = now + REQUEST_TIMEOUT_S
        self._send_request()
        return []
