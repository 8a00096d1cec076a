"""Where RTL goes: home or a rally point, as ArduPilot's AP_Rally chooses
(calc_best_rally_or_home_location, find_nearest_rally_point; docs/failsafes.md#rally-points).

The nearest rally point, unless `RALLY_LIMIT_KM` is set (> 0) and even that one is
farther than the limit (a leftover point from another site), or `RALLY_INCL_HOME` is
set and home is at least as near: then home. Local ENU metres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Point = tuple[float, float]


def rtl_destination(here: Point, home: Point, rally: Sequence[Point], limit_km: float,
                    include_home: bool) -> Point:
    """The RTL destination from `here` (module doc)."""
    def dist(p: Point) -> float:
        return math.hypot(p[0] - here[0], p[1] - here[1])

    if not rally:
        return home
    nearest = min(rally, key=dist)
    if limit_km > 0.0 and dist(nearest) > limit_km * 1000.0:
        return home
    if include_home and not dist(nearest) < dist(home):
        return home
    return nearest
