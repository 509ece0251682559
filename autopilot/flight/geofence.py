"""The geofence's shapes in the local frame: inclusion and exclusion polygons and circles, as
QGroundControl's GeoFence editor and MAVSDK's geofence plugin upload them (mission type FENCE).

PX4's rule (1.15 and later, navigator/geofence.cpp): a point is inside the fence when it is inside
every inclusion shape and outside every exclusion shape; altitudes of the shapes are not used (the
vertical limit is GF_MAX_VER_DIST). Polygons are tested in north/east metres about home (the
vehicle's local frame), circles by their radius.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def inside_polygon(n: float, e: float, poly: np.ndarray) -> bool:
    """Point (north, east) inside the polygon (V, 2) by ray casting (PNPOLY)."""
    inside = False
    v = len(poly)
    j = v - 1
    for i in range(v):
        ni, ei = poly[i]
        nj, ej = poly[j]
        if (ei > e) != (ej > e) and n < (nj - ni) * (e - ei) / (ej - ei) + ni:
            inside = not inside
        j = i
    return inside


@dataclass
class Fence:
    """Shapes in local north/east metres: polygons (V, 2) and circles (north, east, radius)."""

    include_polygons: list[np.ndarray] = field(default_factory=list)
    exclude_polygons: list[np.ndarray] = field(default_factory=list)
    include_circles: list[tuple[float, float, float]] = field(default_factory=list)
    exclude_circles: list[tuple[float, float, float]] = field(default_factory=list)

    @property
    def empty(self) -> bool:
        return not (self.include_polygons or self.exclude_polygons or self.include_circles or self.exclude_circles)

    def breach(self, pos_ned_m: np.ndarray) -> str | None:
        """None inside the fence, else which shape the point violates."""
        n, e = float(pos_ned_m[0]), float(pos_ned_m[1])
        for k, poly in enumerate(self.include_polygons):
            if not inside_polygon(n, e, poly):
                return f"outside inclusion polygon {k + 1}"
        for k, (cn, ce, r) in enumerate(self.include_circles):
            if math.hypot(n - cn, e - ce) >= r:
                return f"outside inclusion circle {k + 1} ({r:g} m)"
        for k, poly in enumerate(self.exclude_polygons):
            if inside_polygon(n, e, poly):
                return f"inside exclusion polygon {k + 1}"
        for k, (cn, ce, r) in enumerate(self.exclude_circles):
            if math.hypot(n - cn, e - ce) < r:
                return f"inside exclusion circle {k + 1} ({r:g} m)"
        return None
