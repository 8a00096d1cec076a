"""Plays a mission file's incidents (rehearsal.incidents) on the rehearsal's ground-station
link, and uploads its [setup] fence and rally points (docs/injection.md#incidents).

The player runs inside the rehearsal's monitor loop: it never waits for an answer (that
would swallow the monitor's messages); the sitl's events.json says when each value was
applied (rehearsal.incident_report).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

from gcs_scripts.connection import Link, M
from links.sim_params import SIM_PARAMS
from rehearsal.incidents import Incident, Setup
from sitl.sensors import Home

log = logging.getLogger("roboboat.rehearse")


@dataclass
class _Running:
    incident: Incident
    restore: dict[str, float]  # SIM_* values to put back
    end_t_s: float


class IncidentPlayer:
    """Plays incidents on a link during the monitor loop; `records` is the report's list.

    `update(t_s, seq)` is called with the vehicle's time since arming (and the mission's
    current item when known); due actions are sent at once, never waited for."""

    def __init__(self, link: Link, incidents: tuple[Incident, ...],
                 sim_values: dict[str, float]) -> None:
        self.link = link
        self.todo = sorted(incidents, key=lambda i: (i.t_s is None, i.t_s or 0.0, i.index))
        self.values = {k: v for k, v in sim_values.items() if k in SIM_PARAMS}
        self.running: list[_Running] = []
        self.records: list[dict[str, Any]] = []
        self._silent_until_wall: float | None = None
        self._silencer: Incident | None = None
        self._deferred: list[dict[str, float]] = []
        self._last_sent: dict[str, float] = {}
        self.seq: int | None = None
        self.armed_s = 0.0  # vehicle clock at arming [s]

    @property
    def done(self) -> bool:
        return not self.todo and not self.running and self._silent_until_wall is None

    def on_message(self, msg: Any, now_s: float | None, armed_s: float | None) -> None:
        """Feed every monitored message with the vehicle clock (time_boot_ms) now and at
        arming, when known: incident times count from arming."""
        if msg.get_type() == "MISSION_CURRENT":
            self.seq = int(msg.seq)
        if now_s is not None and armed_s is not None:
            self.armed_s = armed_s
            self.update(now_s - armed_s)

    def update(self, t_s: float) -> None:
        now = time.monotonic()
        if self._silent_until_wall is not None and now >= self._silent_until_wall:
            self._silent_until_wall = None
            self.link.silent = False
            self._record(t_s, "restored", "the rehearsal's GCS sends again (heartbeats, "
                         "requests)", self._silencer)
            for values in self._deferred:
                self._send(values)
            self._deferred.clear()
        for run in [r for r in self.running if t_s >= r.end_t_s]:
            self.running.remove(run)
            self._set(run.restore)
            self._record(t_s, "restored", f"{run.incident.what} over: " + ", ".join(
                f"{k} = {v:g}" for k, v in run.restore.items()), run.incident)
        for inc in [i for i in self.todo if self._due(i, t_s)]:
            self.todo.remove(inc)
            self._start(inc, t_s, now)

    def _due(self, inc: Incident, t_s: float) -> bool:
        if inc.t_s is not None:
            return t_s >= inc.t_s
        return self.seq is not None and self.seq >= inc.at_item

    def _start(self, inc: Incident, t_s: float, now_wall: float) -> None:
        values = dict(inc.sets)
        if inc.fail_thruster is not None:
            mask = int(values.get("SIM_ENGINE_FAIL", self.values.get("SIM_ENGINE_FAIL", 0)))
            values["SIM_ENGINE_FAIL"] = float(mask | (1 << (inc.fail_thruster - 1)))
            values.setdefault("SIM_ENGINE_MUL", 0.0)
        restore = {k: self.values.get(k, SIM_PARAMS[k].default) for k in values}
        self._set(values)
        if inc.gcs_silence_s is not None:
            self._silent_until_wall = max(self._silent_until_wall or 0.0,
                                          now_wall + inc.gcs_silence_s)
            self.link.silent = True
            self._silencer = inc
        end = (inc.until_t_s if inc.until_t_s is not None
               else t_s + inc.duration_s if inc.duration_s is not None else None)
        if values and end is not None:
            self.running.append(_Running(inc, restore, end))
        detail = f"at {inc.trigger_text()}: {inc.what}"
        if end is not None:
            detail += f", until t = {end:g} s"
        self._record(t_s, "started", detail, inc)

    def _set(self, values: dict[str, float]) -> None:
        self.values |= values
        self._last_sent |= values
        if self.link.silent:
            self._deferred.append(values)
        else:
            self._send(values)

    def _send(self, values: dict[str, float]) -> None:
        for name, value in values.items():
            self.link.conn.mav.param_set_send(self.link.target_system,
                                              self.link.target_component,
                                              name.encode("ascii"), float(value),
                                              M.MAV_PARAM_TYPE_REAL32)
            log.info("incident: PARAM_SET %s = %g", name, value)

    def _record(self, t_s: float, phase: str, detail: str, inc: Incident | None = None) -> None:
        self.records.append({"t_s": round(t_s, 3), "vehicle_t_s": round(t_s + self.armed_s, 3),
                             "kind": "incident",
                             "what": inc.what if inc is not None else "gcs silence",
                             "phase": phase, "detail": detail,
                             "index": inc.index if inc is not None else None,
                             "sent": dict(self._last_sent)})
        self._last_sent = {}
        log.info("incident at t = %.2f s: %s", t_s, detail)


def _geodetic_items(points: tuple[tuple[float, float], ...], command: int, frame: int,
                    mission_type: int, home: Home, param1: float = 0.0) -> list:
    import pymap3d

    from autopilot.mavlink.mission_store import MissionItem

    items = []
    for i, (x, y) in enumerate(points):
        lat, lon, _h = pymap3d.enu2geodetic(x, y, 0.0, home.lat_deg, home.lon_deg, home.alt_m)
        items.append(MissionItem(i, frame, command, param1=param1, x=round(lat * 1e7),
                                 y=round(lon * 1e7), mission_type=mission_type))
    return items


def fence_items(setup: Setup, home: Home) -> list:
    """The inclusion polygon as MISSION_ITEM_INTs (mission_type FENCE; param1: vertices)."""
    return _geodetic_items(setup.fence_m, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                           M.MAV_FRAME_GLOBAL, M.MAV_MISSION_TYPE_FENCE, home,
                           float(len(setup.fence_m)))


def rally_items(setup: Setup, home: Home) -> list:
    """The rally points as MISSION_ITEM_INTs (mission_type RALLY)."""
    return _geodetic_items(setup.rally_m, M.MAV_CMD_NAV_RALLY_POINT,
                           M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_MISSION_TYPE_RALLY, home)
