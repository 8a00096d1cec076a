"""`--retime`: fly the re-timed reference, and say what it cost and gained.

The reference is slowed along its own path where it asks for more thrust than exists
(autopilot.planning.retiming, as roboboat-offline --retime does). A rehearsal uploads it
as a track file whose [time_map] table holds the new traversal, by FTP like any other
track (docs/report.md#retime); the vehicle rebuilds the very same reference from it.
What it gains is measured against the reference as given, flown by the offline runner
(the same loop in one process; a lockstep rehearsal matches it, docs/rehearsal.md).
"""

from __future__ import annotations

from dataclasses import replace

from autopilot.core.vehicle_model import load_vehicle_model
from autopilot.planning.retiming import RetimedResult, retime
from gcs_scripts.track_files import retimed_track_text, track_text_for
from rehearsal.mission import Mission
from rehearsal.offline import (
    bare_track_conditions,
    planning_voltage,
    retimed_scenario,
    run_offline,
)
from rehearsal.scenario import Scenario
from sitl.sensor_profiles import SensorProfile

#: File the re-timed track is kept under in the report folder (to fly it again).
RETIMED_TRACK_FILE = "retimed_track.toml"


def retimed_mission(mission: Mission) -> tuple[Mission, RetimedResult]:
    """MISSION with its reference re-timed and the track text to upload; a waypoint
    mission has no time-parameterised reference to re-time (ValueError)."""
    if mission.trajectory is None:
        raise ValueError(f"{mission.path}: --retime needs a track or a scenario (a waypoint "
                         "mission has no timed reference to slow down)")
    model = load_vehicle_model()
    scn = mission.scenario
    if scn is not None:
        new_scn, res = retimed_scenario(scn, model, planning_voltage(scn, model))
    else:
        new_scn = None
        res = retime(mission.trajectory, model, *bare_track_conditions(model))
    text = track_text_for(mission.path)
    if res.time_map is not None:
        text = retimed_track_text(text, res.time_map.as_table(), f"{mission.path} (re-timed)")
    return replace(mission, scenario=new_scn, trajectory=res.trajectory,
                   track_text=text), res


def as_given(scn: Scenario, seed: int, sensors: SensorProfile | None) -> dict:
    """The reference as given, flown by the offline runner: the baseline of the gain."""
    m = run_offline(scn, seed=seed, sensors=sensors).metrics
    return {"flown_by": "roboboat-offline", "e_xy_m": m["e_xy_m"], "e_psi_deg": m["e_psi_deg"],
            "thrust_saturated_fraction": m["thrust_saturated_fraction"]}
