"""Read and write mission files: QGroundControl `.plan` JSON and `QGC WPL 110` text.

Both are turned into the list of `MissionItem`s a ground station uploads to an
ArduPilot-style vehicle: item 0 is home, the mission proper starts at item 1.

- `.plan` (QGroundControl, https://docs.qgroundcontrol.com/master/en/qgc-dev-guide/
  file_formats/plan.html): `mission.plannedHomePosition` [lat, lon, alt AMSL] becomes
  item 0; each `mission.items[]` entry of type "SimpleItem" becomes one item with
  `params` = [p1..p4, lat, lon, alt] (JSON null = NaN). DO_JUMP's param1 in a plan is
  the *doJumpId* of its target, translated here to the target's sequence number (QGC
  does the same on upload). ComplexItems (surveys, corridor scans) and non-empty
  geoFence / rallyPoints are refused with an error rather than silently dropped.
- `QGC WPL 110` (Mission Planner / MAVProxy, pymavlink `mavwp`): one item per line,
  tab separated: seq current frame command p1 p2 p3 p4 lat lon alt autocontinue.
  Written with shortest round-trip float text, so 1e-7 degree coordinates survive.

Errors are `MissionFileError` (a ValueError) naming the file and the line or JSON field.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.mavlink.mission_store import LOCATION_COMMANDS, MissionItem, MissionItemError

M = mavlink
WPL_HEADER = "QGC WPL 110"
_RELATIVE_FRAMES = {M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
_QGC_ALT_MODE_RELATIVE = 1  # QGroundControl AltitudeMode: 1 relative to home, 2 AMSL
_QGC_ALT_MODE_AMSL = 2


class MissionFileError(ValueError):
    """A mission file is malformed; the message names the file and line/field."""


# --- QGroundControl .plan ------------------------------------------------------------
def _num(where: str, value: Any, allow_null: bool = True) -> float:
    if value is None and allow_null:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise MissionFileError(f"{where}: expected a number, got {value!r}")
    return float(value)


def _int(where: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise MissionFileError(f"{where}: expected an integer, got {value!r}")
    return value


def _get(where: str, obj: Any, key: str) -> Any:
    if not isinstance(obj, dict):
        raise MissionFileError(f"{where}: expected a JSON object")
    if key not in obj:
        raise MissionFileError(f"{where}.{key}: missing")
    return obj[key]


def read_plan(path: Path | str) -> list[MissionItem]:
    """Read a QGroundControl .plan file into mission items (item 0 = planned home)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise MissionFileError(f"{path}: cannot read: {exc}") from exc
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{path}:{exc.lineno}:{exc.colno}: invalid JSON: {exc.msg}") from exc
    where = str(path)
    if _get(where, doc, "fileType") != "Plan":
        raise MissionFileError(f"{where}.fileType: expected 'Plan'")
    for section, key in (("geoFence", "polygons"), ("geoFence", "circles"),
                         ("rallyPoints", "points")):
        if doc.get(section, {}).get(key):
            raise MissionFileError(f"{where}.{section}.{key}: not supported by this reader")
    mission = _get(where, doc, "mission")
    home = _get(f"{where}.mission", mission, "plannedHomePosition")
    hw = f"{where}.mission.plannedHomePosition"
    if not isinstance(home, list) or len(home) != 3:
        raise MissionFileError(f"{hw}: expected [lat, lon, alt]")
    lat, lon, alt = (_num(f"{hw}[{i}]", v, allow_null=False) for i, v in enumerate(home))
    try:
        items = [MissionItem.from_float_fields(0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT,
                                               0, 1, (0, 0, 0, 0), lat, lon, alt)]
    except MissionItemError as exc:
        raise MissionFileError(f"{hw}: {exc}") from exc
    raw_items = _get(f"{where}.mission", mission, "items")
    if not isinstance(raw_items, list):
        raise MissionFileError(f"{where}.mission.items: expected a list")
    jump_ids: dict[int, int] = {}
    for i, raw in enumerate(raw_items):
        iw = f"{where}.mission.items[{i}]"
        kind = _get(iw, raw, "type")
        if kind != "SimpleItem":
            raise MissionFileError(f"{iw}.type: {kind!r} not supported (only SimpleItem)")
        seq = len(items)
        params = _get(iw, raw, "params")
        if not isinstance(params, list) or len(params) != 7:
            raise MissionFileError(f"{iw}.params: expected a list of 7 values")
        p = [_num(f"{iw}.params[{k}]", v) for k, v in enumerate(params)]
        command = _int(f"{iw}.command", _get(iw, raw, "command"))
        frame = _int(f"{iw}.frame", _get(iw, raw, "frame"))
        auto = raw.get("autoContinue", True)
        if not isinstance(auto, bool):
            raise MissionFileError(f"{iw}.autoContinue: expected true/false")
        jump_id = raw.get("doJumpId", seq)
        jump_ids[_int(f"{iw}.doJumpId", jump_id)] = seq
        lat, lon = p[4], p[5]
        if command not in LOCATION_COMMANDS:  # QGC may write null x/y for DO items
            lat, lon = (0.0 if math.isnan(v) else v for v in (lat, lon))
        try:
            item = MissionItem.from_float_fields(seq, frame, command, 0, int(auto), p[:4],
                                                 lat, lon, p[6])
        except MissionItemError as exc:
            raise MissionFileError(f"{iw}.params: {exc}") from exc
        items.append(item)
    for i, item in enumerate(items[1:]):
        if item.command == M.MAV_CMD_DO_JUMP:
            target_id = int(item.param1)
            if target_id not in jump_ids:
                raise MissionFileError(
                    f"{where}.mission.items[{i}].params[0]: DO_JUMP to unknown doJumpId "
                    f"{target_id}"
                )
            items[i + 1] = replace(item, param1=float(jump_ids[target_id]))
    return items


def _json_num(v: float) -> float | int | None:
    if math.isnan(v):
        return None
    return int(v) if v.is_integer() and abs(v) < 2**53 else v


def write_plan(path: Path | str, items: Sequence[MissionItem],
               cruise_speed_mps: float = 0.5, vehicle_type: int = M.MAV_TYPE_SURFACE_BOAT) -> None:
    """Write mission items (item 0 = home) as a QGroundControl .plan file.

    DO_JUMP targets are written as doJumpIds, which here equal the sequence numbers.
    """
    if not items:
        raise ValueError("write_plan needs at least the home item (item 0)")
    home = items[0]
    out_items = []
    for item in items[1:]:
        x, y = item.float_xy()
        out_items.append({
            "AMSLAltAboveTerrain": None,
            "Altitude": _json_num(item.z),
            "AltitudeMode": (_QGC_ALT_MODE_RELATIVE if item.frame in _RELATIVE_FRAMES
                             else _QGC_ALT_MODE_AMSL),
            "autoContinue": bool(item.autocontinue),
            "command": item.command,
            "doJumpId": item.seq,
            "frame": item.frame,
            "params": [_json_num(v) for v in (item.param1, item.param2, item.param3,
                                              item.param4, x, y, item.z)],
            "type": "SimpleItem",
        })
    doc = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": cruise_speed_mps,
            "firmwareType": M.MAV_AUTOPILOT_ARDUPILOTMEGA,
            "globalPlanAltitudeMode": _QGC_ALT_MODE_RELATIVE,
            "hoverSpeed": cruise_speed_mps,
            "items": out_items,
            "plannedHomePosition": [home.lat_deg, home.lon_deg, home.z],
            "vehicleType": vehicle_type,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    Path(path).write_text(json.dumps(doc, indent=4, allow_nan=False) + "\n", encoding="utf-8")


# --- QGC WPL 110 ---------------------------------------------------------------------
def read_wpl(path: Path | str) -> list[MissionItem]:
    """Read a 'QGC WPL 110' waypoint file (item 0 = home)."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise MissionFileError(f"{path}: cannot read: {exc}") from exc
    if not lines or lines[0].strip() != WPL_HEADER:
        got = lines[0].strip() if lines else ""
        raise MissionFileError(f"{path}:1: expected header '{WPL_HEADER}', got {got!r}")
    items: list[MissionItem] = []
    for lineno, line in enumerate(lines[1:], start=2):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        cols = text.split()
        where = f"{path}:{lineno}"
        if len(cols) != 12:
            raise MissionFileError(f"{where}: expected 12 columns, got {len(cols)}")
        try:
            seq, current, frame, command = (int(c) for c in cols[0:4])
            autocontinue = int(cols[11])
        except ValueError as exc:
            raise MissionFileError(f"{where}: seq/current/frame/command/autocontinue "
                                   f"must be integers ({exc})") from exc
        try:
            p1, p2, p3, p4, lat, lon, alt = (float(c) for c in cols[4:11])
        except ValueError as exc:
            raise MissionFileError(f"{where}: params/lat/lon/alt must be numbers ({exc})") from exc
        if seq != len(items):
            raise MissionFileError(f"{where}: seq {seq}, expected {len(items)}")
        if seq == 0 and command == 0:
            command = M.MAV_CMD_NAV_WAYPOINT  # Mission Planner writes home as command 0
        try:
            items.append(MissionItem.from_float_fields(seq, frame, command, current,
                                                       autocontinue, (p1, p2, p3, p4),
                                                       lat, lon, alt))
        except MissionItemError as exc:
            raise MissionFileError(f"{where}: {exc}") from exc
    return items


def write_wpl(path: Path | str, items: Sequence[MissionItem]) -> None:
    """Write items as 'QGC WPL 110' (readable by pymavlink mavwp and Mission Planner)."""
    rows = [WPL_HEADER]
    for seq, item in enumerate(items):
        x, y = item.float_xy()
        values = (item.param1, item.param2, item.param3, item.param4, x, y, item.z)
        floats = "\t".join(repr(float(v)) for v in values)
        rows.append(f"{seq}\t{item.current}\t{item.frame}\t{item.command}\t{floats}"
                    f"\t{item.autocontinue}")
    Path(path).write_text("\n".join(rows) + "\n", encoding="utf-8")


#: Ground-station waypoint files (QGC's JSON plan, the WPL text Mission Planner also saves
#: as .txt), told apart by content.
WAYPOINT_SUFFIXES = (".plan", ".waypoints", ".txt")
#: What a mission file may be: waypoints, or a track or scenario (TOML).
MISSION_SUFFIXES = (*WAYPOINT_SUFFIXES, ".toml")


def check_mission_suffix(path: Path | str) -> None:
    """MissionFileError for a file that is no mission format by its name (say README.md),
    before its content is read as if it were one."""
    if Path(path).suffix.lower() not in MISSION_SUFFIXES:
        raise MissionFileError(f"{path}: not a mission file: expected a QGC .plan, a WPL "
                               ".waypoints (or .txt), or a track or scenario .toml")


def read_mission_file(path: Path | str) -> list[MissionItem]:
    """Read either format, chosen by content (JSON object vs WPL header)."""
    path = Path(path)
    try:
        head = path.read_text(encoding="utf-8").lstrip()[:1]
    except OSError as exc:
        raise MissionFileError(f"{path}: cannot read: {exc}") from exc
    return read_plan(path) if head == "{" else read_wpl(path)
