"""What came of a rehearsal's incidents (docs/injection.md#report): when the sitl applied
each value, the tracking error over each incident and before it, what the vehicle said,
and the report's section."""

from __future__ import annotations

from typing import Any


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


#: How long after an incident its response is looked at, at most [s vehicle time].
OUTCOME_WINDOW_S = 30.0


def with_outcomes(records: list[dict[str, Any]], runlog: Any,
                  statustext: list[tuple[float, str]], plan_end_s: float
                  ) -> list[dict[str, Any]]:
    """Each started incident's `outcome`: the tracking error over its span (to its
    restore, else OUTCOME_WINDOW_S) against the same length before it, and what the
    vehicle said meanwhile (its STATUSTEXTs)."""
    from rehearsal.metrics import tracking_errors

    t = runlog.col("t_s")
    e, _ = tracking_errors(runlog)
    out = []
    for rec in records:
        rec = dict(rec)
        if rec["phase"] == "started" and len(t):
            t0 = rec.get("applied_t_s", rec["t_s"])
            ends = [r.get("applied_t_s", r["t_s"]) for r in records
                    if r["phase"] == "restored" and r["index"] == rec["index"]]
            # to its restore when it has one (a wall-clock GCS silence spans many sim
            # seconds in lockstep), else OUTCOME_WINDOW_S
            t1 = min(min(ends) if ends else t0 + OUTCOME_WINDOW_S, plan_end_s)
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
    lines = ["", "## Incident outcomes", ""]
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


def incident_event_rows(incidents: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The played incidents as events.json rows {t_s, kind "incident", what, phase,
    detail}, at the time the sitl applied them when it did."""
    rows = []
    for rec in incidents:
        detail = rec["detail"]
        if rec.get("applied_t_s") is not None:
            detail += f" (applied by the sitl at t = {rec['applied_t_s']:g} s)"
        if rec.get("refused"):
            detail += f" (refused: {rec['refused']})"
        rows.append({"t_s": rec.get("applied_t_s", rec["t_s"]), "kind": "incident",
                     "what": rec["what"], "phase": rec["phase"], "detail": detail})
    return rows
