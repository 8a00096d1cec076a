"""Incidents scripted in a scenario or track file, played by `roboboat-rehearse` as a
ground station would (docs/injection.md#incidents).

    [[incident]]
    t_s = 60.0                      # vehicle seconds after arming (or at_item = K)
    set = { SIM_WIND_SPD = 8.0 }    # SIM_* values, sent by PARAM_SET
    duration_s = 30.0               # optional: restore the values before (or until_t_s)
    what = "squall"                 # optional label for the report

    [[incident]]
    at_item = 3
    fail_thruster = 1               # SIM_ENGINE_FAIL bit 0 (and SIM_ENGINE_MUL 0)

    [[incident]]
    t_s = 40.0
    gcs_silence_s = 20.0            # the rehearsal's GCS sends nothing, not even heartbeats

    [setup]                         # before arming: parameters, a fence, rally points
    params = { FENCE_ENABLE = 1, FENCE_ACTION = 1 }
    fence_m = [[-60, -35], [60, -35], [60, 35], [-60, 35]]   # inclusion polygon, ENU m
    rally_m = [[0, 0]]

Validated when the mission is loaded, before any process starts; errors name the file
and the field (`incident[2].set.SIM_WIND_SPD`). The player runs inside the rehearsal's
monitor loop: it never waits for an answer (that would swallow the monitor's messages),
the sitl's events.json says when each value was applied.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from datafile import DataFileError, Table
from gcs_scripts.connection import Link, M
from gcs_scripts.track_files import REHEARSAL_KEYS
from links.sim import N_THRUSTERS
from links.sim_params import SIM_PARAMS
from sitl.sensors import Home

log = logging.getLogger("roboboat.rehearse")

INCIDENT_KEYS = ("t_s", "at_item", "set", "fail_thruster", "gcs_silence_s", "duration_s",
                 "until_t_s", "what")
SETUP_KEYS = ("params", "fence_m", "rally_m")
__all__ = ["REHEARSAL_KEYS", "Incident", "IncidentError", "IncidentPlayer", "Setup",
           "load_incidents"]


class IncidentError(DataFileError):
    """An [[incident]] or [setup] table is invalid; names the file and the field."""


@dataclass(frozen=True)
class Incident:
    """One scripted incident: when, what, and for how long."""

    index: int  # position in the file (0-based)
    t_s: float | None  # vehicle seconds after arming
    at_item: int | None  # or: when MISSION_CURRENT reaches this item
    sets: dict[str, float]  # SIM_* values
    fail_thruster: int | None  # thesis thruster 1..4
    gcs_silence_s: float | None  # [s wall]: what the autopilot hears a GCS in
    duration_s: float | None  # restore after this many vehicle seconds
    until_t_s: float | None  # or at this vehicle time
    what: str

    def trigger_text(self) -> str:
        return f"t = {self.t_s:g} s" if self.t_s is not None else f"item {self.at_item}"


@dataclass(frozen=True)
class Setup:
    """What a rehearsal sets before arming."""

    params: dict[str, float] = field(default_factory=dict)
    fence_m: tuple[tuple[float, float], ...] = ()  # inclusion polygon, ENU m from home
    rally_m: tuple[tuple[float, float], ...] = ()


def _label(inc: Table, sets: dict[str, float], fail: int | None, silence: float | None) -> str:
    parts = [f"{k} = {v:g}" for k, v in sets.items()]
    if fail is not None:
        parts.append(f"thruster {fail} lost")
    if silence is not None:
        parts.append(f"GCS silent {silence:g} s")
    return inc.text("what", "; ".join(parts))


def _incident(t: Table, index: int) -> Incident:
    t.check_keys(INCIDENT_KEYS)
    if ("t_s" in t) == ("at_item" in t):
        raise t.error(None, "give exactly one of t_s and at_item")
    t_s = t.number("t_s", lo=0.0, unit="s") if "t_s" in t else None
    at_item = t.integer("at_item", lo=0, hi=65534) if "at_item" in t else None
    sets: dict[str, float] = {}
    if "set" in t:
        st = t.table("set")
        st.check_keys(tuple(SIM_PARAMS))
        for name in st:
            value = st.number(name)
            why = SIM_PARAMS[name].refusal(value)
            if why is not None:
                raise st.error(name, why)
            sets[name] = value
    fail = t.integer("fail_thruster", lo=1, hi=N_THRUSTERS) if "fail_thruster" in t else None
    silence = (t.number("gcs_silence_s", lo=0.0, lo_open=True, hi=3600.0, unit="s")
               if "gcs_silence_s" in t else None)
    if not sets and fail is None and silence is None:
        raise t.error(None, "nothing happens: give set, fail_thruster or gcs_silence_s")
    if "duration_s" in t and "until_t_s" in t:
        raise t.error("until_t_s", "give duration_s or until_t_s, not both")
    duration = t.number("duration_s", lo=0.0, lo_open=True, unit="s") if "duration_s" in t \
        else None
    until = t.number("until_t_s", lo=0.0, unit="s") if "until_t_s" in t else None
    if until is not None and (t_s is None or until <= t_s):
        raise t.error("until_t_s", "needs t_s and must be later than it (at_item: use "
                      "duration_s)")
    if (duration is not None or until is not None) and not (sets or fail is not None):
        raise t.error("duration_s", "restores set / fail_thruster values; gcs_silence_s "
                      "has its own length")
    return Incident(index, t_s, at_item, sets, fail, silence, duration, until,
                    _label(t, sets, fail, silence))


def _points(t: Table, key: str, at_least: int) -> tuple[tuple[float, float], ...]:
    raw = t.raw(key, [])
    ok = (isinstance(raw, list) and len(raw) >= at_least
          and all(isinstance(p, list) and len(p) == 2
                  and all(isinstance(c, int | float) and not isinstance(c, bool)
                          and math.isfinite(c) for c in p) for p in raw))
    if not ok:
        raise t.error(key, f"expected at least {at_least} [x, y] points in metres (ENU from "
                      f"home), got {raw!r}")
    return tuple((float(x), float(y)) for x, y in raw)


def load_incidents(doc: Mapping[str, Any], file: str) -> tuple[tuple[Incident, ...], Setup]:
    """The [[incident]] list and the [setup] table of a mission file's top level."""
    top = Table(doc, file, error=IncidentError)
    raw = top.raw("incident", [])
    if not isinstance(raw, list) or not all(isinstance(x, Mapping) for x in raw):
        raise top.error("incident", "expected [[incident]] tables")
    incidents = tuple(_incident(Table(x, file, error=IncidentError, path=f"incident[{i}]"), i)
                      for i, x in enumerate(raw))
    setup = Setup()
    if "setup" in top:
        s = top.table("setup")
        s.check_keys(SETUP_KEYS)
        params: dict[str, float] = {}
        if "params" in s:
            p = s.table("params")
            params = {name: p.number(name) for name in p}
        setup = Setup(params, _points(s, "fence_m", 3) if "fence_m" in s else (),
                      _points(s, "rally_m", 1) if "rally_m" in s else ())
    return incidents, setup


# ---- playing -------------------------------------------------------------------------
@dataclass
class _Running:
    incident: Incident
    start_t_s: float
    restore: dict[str, float]  # SIM_* values to put back
    end_t_s: float | None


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
        for run in [r for r in self.running if r.end_t_s is not None and t_s >= r.end_t_s]:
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
            self.running.append(_Running(inc, t_s, restore, end))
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


# ---- setup ---------------------------------------------------------------------------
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


def with_applied_times(records: list[dict[str, Any]], sitl_events: list[dict[str, Any]]
                       ) -> list[dict[str, Any]]:
    """Each record's `applied_t_s`: the sitl's time (its events.json, "sim_param") of the
    first value it sent taking effect, in the record's clock (seconds since arming)."""
    applied = [e for e in sitl_events if e.get("kind") in ("sim_param", "sim_param_refused")]
    out = []
    for rec in records:
        rec = dict(rec)
        offset = rec["vehicle_t_s"] - rec["t_s"]
        hits = [e for e in applied if e.get("name") in rec.get("sent", {})
                and e["t_s"] >= rec["vehicle_t_s"] - 1e-6]
        if hits:
            first = min(hits, key=lambda e: e["t_s"])
            rec["applied_t_s"] = round(first["t_s"] - offset, 3)
            if first["kind"] == "sim_param_refused":
                rec["refused"] = first.get("detail")
        out.append(rec)
    return out


# ---- outcome -------------------------------------------------------------------------
#: How long after an incident its response is looked at, at most [s vehicle time].
RESPONSE_WINDOW_S = 30.0


def with_outcomes(records: list[dict[str, Any]], runlog: Any,
                  statustext: list[tuple[float, str]], plan_end_s: float
                  ) -> list[dict[str, Any]]:
    """Each started incident's `outcome`: the tracking error over its span (to its
    restore, else RESPONSE_WINDOW_S) against the same length before it, and what the
    vehicle said meanwhile (its STATUSTEXTs)."""
    import numpy as np

    t = runlog.col("t_s")
    e = np.hypot(runlog.col("x_m") - runlog.col("xd_m"), runlog.col("y_m") - runlog.col("yd_m"))
    out = []
    for rec in records:
        rec = dict(rec)
        if rec["phase"] == "started" and len(t):
            t0 = rec.get("applied_t_s", rec["t_s"])
            ends = [r.get("applied_t_s", r["t_s"]) for r in records
                    if r["phase"] == "restored" and r["index"] == rec["index"]]
            t1 = min([*ends, t0 + RESPONSE_WINDOW_S, plan_end_s])
            during = (t >= t0) & (t < t1)
            before = (t >= t0 - (t1 - t0)) & (t < t0)
            said = [(round(ts, 2), text) for ts, text in statustext if t0 <= ts < t1 + 5.0]
            rec["outcome"] = {
                "span_s": [round(t0, 2), round(t1, 2)],
                "e_xy_during_m": _stats(e[during]), "e_xy_before_m": _stats(e[before]),
                "statustext": said}
        out.append(rec)
    return out


def _stats(e: Any) -> dict[str, float] | None:
    return ({"mean": round(float(e.mean()), 4), "max": round(float(e.max()), 4)}
            if len(e) else None)


def incident_lines(metrics: dict[str, Any]) -> str:
    """The report's incident section: what was done when, and what the vehicle did."""
    recs = metrics.get("incidents") or []
    if not recs:
        return ""
    done = metrics.get("rehearsal", {}).get("mission_complete")
    lines = ["", "## Incidents", ""]
    for r in recs:
        at = r.get("applied_t_s", r["t_s"])
        lines.append(f"- t = {at:.1f} s: {r['what']} ({r['phase']})"
                     + (f"; refused: {r['refused']}" if r.get("refused") else ""))
        o = r.get("outcome")
        if o:
            d, b = o["e_xy_during_m"], o["e_xy_before_m"]
            if d:
                lines.append(f"  - e_xy over {o['span_s'][0]:.1f}–{o['span_s'][1]:.1f} s: "
                             f"mean {d['mean'] * 100:.1f} cm, max {d['max'] * 100:.1f} cm"
                             + (f" (before: mean {b['mean'] * 100:.1f} cm, max "
                                f"{b['max'] * 100:.1f} cm)" if b else ""))
            for ts, text in o["statustext"]:
                lines.append(f"  - t = {ts:.1f} s the vehicle said: {text}")
    failed = metrics.get("failed_thrusters_detected")
    if failed:
        lines.append(f"- thrusters the autopilot declared failed: {', '.join(map(str, failed))}")
    lines.append("- mission completed" if done else
                 f"- mission not completed within the {metrics.get('sim_time_s', 0):.0f} s flown")
    return "\n".join(lines) + "\n"
