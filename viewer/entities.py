"""The Rerun entity paths the sink writes, written once: the sink, the blueprint, the
tests and docs/telemetry.md use these names. `b` is the boat's part, `boat<sysid>`."""

from __future__ import annotations

#: Timeline of every sample: simulation time [s] (a duration timeline).
TIMELINE = "sim_time"


def boat(sysid: int) -> str:
    return f"boat{sysid}"


def paths(sysid: int) -> dict[str, str]:
    """What is logged where, for boat `sysid`."""
    b = boat(sysid)
    w, p = f"world/{b}", f"plots/{b}"
    return {
        "body": f"{w}/body",  # Transform3D: ENU pose of G from sitl/truth
        "hull": f"{w}/body/hull",  # Boxes3D: length x beam x height (sitl/vessel)
        "thrusters": f"{w}/body/thrusters",  # Arrows3D, 0.01 m per N
        "path": f"{w}/path",  # LineStrips3D: travelled (truth)
        "track": f"{w}/track",  # LineStrips3D: the reference track (autopilot/plan)
        "reference_point": f"{w}/reference_point",  # Points3D: eta_d
        "los_point": f"{w}/los_point",  # Points3D: LOS look-ahead point
        "fence": f"{w}/fence",  # LineStrips3D: geofence polygons and circles
        "e_xy": f"{p}/e_xy_m",
        "psi": f"{p}/heading_rad/psi", "psid": f"{p}/heading_rad/psid",
        # multi-series entities (one log per sample): series named in SERIES
        "thrust": f"{p}/thrust_n",
        "attitude": f"{p}/attitude_rad",
        "heave": f"{p}/heave_m",
        "disturbance": f"{p}/disturbance_n",
        "voltage": f"{p}/battery/voltage_v", "current": f"{p}/battery/current_a",
        "log": f"log/{b}",  # TextLog: STATUSTEXT and events
    }


#: The series of the multi-series entities, in the order of their values.
SERIES = {"thrust": ("thruster 1", "thruster 2", "thruster 3", "thruster 4", "f_max",
                     "f_min"),
          "attitude": ("roll", "pitch"), "disturbance": ("east", "north")}


#: Paths a recording of one boat holds once it has flown a reference (the test checks).
def documented(sysid: int) -> list[str]:
    p = paths(sysid)
    return [p[k] for k in ("body", "hull", "thrusters", "path", "track", "reference_point",
                           "los_point", "e_xy", "psi", "psid", "thrust", "attitude",
                           "heave", "disturbance", "voltage", "current", "log")]
