"""Geofence geometry in the local frame: inclusion and exclusion polygons and circles,
and the circle round home (docs/failsafes.md#fence).

Why here: the fence is checked on every control step, so it is plain geometry on local
ENU metres with no MAVLink. `breach_depth_m` follows ArduPilot's polygon loader
(AC_PolyFence_loader::breached): outside any inclusion area or inside any exclusion
area is a breach; the depth is how far into the breach the point is (positive: breached,
negative: how far inside the allowed area it still is), the worst area deciding.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from links.gcs import Cmd

Point = tuple[float, float]


class FenceError(ValueError):
    """A fence list that does not describe areas (a polygon cut short, a bad radius)."""


@dataclass(frozen=True, slots=True)
class Polygon:
    """A closed polygon (vertices in order, local ENU m); inclusion: the boat stays in."""

    vertices: tuple[Point, ...]
    inclusion: bool

    def signed_distance_m(self, p: Point) -> float:
        """Distance to the nearest edge, positive outside, negative inside [m]."""
        d = min(_segment_distance(p, a, b) for a, b in _edges(self.vertices))
        return -d if _inside(p, self.vertices) else d


@dataclass(frozen=True, slots=True)
class Circle:
    """A circle (centre local ENU m, radius m); inclusion: the boat stays in."""

    centre: Point
    radius_m: float
    inclusion: bool

    def signed_distance_m(self, p: Point) -> float:
        """Distance to the rim, positive outside, negative inside [m]."""
        return math.hypot(p[0] - self.centre[0], p[1] - self.centre[1]) - self.radius_m


@dataclass(frozen=True, slots=True)
class FenceAreas:
    """The uploaded fence (FENCE_TYPE bit 2): polygons and circles, either kind."""

    polygons: tuple[Polygon, ...] = ()
    circles: tuple[Circle, ...] = ()

    @property
    def empty(self) -> bool:
        return not self.polygons and not self.circles

    def breach_depth_m(self, p: Point) -> float:
        """How far `p` is into a breach [m] (> 0 breached); -inf without areas."""
        depths = [a.signed_distance_m(p) * (1.0 if a.inclusion else -1.0)
                  for a in (*self.polygons, *self.circles)]
        return max(depths, default=-math.inf)


def home_circle_depth_m(p: Point, home: Point, radius_m: float) -> float:
    """FENCE_TYPE bit 1: how far beyond FENCE_RADIUS of home `p` is [m]."""
    return math.hypot(p[0] - home[0], p[1] - home[1]) - radius_m


#: The fence items' MAV_CMD numbers (links.gcs, pinned to pymavlink's).
CMD_RETURN_POINT = Cmd.NAV_FENCE_RETURN_POINT
CMD_POLYGON_INCLUSION = Cmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION
CMD_POLYGON_EXCLUSION = Cmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION
CMD_CIRCLE_INCLUSION = Cmd.NAV_FENCE_CIRCLE_INCLUSION
CMD_CIRCLE_EXCLUSION = Cmd.NAV_FENCE_CIRCLE_EXCLUSION


def areas_from_items(items: Sequence, to_local: Callable[[float, float], Point]) -> FenceAreas:
    """The stored fence list as areas: a polygon is `param1` consecutive vertices of one
    command (ArduPilot's fence upload), a circle one item with its radius in `param1`;
    return points are skipped. `to_local(lat_deg, lon_deg)` maps a vertex to metres."""
    polygons: list[Polygon] = []
    circles: list[Circle] = []
    i = 0
    while i < len(items):
        item = items[i]
        c = item.command
        if c in (CMD_POLYGON_INCLUSION, CMD_POLYGON_EXCLUSION):
            n = int(item.param1)
            run = items[i:i + n]
            if n < 3 or len(run) < n or any(v.command != c or int(v.param1) != n for v in run):
                raise FenceError(f"fence item {item.seq}: polygon of {n} vertices is not "
                                 f"followed by {n} vertices of the same polygon")
            polygons.append(Polygon(tuple(to_local(v.lat_deg, v.lon_deg) for v in run),
                                    c == CMD_POLYGON_INCLUSION))
            i += n
            continue
        if c in (CMD_CIRCLE_INCLUSION, CMD_CIRCLE_EXCLUSION):
            if not item.param1 > 0.0:
                raise FenceError(f"fence item {item.seq}: circle radius {item.param1:g} m "
                                 "must be > 0")
            circles.append(Circle(to_local(item.lat_deg, item.lon_deg), float(item.param1),
                                  c == CMD_CIRCLE_INCLUSION))
        i += 1
    return FenceAreas(tuple(polygons), tuple(circles))


def _edges(vertices: Sequence[Point]):
    return zip(vertices, (*vertices[1:], vertices[0]), strict=True)


def _segment_distance(p: Point, a: Point, b: Point) -> float:
    ax, ay = b[0] - a[0], b[1] - a[1]
    length2 = ax * ax + ay * ay
    t = 0.0 if length2 == 0.0 else max(0.0, min(1.0, ((p[0] - a[0]) * ax
                                                     + (p[1] - a[1]) * ay) / length2))
    return math.hypot(p[0] - a[0] - t * ax, p[1] - a[1] - t * ay)


def _inside(p: Point, vertices: Sequence[Point]) -> bool:
    """Even-odd ray casting."""
    x, y = p
    inside = False
    for (x1, y1), (x2, y2) in _edges(vertices):
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside
