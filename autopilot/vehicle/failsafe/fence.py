"""Fence breach detection, as ArduPilot's AC_Fence::check does it for a boat
(docs/failsafes.md#fence).

FENCE_TYPE bit 1 (2) is the circle of FENCE_RADIUS round home, bit 2 (4) the uploaded
areas; a type is present when configured (and, for the areas, uploaded). `check` runs
every control step and returns the types newly breached: a breach is new when that type
was not breached at the last check (Rover acts only on new breaches, only while armed:
the caller's business). Breach count, time and depth feed FENCE_STATUS and SYS_STATUS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.planning.fence import FenceAreas, Point, home_circle_depth_m

CIRCLE = 2  # AC_FENCE_TYPE_CIRCLE
POLYGON = 4  # AC_FENCE_TYPE_POLYGON
#: Beyond this far out Rover forces HOLD whatever FENCE_ACTION says [m]
#: (AC_FENCE_GIVE_UP_DISTANCE, Rover/fence.cpp).
GIVE_UP_DISTANCE_M = 100.0
_NAMES = {CIRCLE: "Circle", POLYGON: "Polygon"}


def fence_names(types: int) -> str:
    """AC_Fence::get_fence_names: 'Polygon fence', 'Circle and Polygon fences'."""
    names = [n for bit, n in _NAMES.items() if types & bit]
    if not names:
        return ""
    return " and ".join(names) + (" fences" if len(names) > 1 else " fence")


@dataclass(frozen=True, slots=True)
class FenceConfig:
    """FENCE_TYPE, FENCE_RADIUS [m], FENCE_MARGIN [m], and the uploaded areas."""

    types: int
    radius_m: float
    margin_m: float
    areas: FenceAreas

    @property
    def present(self) -> int:
        """The configured types that exist (AC_Fence::present)."""
        mask = CIRCLE | (POLYGON if not self.areas.empty else 0)
        return self.types & mask

    def prearm_problem(self) -> str | None:
        """AC_Fence's pre-arm checks that apply to a boat."""
        if self.types & CIRCLE and self.radius_m < self.margin_m:
            return "Circle FENCE_MARGIN is greater than FENCE_RADIUS"
        return None


class FenceMonitor:
    """Breached types, count, time and depth of the last check."""

    def __init__(self) -> None:
        self.breaches = 0
        self.breach_count = 0
        self.breach_time_s = 0.0
        self.depth_m = -math.inf  # of the worst present type at the last check

    def check(self, cfg: FenceConfig, p: Point, home: Point, t_s: float) -> int:
        """One check at position `p` (local m); returns the newly breached types."""
        depths: dict[int, float] = {}
        present = cfg.present
        if present & CIRCLE:
            depths[CIRCLE] = home_circle_depth_m(p, home, cfg.radius_m)
        if present & POLYGON:
            depths[POLYGON] = cfg.areas.breach_depth_m(p)
        # the circle is breached on its rim (AC_Fence: distance >= radius), an area
        # only outside it (AC_PolyFence_loader::breached)
        now = ((CIRCLE if depths.get(CIRCLE, -1.0) >= 0.0 else 0)
               | (POLYGON if depths.get(POLYGON, -1.0) > 0.0 else 0))
        new = now & ~self.breaches
        if new and not self.breaches:
            self.breach_time_s = t_s
        if new:
            self.breach_count += 1
        self.breaches = now
        self.depth_m = max(depths.values(), default=-math.inf)
        return new

    def depth_of(self, types: int, cfg: FenceConfig, p: Point, home: Point) -> float:
        """How far out `p` is of `types` [m] (AC_Fence::get_breach_distance)."""
        d = []
        if types & CIRCLE:
            d.append(home_circle_depth_m(p, home, cfg.radius_m))
        if types & POLYGON:
            d.append(cfg.areas.breach_depth_m(p))
        return max(d, default=-math.inf)

    def clear(self) -> None:
        """The fence was disabled: no breach stands (AC_Fence::enable(false))."""
        self.breaches = 0
