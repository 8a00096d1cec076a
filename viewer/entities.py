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
        "e_xy": f"{p}/e_xy_m",
        "psi": f"{p}/heading_rad/psi", "psid": f"{p}/heading_rad/psid",
        "thrust": f"{p}/thrust_n",  # /t1..t4, /f_max, /f_min
        "roll": f"{p}/attitude_rad/roll", "pitch": f"{p}/attitude_rad/pitch",
        "heave": f"{p}/heave_m",
        "disturbance": f"{p}/disturbance_n",  # /east, /north
        "voltage": f"{p}/battery/voltage_v", "current": f"{p}/battery/current_a",
        "log": f"log/{b}",  # TextLog: STATUSTEXT and events
    }


#: Paths a recording of one boat holds once it has flown a reference (the test checks).
def documented(sysid: int) -> list[str]:
    p = paths(sysid)
    return [p[k] for k in ("body", "hull", "thrusters", "path", "track", "reference_point",
                           "e_xy", "psi", "psid", "roll", "pitch", "heave", "voltage",
                           "current", "log")] + [
        f"{p['thrust']}/t{i}" for i in range(1, 5)] + [
        f"{p['thrust']}/f_max", f"{p['thrust']}/f_min",
        f"{p['disturbance']}/east", f"{p['disturbance']}/north"]
