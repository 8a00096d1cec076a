"""The rehearsal's report: metrics.json, log.csv, events.json, figures and report.md,
the same files the offline runner writes, from the merged RunLog and the processes' logs
(docs/rehearsal.md#metrics, #report).

Imported once a run has flown (it pulls in matplotlib and the offline runner, ≈ 1 s), so
a run that fails at start-up is reported without that wait."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from autopilot.core.vehicle_model import load_vehicle_model
from autopilot.planning.feasibility import Feasibility
from gcs_scripts.monitor import MonitorResult
from rehearsal.incident_report import incident_lines
from rehearsal.merge import CONTROL_HZ, failed_thrusters, read_events, read_json
from rehearsal.metrics import compute_metrics, navigation_metrics
from rehearsal.mission import Mission
from rehearsal.offline import RunResult, feasibility_of, write_outputs
from rehearsal.report import navigation_lines, row_table, write_figures
from rehearsal.runlog import RunLog
from rehearsal.scenario import Scenario
from sitl.sensor_profiles import SensorProfile


def feasibility_for(scn: Scenario) -> Feasibility:
    """The reference against the thrust envelope, at the voltage the offline runner uses
    (the scenario's fixed supply, else the autopilot's nominal one)."""
    model = load_vehicle_model()
    voltage = scn.supply_voltage_v if scn.supply_voltage_v is not None else model.nominal_supply_v
    return feasibility_of(scn, model, voltage)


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
    scn = mission.scenario
    m["supply_voltage_v"] = scn.supply_voltage_v if scn is not None else None
    m |= navigation_metrics(runlog, sensors)
    m["rehearsal"] = {"mode": "realtime" if realtime else "lockstep",
                      "speed": speed if realtime else None, "exit_codes": exit_codes,
                      "items_reached": flight.reached, "mission_complete": flight.completed,
                      "params_unknown_to_autopilot": params_unknown}
    return m


def write_report(out: Path, mission: Mission, metrics: dict, runlog: RunLog,
                 statustext: list[tuple[float, str]], feasibility: Feasibility | None,
                 figures: bool) -> None:
    """Scenario: exactly what offline.write_outputs writes; track / waypoints: the same
    files without the parts that need a scenario (thesis numbers, feasibility)."""
    sim_events = read_json(out / "logs" / "sitl" / "events.json", [])
    events = [SimpleNamespace(t_s=e.get("t_s"), kind=e.get("kind"), detail=e.get("detail"))
              for e in sim_events]
    scn = mission.scenario
    if scn is not None and feasibility is not None:
        write_outputs(RunResult(scn, False, metrics["seed"], metrics, runlog, feasibility,
                                events, statustext), out, figures=figures)
        add_incident_events(out / "events.json", metrics.get("incidents", []))
        _append(out / "report.md", incident_lines(metrics))
        return
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    runlog.save_csv(str(out / "log.csv"))
    rows = [{"t_s": e.t_s, "kind": e.kind, "detail": e.detail} for e in events]
    rows += [{"t_s": t, "kind": "statustext", "detail": text} for t, text in statustext]
    (out / "events.json").write_text(json.dumps(rows, indent=1) + "\n")
    add_incident_events(out / "events.json", metrics.get("incidents", []))
    title = f"{mission.name} (T200, MAVLink rehearsal)"
    if figures:
        write_figures(runlog, out, title)
    (out / "report.md").write_text(f"# {title}\n\n{mission.path}\n\n"
                                   + row_table(mission.name, metrics, None)
                                   + navigation_lines(metrics) + incident_lines(metrics))


def _append(path: Path, text: str) -> None:
    if text:
        with path.open("a", encoding="utf-8") as fh:
            fh.write(text)


def add_incident_events(events_json: Path, incidents: list[dict]) -> None:
    """The played incidents as events.json rows {t_s, kind "incident", what, detail},
    in time order with the rest (docs/injection.md#report)."""
    if not incidents:
        return
    rows = json.loads(events_json.read_text())
    for rec in incidents:
        detail = rec["detail"]
        if rec.get("applied_t_s") is not None:
            detail += f" (applied by the sitl at t = {rec['applied_t_s']:g} s)"
        if rec.get("refused"):
            detail += f" (refused: {rec['refused']})"
        rows.append({"t_s": rec.get("applied_t_s", rec["t_s"]), "kind": "incident",
                     "what": rec["what"], "phase": rec["phase"], "detail": detail})
    rows.sort(key=lambda r: (r.get("t_s") is None, r.get("t_s") or 0.0))
    events_json.write_text(json.dumps(rows, indent=1) + "\n")
