"""The rehearsal's report: metrics.json, log.csv, events.json, figures and report.md,
the same files the offline runner writes, from the merged RunLog and the processes' logs
(docs/rehearsal.md#metrics, #report).

Imported once a run has flown (it pulls in matplotlib and the offline runner, ≈ 1 s), so
a run that fails at start-up is reported without that wait."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from autopilot.core.vehicle_model import load_vehicle_model
from autopilot.planning.feasibility import Feasibility, check_reference
from gcs_scripts.monitor import MonitorResult
from rehearsal.incident_report import incident_event_rows
from rehearsal.merge import CONTROL_HZ, failed_thrusters, read_events, read_json
from rehearsal.metrics import compute_metrics, navigation_metrics
from rehearsal.mission import Mission
from rehearsal.offline import bare_track_conditions, feasibility_of, planning_voltage
from rehearsal.report_folder import event_rows, write_folder
from rehearsal.runlog import RunLog
from sitl.sensor_profiles import SensorProfile


def feasibility_for(mission: Mission) -> Feasibility | None:
    """The reference against the thrust envelope: a scenario at the voltage the offline
    runner uses (its fixed supply, else the autopilot's nominal one) in its current; a
    bare track as rehearsal.retime judges it (offline.bare_track_conditions); None for a
    waypoint mission (its timing is the vehicle's own)."""
    model = load_vehicle_model()
    scn = mission.scenario
    if scn is not None:
        return feasibility_of(scn, model, planning_voltage(scn, model))
    if mission.trajectory is None:
        return None
    return check_reference(mission.trajectory, model, *bare_track_conditions(model))


def _track_speed(mission: Mission, runlog: RunLog) -> tuple[float, float, float]:
    if mission.trajectory is not None:
        return mission.trajectory.speed_statistics(4001)
    v = np.hypot(np.diff(runlog.col("xd_m")), np.diff(runlog.col("yd_m"))) * CONTROL_HZ
    return (float(np.mean(v)), float(np.max(v)), float(np.min(v))) if len(v) else (0, 0, 0)


def rehearsal_metrics(mission: Mission, runlog: RunLog, *, seed: int, wall_s: float,
                      log_dir: Path, feasibility: Feasibility | None, realtime: bool,
                      speed: float, exit_codes: dict[str, int], flight: MonitorResult,
                      params_unknown: list[str], sensors: SensorProfile | None = None) -> dict:
    """The offline runner's metrics, plus what only the processes know: the sitl's
    summary (the vessel profile it ran, fit-box excursions, capsize) and the thrusters
    the autopilot declared failed (its events.jsonl)."""
    m = compute_metrics(runlog, scenario=mission.name, seed=seed, wall_time_s=wall_s,
                        track_speed=_track_speed(mission, runlog), ideal=False)
    if feasibility is not None:
        m["feasibility"] = feasibility.as_dict()
    summary = read_json(log_dir / "sitl" / "sitl_summary.json", {})
    m["fit_box_excursions"] = summary.get("fit_box_excursions")
    m["capsized"] = summary.get("capsized")
    m["failed_thrusters_detected"] = failed_thrusters(
        read_events(log_dir / "autopilot" / "events.jsonl"))
    m["vessel_profile"] = summary.get("vessel_profile")
    m["conditions"] = summary.get("conditions")
    scn = mission.scenario
    m["supply_voltage_v"] = scn.supply_voltage_v if scn is not None else None
    m |= navigation_metrics(runlog, sensors)
    m["rehearsal"] = {"mode": "realtime" if realtime else "lockstep",
                      "speed": speed if realtime else None, "exit_codes": exit_codes,
                      "items_reached": flight.reached, "mission_complete": flight.completed,
                      "params_unknown_to_autopilot": params_unknown,
                      "answer_lag": summary.get("answer_lag") if realtime else None}
    return m


def rehearsal_events(log_dir: Path, statustext: list[tuple[float, str]],
                     incidents: list[dict] = ()) -> list[dict]:
    """events.json: the sitl's events, the autopilot's (events.jsonl: thruster failures,
    failsafes, ...), the incidents played (docs/injection.md#report) and the vehicle's
    messages, every field kept, sorted by time."""
    return event_rows(read_json(log_dir / "sitl" / "events.json", []),
                      read_events(log_dir / "autopilot" / "events.jsonl"),
                      incident_event_rows(incidents), statustext=statustext)


def write_report(out: Path, mission: Mission, metrics: dict, runlog: RunLog,
                 statustext: list[tuple[float, str]], feasibility: Feasibility | None,
                 figures: bool) -> None:
    """The report folder, by the offline runner's writer (rehearsal.report_folder); a
    track or waypoint mission has no thesis row, and a waypoint mission no feasibility."""
    scn = mission.scenario
    write_folder(out, name=mission.name, title=f"{mission.name} (T200, MAVLink rehearsal)",
                 description=scn.description if scn is not None else str(mission.path),
                 metrics=metrics, runlog=runlog,
                 events=rehearsal_events(out / "logs", statustext,
                                         metrics.get("incidents") or []),
                 plan_s=mission.duration_s, thesis=scn.thesis if scn is not None else None,
                 feasibility=feasibility, figures=figures)
