"""Track files as uploaded to the vehicle (`/tracks/active.toml` over MAVLink FTP).

A track file is sent as it is (after validating it here, so a typo is reported with the
file and field before anything is sent). A thesis scenario file is turned into the track
it flies: its track file's table with the scenario's [heading] law and initial offset,
written back as TOML. `autopilot.planning.tracks.track_from_table` of that text is the same
trajectory `rehearsal.scenario.load_scenario` builds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from autopilot.planning.tracks import TrackFileError, track_from_table
from datafile import Table, parse_toml, read_toml
from links.gcs import ACTIVE_TRACK_PATH as ACTIVE_TRACK_PATH  # where the vehicle reads it

# A scenario file's top-level keys (rehearsal/scenario.py reads them with this list).
# Defined here, the lower layer, because the tools that upload a scenario as its track
# must tell a scenario from a track file too.
#: Tables only a rehearsal reads (docs/injection.md#incidents): never uploaded.
REHEARSAL_KEYS = ("incident", "setup")
SCENARIO_KEYS = ("name", "description", "track", "heading", "environment", "vessel",
                 "design", "gains", "thesis_results", *REHEARSAL_KEYS)
# keys only a scenario has: a file with one of them and no `shape` is a scenario even
# when its `track` key is misspelt, so the scenario reader names the misspelt key
_SCENARIO_ONLY_KEYS = ("track", "environment", "vessel", "design", "gains", "thesis_results")


def _toml_value(where: str, v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"{where}: {v} cannot be written to a track file")
        return repr(v)  # shortest round-trip text: the vehicle parses the same double
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(where, e) for e in v) + "]"
    raise ValueError(f"{where}: cannot write {type(v).__name__} to TOML")


def dump_track_toml(table: dict[str, Any]) -> str:
    """TOML text of a track table (scalars, lists, one level of sub-tables)."""
    lines = [f"{k} = {_toml_value(k, v)}" for k, v in table.items() if not isinstance(v, dict)]
    for k, v in table.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"] + [f"{kk} = {_toml_value(f'{k}.{kk}', vv)}"
                                       for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


def is_scenario_table(doc: Mapping[str, Any]) -> bool:
    """A scenario names its track (`track = "..."`); a track file has a `shape`; without
    either, a scenario-only table ([environment], [gains], ...) makes it a scenario."""
    if "track" in doc:
        return True
    return "shape" not in doc and any(k in doc for k in _SCENARIO_ONLY_KEYS)


def is_scenario(path: Path | str) -> bool:
    """Whether the file at `path` is a scenario (see is_scenario_table)."""
    return is_scenario_table(read_toml(path, TrackFileError))


def without_rehearsal_tables(doc: Mapping[str, Any]) -> dict[str, Any]:
    """A track or scenario table without its [[incident]] / [setup] tables."""
    return {k: v for k, v in doc.items() if k not in REHEARSAL_KEYS}


def track_text_for(path: Path | str) -> str:
    """The text to upload for a track or scenario file; raises TrackFileError/ValueError
    naming the file and field when it would not load on the vehicle."""
    path = Path(path)
    doc = read_toml(path, TrackFileError)
    if not is_scenario_table(doc):
        if any(k in doc for k in REHEARSAL_KEYS):  # the vehicle reads the track alone
            doc = without_rehearsal_tables(doc)
            text = dump_track_toml(doc)
            track_from_table(parse_toml(text, str(path), TrackFileError), str(path))
            return text
        track_from_table(doc, str(path))  # validate: the same check the vehicle makes
        return path.read_text(encoding="utf-8")
    scenario = Table(doc, str(path), error=TrackFileError)
    scenario.check_keys(SCENARIO_KEYS)
    track_path = (path.parent / scenario.text("track")).resolve()
    table = without_rehearsal_tables(read_toml(track_path, TrackFileError))
    if "heading" in doc:
        table["heading"] = doc["heading"]
    vessel = scenario.table("vessel", optional=True)
    table["initial_offset_m"] = list(vessel.raw("initial_offset_m", [0.0, 0.0]))
    table["name"] = str(doc.get("name", path.stem))
    text = dump_track_toml(table)
    source = f"{path} (track {track_path.name})"
    track_from_table(parse_toml(text, source, TrackFileError), source)
    return text


def retimed_track_text(text: str, time_map_table: Mapping[str, list[float]],
                       source: str) -> str:
    """A track file's text with its re-timed traversal added as a [time_map] table
    (autopilot.planning.retiming.TimeMap.as_table): the same path, flown slower where
    the thrust runs out. Validated as the vehicle will read it."""
    table = parse_toml(text, source, TrackFileError)
    table["time_map"] = dict(time_map_table)
    out = dump_track_toml(table)
    track_from_table(parse_toml(out, source, TrackFileError), source)
    return out
