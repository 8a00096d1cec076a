"""Fly a mission on a running stack as a ground station would: parameters, upload,
pre-arm checks, AUTO, arm, then follow it to its end (docs/rehearsal.md#upload, #arm,
#fly).

Every step runs on a link made by rehearsal.stack.connect_gcs, whose waits check both
processes, inside Stack.dead_process_first: a dead process is the error reported.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

from gcs_scripts.connection import Link, M
from gcs_scripts.mission_files import read_mission_file
from gcs_scripts.mission_transfer import upload_items
from gcs_scripts.monitor import MonitorResult, monitor
from gcs_scripts.param import list_params, read_all, set_param
from gcs_scripts.track_files import ACTIVE_TRACK_PATH, track_text_for
from rehearsal.errors import RehearsalError
from rehearsal.incident_player import IncidentPlayer, fence_items, rally_items
from rehearsal.mission import OPTIONAL_PARAMS, Mission
from rehearsal.navigation import nav_params
from rehearsal.scenario import Scenario, autopilot_params
from rehearsal.stack import STARTUP_TIMEOUT_S, Stack
from sitl.sensor_profiles import SensorProfile
from sitl.sensors import Home

log = logging.getLogger("roboboat.rehearse")

REALTIME_TAIL_S = 0.5  # real time: vehicle seconds run past the plan, so its last frame is logged


@dataclass
class Flight:
    """What the ground station saw."""

    monitor: MonitorResult
    armed_wall_s: float  # perf_counter() at arming: the plan's wall time starts here
    params_unknown: list[str] = field(default_factory=list)  # optional, not on the vehicle
    incidents: list[dict] = field(default_factory=list)  # what the player did, and when


def set_scenario_params(link: Link, scn: Scenario,
                        sensors: SensorProfile | None = None) -> list[str]:
    """Send the scenario's parameters (the real-actuator set the offline runner gives its
    vehicle, with the estimator set up for `sensors`, or truth feedback without);
    returns the optional ones the autopilot lacks."""
    return set_params(link, autopilot_params(scn, sensors=sensors))


def set_params(link: Link, params: dict[str, float]) -> list[str]:
    """Send parameters; returns the optional ones the autopilot lacks (an unknown
    required one is an error).

    Which parameters exist comes from the vehicle's parameter list (data), not from the
    wording of a refusal."""
    if not params:
        return []
    known = list_params(link)
    unknown = [name for name in params if name not in known]
    required = [name for name in unknown if name not in OPTIONAL_PARAMS]
    if required:
        raise RehearsalError(f"the autopilot has no parameter {', '.join(required)}")
    for name in unknown:
        log.warning("the autopilot has no parameter %s; this rehearsal differs from "
                    "roboboat-offline", name)
    for name, value in params.items():
        if name not in unknown:
            set_param(link, name, value)
    return unknown


def upload(link: Link, mission: Mission) -> None:
    """Waypoints by the mission protocol; tracks and scenarios by MAVLink FTP."""
    if mission.kind == "waypoints":
        upload_items(link, read_mission_file(mission.path))
    else:
        text = mission.track_text if mission.track_text is not None else track_text_for(
            mission.path)
        link.ftp_put(text.encode("utf-8"), ACTIVE_TRACK_PATH)


def fly(link: Link, stack: Stack, mission: Mission, *, duration_s: float | None,
        timeout_s: float, progress: bool = False, realtime: bool = False,
        sensors: SensorProfile | None = None) -> Flight:
    """Set up, arm in AUTO and follow the mission until it ends.

    It ends when the mission completes (no known duration), when the sitl stops itself
    (lockstep: --duration), or in real time `duration_s` of vehicle time after arming."""
    with stack.dead_process_first():
        unknown = (set_scenario_params(link, mission.scenario, sensors) if mission.scenario
                   else set_params(link, nav_params(sensors) if sensors is not None else {}))
        upload(link, mission)
        player = set_up_incidents(link, mission)
        # pre-arm first: a waypoint mission needs the home position (first GPS fix)
        if not link.wait_ready_to_arm(STARTUP_TIMEOUT_S):
            stack.check_alive()
            raise RehearsalError(f"pre-arm checks still failing after {STARTUP_TIMEOUT_S:g} s")
        link.set_mode("AUTO")
        stack.flying = True  # from the arming command on, the sitl may run to its end
        link.arm(True)  # armed in AUTO: the plan starts at this frame (sim time 0 in lockstep)
        armed_wall = time.perf_counter()
        clock: dict[str, float | None] = {"armed_s": None, "now_s": None}

        def on_message(msg: object) -> None:
            if hasattr(msg, "time_boot_ms"):
                clock["now_s"] = msg.time_boot_ms / 1000.0
                if clock["armed_s"] is None:
                    clock["armed_s"] = clock["now_s"]
            if player is not None:
                player.on_message(msg, clock["now_s"], clock["armed_s"])

        def stop() -> bool:
            stack.check_alive()
            if not stack.sitl.running():
                return True
            if realtime and duration_s is not None and clock["armed_s"] is not None:
                return clock["now_s"] >= clock["armed_s"] + duration_s + REALTIME_TAIL_S
            return False

        mon = monitor(link, timeout_s, progress=progress, stop=stop,
                      stop_on_complete=duration_s is None, duration_s=duration_s,
                      on_message=on_message)
        if player is not None:
            link.silent = False  # a GCS silence never outlives the flight
    return Flight(mon, armed_wall, unknown, player.records if player is not None else [])


def set_up_incidents(link: Link, mission: Mission, home: Home | None = None
                     ) -> IncidentPlayer | None:
    """The mission's [setup] (parameters, fence, rally points) before arming, and the
    player of its [[incident]] tables (None without any); docs/injection.md#incidents."""
    setup, home = mission.setup, home or Home()
    if setup.params:
        set_params(link, setup.params)
    if setup.fence_m:
        upload_items(link, fence_items(setup, home), M.MAV_MISSION_TYPE_FENCE)
    if setup.rally_m:
        upload_items(link, rally_items(setup, home), M.MAV_MISSION_TYPE_RALLY)
    if not mission.incidents:
        return None
    # PARAM_VALUE carries float32: 7 significant digits give back the value that was set
    values = {name: float(f"{value:.7g}") for name, (value, _t) in read_all(link).items()}
    return IncidentPlayer(link, mission.incidents, values)
