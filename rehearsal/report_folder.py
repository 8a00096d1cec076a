"""A run's report folder: metrics.json, log.csv, events.json, figures and report.md.

One writer for both paths (roboboat-offline and roboboat-rehearse), so the two folders
read the same (docs/report.md). Events are rows {t_s, kind, detail, ...} from every
source (the simulator, the vehicle, the vehicle's messages), sorted by time.
"""

from __future__ import annotations

import dataclasses
import json
import re
from collections.abc import Iterable
from pathlib import Path

from autopilot.planning.feasibility import Feasibility
from rehearsal.report import write_figures
from rehearsal.report_md import report_text
from rehearsal.runlog import RunLog

#: Vehicle events that are protocol bookkeeping (HEARTBEAT, mission progress), not news.
_PROTOCOL_EVENTS = frozenset({"StatusText", "StateChanged", "ItemReached", "PlanProgressed",
                              "HomeSet"})


def event_kind(cls_name: str) -> str:
    """ThrusterFailed -> thruster_failed: the kind a vehicle event is logged under."""
    return re.sub(r"(?<!^)(?=[A-Z])", "_", cls_name).lower()


def vehicle_event_rows(events: Iterable[object]) -> list[dict]:
    """The offline runner's vehicle events (dataclasses) as events.json rows, as the
    autopilot process logs them to events.jsonl; protocol bookkeeping is left out."""
    rows = []
    for e in events:
        name = type(e).__name__
        if name in _PROTOCOL_EVENTS or not dataclasses.is_dataclass(e):
            continue
        kind = getattr(type(e), "KIND", None) or event_kind(name)  # as the autopilot logs it
        rows.append({"kind": kind, **dataclasses.asdict(e)})
    return rows


def event_rows(*sources: Iterable[dict], statustext: Iterable[tuple[float, str]] = ()
               ) -> list[dict]:
    """All rows, t_s first, sorted by time (stable: a source's order is kept)."""
    rows = [{"t_s": r.get("t_s"), "kind": r.get("kind"), **r} for src in sources for r in src]
    rows += [{"t_s": t, "kind": "statustext", "detail": text} for t, text in statustext]
    return sorted(rows, key=lambda r: r["t_s"] if r["t_s"] is not None else -1.0)


def write_folder(out: Path, *, name: str, title: str, description: str, metrics: dict,
                 runlog: RunLog, events: list[dict], plan_s: float | None,
                 thesis: dict | None, feasibility: Feasibility | None, figures: bool) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    runlog.save_csv(str(out / "log.csv"))
    (out / "events.json").write_text(json.dumps(events, indent=1) + "\n")
    if figures:
        spans = feasibility.over_spans_s if feasibility is not None else ()
        flew = metrics.get("feedback")
        write_figures(runlog, out, title, infeasible_spans_s=spans, events=events,
                      on_estimate=None if flew is None else flew == "ekf")
    (out / "report.md").write_text(report_text(
        title=title, description=description, metrics=metrics, events=events,
        runlog=runlog, plan_s=plan_s, thesis=thesis, name=name))
