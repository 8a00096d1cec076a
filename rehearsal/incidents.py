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
and the field (`incident[2].set.SIM_WIND_SPD`). rehearsal.incident_player plays them,
rehearsal.incident_report says what came of them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from datafile import DataFileError, Table
from gcs_scripts.track_files import REHEARSAL_KEYS
from links.sim import N_THRUSTERS
from links.sim_params import SIM_PARAMS

INCIDENT_KEYS = ("t_s", "at_item", "set", "fail_thruster", "gcs_silence_s", "duration_s",
                 "until_t_s", "what")
SETUP_KEYS = ("params", "fence_m", "rally_m")
__all__ = ["REHEARSAL_KEYS", "Incident", "IncidentError", "Setup", "load_incidents"]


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
