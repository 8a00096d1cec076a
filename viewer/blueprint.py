"""The first view (docs/telemetry.md#viewer): the 3-D scene on the left, the time
series a tuning session looks at on the right, without dragging panels."""

from __future__ import annotations

import rerun.blueprint as rrb

from viewer.entities import boat


def blueprint(sysids: list[int]) -> rrb.Blueprint:
    """One 3-D view of every boat; time series of the boats `sysids`, grouped by
    quantity (entity filters take no wildcard in the middle, so boats are listed; the
    live viewer sends a new blueprint when it hears a new boat)."""
    def series(name: str, title: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(origin="/plots", name=title, contents=[
            f"+ /plots/{boat(s)}/{name}/**" for s in sysids])

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="/world", name="boats"),
                rrb.TextLogView(origin="/log", name="STATUSTEXT and events"),
                row_shares=[3, 1]),
            rrb.Vertical(
                series("e_xy_m", "e_xy [m]"),
                series("heading_rad", "psi, psi_d [rad]"),
                series("thrust_n", "thrust vs limits [N]"),
                series("attitude_rad", "roll, pitch [rad]"),
                series("heave_m", "heave [m]"),
                series("disturbance_n", "disturbance [N]"),
                series("battery", "battery [V, A]")),
            column_shares=[3, 2]),
        rrb.TimePanel(state="collapsed"), collapse_panels=True)
