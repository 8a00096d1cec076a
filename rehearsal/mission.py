"""What a rehearsal's MISSION file is, and what each process gets from it.

A mission is a thesis scenario `.toml` (has a `track` key), a bare track `.toml`, or a
ground-station waypoint file (`.plan`, QGC WPL `.waypoints`) (docs/rehearsal.md#classify).
A scenario is split as the processes are (docs/rehearsal.md#split): environment, seed,
supply, faults and start pose go to the sitl's command line (`sitl_args`); gains, LOS
look-ahead, feedforward, observer and believed current become autopilot parameters
(rehearsal.scenario.autopilot_params, which the offline runner uses too); the track with
its heading law is uploaded over MAVLink FTP (rehearsal.fly).

`initial_pose` is here, not only in rehearsal.offline, so that a rehearsal starts its
processes after light imports (the offline runner pulls in the vehicle, scipy and
matplotlib: ≈ 0.5 s more before a bad option could be reported).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

from autopilot.control.los import los_heading
from autopilot.core.trajectory import Trajectory
from autopilot.planning.tracks import track_from_table
from datafile.toml_fields import read_toml
from gcs_scripts.mission_files import check_mission_suffix, read_mission_file
from gcs_scripts.track_files import is_scenario_table, without_rehearsal_tables
from rehearsal.incidents import Incident, Setup, load_incidents
from rehearsal.scenario import Scenario, load_scenario
from sitl.environment import Flow
from sitl.frames import body_velocity_for

#: Parameters an autopilot may not have yet: skipped with a warning (and recorded in
#: metrics.json) instead of failing the rehearsal.
OPTIONAL_PARAMS = frozenset({"DOB_ENABLE"})
#: The sensors a rehearsal flies on when none are named and the mission is not a thesis
#: scenario (those reproduce the thesis on truth feedback): standard GNSS
#: (docs/rehearsal.md#split).
DEFAULT_SENSORS = "gnss"


def sensors_for(mission: Mission, sensors: str | None) -> str | None:
    """The sensor profile a rehearsal flies on; None: truth feedback (thesis scenarios
    without --sensors)."""
    if sensors is not None:
        return sensors
    return None if mission.kind == "scenario" else DEFAULT_SENSORS


@dataclass
class Mission:
    """MISSION classified: its kind, its name, and the reference it flies (if known)."""

    path: Path
    kind: str  # "scenario", "track" or "waypoints"
    name: str
    scenario: Scenario | None = None
    trajectory: Trajectory | None = None  # scenario / track: the reference flown
    seed: int = 0
    track_text: str | None = None  # the track file uploaded, when not made from `path`
    incidents: tuple[Incident, ...] = ()  # [[incident]] tables (rehearsal.incidents)
    setup: Setup = field(default_factory=Setup)

    @property
    def duration_s(self) -> float | None:
        return self.trajectory.duration_s if self.trajectory is not None else None


def load_mission(path: Path | str) -> Mission:
    """Classify and validate MISSION before any process starts; errors name the file
    and the field (ValueError, ScenarioError)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such mission file")
    check_mission_suffix(path)
    if path.suffix.lower() != ".toml":
        read_mission_file(path)
        return Mission(path, "waypoints", path.stem)
    doc = read_toml(path)
    incidents, setup = load_incidents(doc, str(path))
    if is_scenario_table(doc):
        scn = load_scenario(path)
        return Mission(path, "scenario", scn.name, scn, scn.trajectory, scn.seed,
                       incidents=incidents, setup=setup)
    traj = track_from_table(without_rehearsal_tables(doc), str(path))
    return Mission(path, "track", traj.name or path.stem, None, traj, 0, incidents=incidents,
                   setup=setup)


def initial_pose(scn: Scenario | SimpleNamespace) -> tuple[float, float, float, float,
                                                               float, float]:
    """(x, y, psi, u, v, r) of a vessel starting on the reference, moving with it (or at
    rest there when `scn.start_on_reference` is false); psi is the LOS heading at t = 0
    for tangent heading laws."""
    traj = scn.trajectory
    ref = traj.sample(0.0)
    x0, y0 = traj.vessel_start_m
    if traj.t_lat_s is not None:
        psi0 = los_heading(traj, 0.0, x0, y0, traj.t_lat_s, None)
    else:
        psi0 = ref.psi_rad
    if not scn.start_on_reference:
        return x0, y0, psi0, 0.0, 0.0, 0.0
    u0, v0 = body_velocity_for(ref.vx_mps, ref.vy_mps, psi0)
    return x0, y0, psi0, u0, v0, ref.r_radps


def _flow_arg(option: str, flow: Flow) -> list[str]:
    if flow.speed_amplitude_mps or flow.direction_amplitude_deg:
        raise ValueError(f"{option}: a time-varying flow cannot be passed to roboboat-sitl")
    return [f"{option}={flow.speed_mps!r},{flow.direction_deg!r}"] if flow.speed_mps else []


def sitl_args(mission: Mission, seed: int, duration_s: float | None,
              realtime: bool = False, sensors: str | None = None) -> list[str]:
    """The sitl's options for MISSION: profile, seed, environment, faults, start pose.

    A scenario flies its [vessel] profile, by default the thesis's hull (`thesis`, no
    roll/pitch damping: the reproduction); a track or waypoint file flies the vessel
    file's default (`realistic`), as `roboboat-sitl` alone does: on the undamped hull the
    T200s' small thrust ripple rings roll up until it capsizes (docs/rehearsal.md#split).

    Lockstep: sim time waits at 0 until armed, so the boat starts as the offline runner's
    does (on the reference, moving with it, thrusters pre-spun) and the sitl stops itself
    after `duration_s`. Real time: the clock runs while the mission is uploaded, so the
    boat waits moored at the start pose, at rest, until armed, and the sitl gets no
    --duration (the rehearsal ends the run)."""
    args = ["--seed", str(seed)]
    if mission.scenario is not None:  # the thesis's undamped hull unless the file says
        args += ["--profile", mission.scenario.vessel_profile]
    if sensors is not None:
        args += ["--sensors", sensors]
    if duration_s is not None and not realtime:
        args += ["--duration", repr(duration_s)]
    if mission.trajectory is not None:
        scn = mission.scenario or SimpleNamespace(trajectory=mission.trajectory,
                                                  start_on_reference=True)
        x, y, psi, u, v, r = initial_pose(scn)
        if realtime:
            u = v = r = 0.0
        pose = ",".join(repr(float(c)) for c in (x, y, math.degrees(psi), u, v, r))
        args += [f"--start={pose}"]  # '=': the pose may start with '-'
        args += ["--moored"] if realtime else ["--prespin"]
    scn = mission.scenario
    if scn is not None:
        env = scn.environment
        args += _flow_arg("--current", env.current) + _flow_arg("--wind", env.wind)
        if env.disturbance_magnitude_n:
            args += [f"--disturbance={env.disturbance_magnitude_n!r},{env.disturbance_hold_s!r}"]
        if scn.supply_voltage_v is not None:
            args += ["--supply", repr(scn.supply_voltage_v)]
        for i in scn.failed_thrusters:
            args += [f"--fault={i + 1}:dead@{scn.fail_at_s!r}"]
    return args
