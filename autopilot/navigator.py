"""The navigator: the uploaded mission, geofence and rally points, turned into what the mode machine
flies (PX4's ``navigator`` module: mission feasibility, the fence, the rally points).

The items are stored and served by the mission protocol (:class:`autopilot.mavlink.mission.MissionServer`,
which the navigator owns and asks for feasibility); after an upload, a clear or a change of the
current item, :meth:`Navigator.sync` hands the local-NED mission to the mode machine and turns the
fence and rally items into shapes and points.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from autopilot.dialect import vtol_formation as m

from .flight.failsafe import max_distance_breach
from .flight.geofence import Fence
from .flight.modes import FlightModes, ModeEvent
from .mavlink.geodesy import Home
from .mavlink.mission import MissionServer, to_fence, to_mission_items, to_rally


class Navigator:
    """Mission, fence and rally for one vehicle. ``modes()`` the mode machine (the commander may
    replace it), ``position()`` the estimate's position NED m, ``on_event`` the mode machine's events."""

    def __init__(self, mav: m.MAVLink, home: Home, params, modes: Callable[[], FlightModes],
                 position: Callable[[], np.ndarray], on_event: Callable[[ModeEvent], None]) -> None:
        self.home = home
        self.params = params
        self._modes = modes
        self._position = position
        self._on_event = on_event
        self.mission = MissionServer(mav, home.alt_m, self.feasible)
        self.fence = Fence()
        self._mission_version = -1
        self._fence_version = 0

    def feasible(self, items: list, mission_type: int = m.MAV_MISSION_TYPE_MISSION) -> str | None:
        """None if an upload can be taken, else why not. A mission: every position inside the
        geofence (PX4's feasibility check). A fence: home inside it, and the vehicle too if it flies
        (PX4 drops such shapes)."""
        modes = self._modes()
        if mission_type == m.MAV_MISSION_TYPE_RALLY:
            return None
        if mission_type == m.MAV_MISSION_TYPE_FENCE:
            fence = to_fence(items, self.home)
            why = fence.breach(modes.home_ned_m)
            if why is not None:
                return f"home is {why}"
            why = fence.breach(self._position()) if modes.flying else None
            return None if why is None else f"the vehicle is {why}"
        p = self.params
        for it in to_mission_items(items, self.home, modes.home_ned_m, p["MIS_TAKEOFF_ALT"], p["RTL_RETURN_ALT"]):
            if it.kind not in ("takeoff", "waypoint", "loiter", "land") or not np.all(np.isfinite(it.pos_ned_m)):
                continue
            why = self.fence_breach(it.pos_ned_m)
            if why is not None:
                return f"geofence violation for item {it.seq}: {why}"
        return None

    def fence_breach(self, pos_ned_m: np.ndarray) -> str | None:
        """None if ``pos_ned_m`` (NED m) is inside the geofence (the maximum distances about home and
        the uploaded shapes), else why not."""
        why = max_distance_breach(self.params, pos_ned_m, self._modes().home_ned_m)
        if why is None and not self.fence.empty:
            why = self.fence.breach(pos_ned_m)
        return why

    def sync(self, force: bool = False) -> None:
        """The stored MAVLink items into the mode machine's local-NED mission (after an upload, a
        clear or a change of the current item; in MISSION the vehicle goes on from there), and the
        stored fence and rally points into shapes and points."""
        mission, modes = self.mission, self._modes()
        if mission.fence_version != self._fence_version:
            self._fence_version = mission.fence_version
            self.fence = to_fence(mission.stores[m.MAV_MISSION_TYPE_FENCE], self.home)
            modes.rally_ne_m = to_rally(mission.stores[m.MAV_MISSION_TYPE_RALLY], self.home)
        if mission.version == self._mission_version and not force:
            return
        self._mission_version = mission.version
        p = self.params
        items = to_mission_items(mission.items, self.home, modes.home_ned_m, p["MIS_TAKEOFF_ALT"], p["RTL_RETURN_ALT"])
        index = {it.seq: k for k, it in enumerate(items)}
        # the current MAVLink item, or the next flyable one after it (a DO item has no local twin)
        cur = next((index[s] for s in sorted(index) if s >= mission.current), len(items) - 1)
        for e in modes.set_mission(items, cur, self._position()):
            self._on_event(e)
