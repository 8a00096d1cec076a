"""The conditions a run was flown in, as data: what the report's "Conditions flown"
section says (docs/report.md#conditions).

Written by the sitl into sitl_summary.json from what it actually ran (its options, not
the mission file), and by the offline runner from the scenario, in one format. Flows are
given both as the code keeps them (speed, direction of travel counter-clockwise from
east, docs/model.md) and as a sailor says them: the compass direction they come from,
clockwise from north (ArduPilot's SIM_WIND_DIR / SIM_TIDE_DIR convention).
"""

from __future__ import annotations

from collections.abc import Iterable

from links.sim_params import from_cw_north_deg
from sitl.environment import Environment, Flow


def from_compass_deg(direction_enu_deg: float) -> float:
    """Direction of travel, CCW from east -> the compass direction it comes from [deg]
    (the SIM_* convention, links.sim_params), rounded for the report."""
    return round(from_cw_north_deg(direction_enu_deg), 6)


def flow_conditions(flow: Flow) -> dict:
    """speed_mps, direction_deg (toward, CCW from east), from_deg (compass), variation."""
    out = {"speed_mps": flow.speed_mps, "direction_deg": flow.direction_deg,
           "from_deg": from_compass_deg(flow.direction_deg)}
    if flow.speed_amplitude_mps or flow.direction_amplitude_deg:
        out |= {"speed_amplitude_mps": flow.speed_amplitude_mps,
                "direction_amplitude_deg": flow.direction_amplitude_deg,
                "period_s": flow.period_s}
    return out


def run_conditions(environment: Environment, *, supply_v: float | None, vessel_profile: str,
                   sensors: str | None, seed: int,
                   faults: Iterable[tuple[int, str, float | None, float]] = ()) -> dict:
    """The conditions dict; faults are (thruster 1..4, mode, value, at_s) as scheduled.

    supply_v None: the vessel's simulated battery; sensors None: the sitl's default
    noise (a rehearsal on truth feedback ignores the sensors)."""
    return {
        "current": flow_conditions(environment.current),
        "wind": flow_conditions(environment.wind),
        "disturbance": {"magnitude_n": environment.disturbance_magnitude_n,
                        "hold_s": environment.disturbance_hold_s},
        "supply_v": supply_v,
        "vessel_profile": vessel_profile,
        "sensors": sensors,
        "seed": seed,
        "thruster_faults": [{"thruster": k, "mode": mode, "value": value, "at_s": at}
                            for k, mode, value, at in faults],
    }
