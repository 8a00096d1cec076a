"""report.md: what a run tells its user, in the order they ask (docs/report.md).

The verdict first (did the mission complete, and if not why), then the conditions
flown, what went wrong and what the vehicle did, then the tracking numbers with the
spans where the reference asks for more thrust than exists. Numbers are rounded for
people here; metrics.json keeps them whole. Events are rows of events.json
({t_s, kind, detail, ...}); a kind this module does not know is still listed, with
all its fields, so a new event source shows up without a change here.
"""

from __future__ import annotations

import numpy as np

from links.gcs import Mode
from links.sim import THRUSTER_POSITIONS
from rehearsal.incident_report import incident_lines
from rehearsal.merge import CONTROL_HZ
from rehearsal.metrics import tracking_errors
from rehearsal.report import navigation_lines, row_table
from rehearsal.runlog import RunLog

#: A failsafe action that does not take the vehicle off its mission.
_PASSIVE_ACTIONS = frozenset({"", "none", "nothing", "report", "0", "warn"})
#: How long after an incident the vehicle's messages count as its response [s].
RESPONSE_WINDOW_S = 10.0
#: Kinds with a section of their own; everything else goes to "Other events".
_SECTIONED = frozenset({"failsafe", "incident", "fault", "thruster_failed", "left_fit_box",
                        "back_in_fit_box", "capsized", "nonfinite", "statustext"})
#: Real time: answers later than this many control periods (p99) mean the machine did
#: not keep the pace, so the controller flew with delay a real boat would not have.
LAG_WARN_PERIODS = 3
#: Bookkeeping kinds of the sitl that tell a user nothing (docs/report.md#events).
_QUIET = frozenset({"first_actuator", "stop"})


# ------------------------------------------------------------------------ rounding


def seconds(t: float) -> str:
    """A duration for people: to 0.1 s below 1000 s, whole seconds above."""
    return f"{t:.1f} s" if abs(t) < 1000 else f"{t:.0f} s"


def at(t: float) -> str:
    """An instant for people: to 0.1 s (spans and events are read against the figures)."""
    return f"t = {t:.1f} s"


def length(m: float) -> str:
    """A distance for people: cm to one decimal below 1 m, else m."""
    if abs(m) < 1.0:
        return f"{m * 100:.1f} cm"
    return f"{m:.2f} m" if abs(m) < 10 else f"{m:.1f} m"


def percent(fraction: float) -> str:
    p = fraction * 100
    return f"{p:.1f} %" if abs(p) < 10 else f"{p:.0f} %"


def thruster_name(k: int) -> str:
    """'thruster 1 (fore-starboard)' for thruster k in 1..4."""
    where = THRUSTER_POSITIONS[k - 1] if 1 <= k <= len(THRUSTER_POSITIONS) else "?"
    return f"thruster {k} ({where})"


# ------------------------------------------------------------------------ verdict


def _active_failsafes(events: list[dict]) -> list[dict]:
    return [e for e in events if e.get("kind") == "failsafe" and e.get("active", True)
            and str(e.get("action", "")).strip().lower() not in _PASSIVE_ACTIONS]


def verdict(metrics: dict, events: list[dict], plan_s: float | None) -> tuple[bool, str]:
    """(complete, the sentence that says so and why): report.md's first line.

    A rehearsal knows from the ground station whether the mission completed; the offline
    runner from having flown the whole reference without capsizing."""
    t_end = float(metrics.get("sim_time_s", 0.0))
    capsize = [e for e in events if e.get("kind") in ("capsized", "nonfinite")]
    failsafes = _active_failsafes(events)
    rehearsal = metrics.get("rehearsal") or {}
    if "mission_complete" in rehearsal:
        complete = bool(rehearsal["mission_complete"])
    else:
        complete = plan_s is None or t_end >= plan_s - 0.011
    complete = complete and not capsize and not metrics.get("capsized")
    stop = metrics.get("stop_after_s")
    shortened = (stop is not None and plan_s is not None and stop < plan_s - 0.011
                 and t_end >= stop - 0.011)
    if shortened and not complete and not capsize and not metrics.get("capsized") \
            and not failsafes:
        return False, (f"Stopped at {at(t_end)} as asked (--duration): {seconds(t_end)} of "
                       f"the {seconds(plan_s)} track flown, nothing went wrong.")
    if complete:
        text = (f"Mission complete: the {seconds(plan_s)} track flown to its end"
                if plan_s is not None else f"Mission complete in {seconds(t_end)}")
        if failsafes:
            text += f", after {len(failsafes)} failsafe(s)"
        return True, text + "."
    if capsize or metrics.get("capsized"):
        t = capsize[0]["t_s"] if capsize else t_end
        return False, f"Mission NOT complete: the boat capsized at {at(t)}."
    if failsafes:
        f = failsafes[0]
        return False, (f"Mission NOT complete: {f.get('type', 'a')} failsafe at {at(f['t_s'])}; "
                       f"the vehicle switched to {f.get('action')}.")
    reached = rehearsal.get("items_reached")
    more = f" (items reached: {reached})" if reached else ""
    return False, (f"Mission NOT complete: timed out, the mission had not ended when the run "
                   f"stopped at {at(t_end)}{more}.")


#: An error peak this long after an infeasible span still belongs to it [s] (the loop
#: needs a moment to catch up once the thrust is back).
CATCH_UP_S = 2.0


def tracking_sentence(metrics: dict, runlog: RunLog | None) -> str:
    """Mean and worst position error, when the worst happened, and whether it happened
    where the reference asks for more thrust than there is."""
    e = metrics["e_xy_m"]
    text = f"Position error mean {length(e['mean'])}, worst {length(e['max'])}"
    if runlog is not None and runlog.n:
        e_xy, _ = tracking_errors(runlog)
        t_worst = float(runlog.col("t_s")[int(np.argmax(e_xy))])
        text += f" at {at(t_worst)}"
        spans = (metrics.get("feasibility") or {}).get("spans_over_100pct_s") or []
        inside = [(a, b) for a, b in spans if a <= t_worst <= b + CATCH_UP_S]
        if inside:
            a, b = inside[0]
            where = ("in" if t_worst <= b else f"{t_worst - b:.1f} s after")
            text += (f", {where} the span {a:.1f}-{b:.1f} s where the reference asks for "
                     "more thrust than the thrusters have")
    return text + f"; heading error mean {metrics['e_psi_deg']['mean']:.1f} deg."


# ------------------------------------------------------------------------ conditions


def _flow(name: str, flow: dict | None) -> str:
    if not flow or not flow.get("speed_mps"):
        return f"- {name}: none"
    text = (f"- {name}: {flow['speed_mps']:.2f} m/s from {flow['from_deg']:.0f} deg "
            f"(compass; setting toward {(flow['from_deg'] + 180) % 360:.0f} deg)")
    if flow.get("speed_amplitude_mps") or flow.get("direction_amplitude_deg"):
        text += (f", varying by {flow.get('speed_amplitude_mps', 0):.2f} m/s and "
                 f"{flow.get('direction_amplitude_deg', 0):.0f} deg over "
                 f"{seconds(flow.get('period_s', 0))}")
    return text


def conditions_lines(c: dict | None, metrics: dict) -> str:
    """The conditions flown, as the simulator ran them (sitl.conditions)."""
    if not c:
        return "## Conditions flown\n\nNot recorded (the simulator wrote no conditions).\n"
    d = c.get("disturbance") or {}
    lines = ["## Conditions flown", "", _flow("current", c.get("current")),
             _flow("wind", c.get("wind"))]
    if d.get("magnitude_n"):
        lines.append(f"- random disturbance: up to {d['magnitude_n']:.0f} N, a new value "
                     f"every {seconds(d.get('hold_s', 0))} (seed {c.get('seed')})")
    else:
        lines.append("- random disturbance: none")
    supply = c.get("supply_v")
    lines.append(f"- supply: fixed {supply:.1f} V" if supply is not None
                 else "- supply: the simulated battery")
    lines.append(f"- vessel: {c.get('vessel_profile')} profile")
    if metrics.get("feedback") == "ekf":
        lines.append(f"- feedback: the EKF on the `{metrics.get('sensors')}` sensors")
    else:
        lines.append("- feedback: the simulator's truth (no sensor noise)")
    for f in c.get("thruster_faults") or []:
        value = f"{f['value']:g} " if f.get("value") is not None else ""
        lines.append(f"- fault: {thruster_name(f['thruster'])} {f['mode']} {value}"
                     f"from {at(f['at_s'])}")
    if metrics.get("incidents"):
        lines.append("- these are the conditions at the start: the incidents below changed "
                     "some of them during the run")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------ events


def _fields(e: dict, skip: tuple[str, ...] = ("t_s", "kind")) -> str:
    return ", ".join(f"{k} {v}" if k != "detail" else str(v)
                     for k, v in e.items() if k not in skip and v not in (None, ""))


def _said_after(events: list[dict], t: float, exclude: dict) -> str:
    """What the vehicle said or did within RESPONSE_WINDOW_S after t (its response)."""
    said = [e for e in events if e is not exclude and e.get("kind") in (
        "statustext", "failsafe", "thruster_failed")
        and t <= e.get("t_s", -1) <= t + RESPONSE_WINDOW_S]
    if not said:
        return f"nothing within {seconds(RESPONSE_WINDOW_S)}"
    return "; ".join(f"{at(e['t_s'])}: {_event_phrase(e)}" for e in said[:3])


def _event_phrase(e: dict) -> str:
    """One event in words: a message as sent, a failsafe and its action, a failure."""
    if e["kind"] == "statustext":
        return str(e.get("detail", ""))
    if e["kind"] == "failsafe":
        state = "failsafe" if e.get("active", True) else "failsafe cleared"
        return f"{e.get('type', '?')} {state}, {e.get('action')}"
    if e["kind"] == "thruster_failed":
        return f"{thruster_name(int(e.get('thruster', 0)))} failed"
    return f"{e['kind']} {_fields(e)}"


def _mode_name(mode: object) -> str:
    try:
        return Mode(int(mode)).name
    except (TypeError, ValueError):
        return "its mode"


def _incident_what(e: dict) -> str:
    """An incident in words: its name, and its detail unless the name already says it."""
    what, detail = str(e.get("what", "")).strip(), str(e.get("detail", "")).strip()
    phase = " ends" if e.get("phase") == "restored" else ""
    if detail and what not in detail:
        return f"incident: {what}{phase} ({detail})"
    return f"incident: {detail or what}{phase if not detail else ''}"


#: The note under the table when a GCS silence was played faster than real time.
GCS_CLOCK_NOTE = (
    "GCS silences and the GCS failsafe run on the wall clock, as a ground station's "
    "heartbeats do (docs/failsafes.md#gcs): at {factor:.0f}x real time one wall second "
    "is about {factor:.0f} s of the boat's time, so the failsafe comes later in these "
    "times than on the water. `--realtime` plays it at the field's pace.")


def incidents_lines(events: list[dict], realtime_factor: float = 1.0) -> str:
    """Incidents (scripted or injected), the simulator's scheduled faults, and failsafes,
    each with the vehicle's response."""
    rows = [e for e in events if e.get("kind") in ("incident", "fault", "failsafe")]
    lines = ["## Incidents and failsafes", ""]
    if not rows:
        return "\n".join([*lines, "None.", ""])
    lines += ["| t | what | the vehicle's response |", "|---|---|---|"]
    for e in rows:
        if e["kind"] == "incident":
            what = _incident_what(e)
            response = _said_after(events, e["t_s"], e)
        elif e["kind"] == "fault":
            what = f"fault: {e.get('detail', '')}".strip()
            response = _said_after(events, e["t_s"], e)
        else:
            state = "failsafe" if e.get("active", True) else "failsafe cleared"
            what = f"{e.get('type', '?')} {state}"
            response = (f"{e.get('action')}" if e.get("active", True)
                        else f"stays in {_mode_name(e.get('mode'))}")
        lines.append(f"| {seconds(e['t_s'])} | {what} | {response} |")
    gcs_silence = any(e["kind"] == "incident" and "GCS" in str(e.get("what", "")) + str(
        e.get("detail", "")) for e in rows)
    if gcs_silence and realtime_factor > 1.5:
        lines += ["", GCS_CLOCK_NOTE.format(factor=realtime_factor)]
    return "\n".join(lines) + "\n"


def thruster_lines(events: list[dict], metrics: dict) -> str:
    failed = [e for e in events if e.get("kind") == "thruster_failed"]
    lines = ["## Thruster failures detected", ""]
    if not failed and not metrics.get("failed_thrusters_detected"):
        return "\n".join([*lines, "None.", ""])
    for e in failed:
        extra = ""
        if e.get("pwm_us") is not None and e.get("current_a") is not None:
            extra = (f": commanded {e['pwm_us']:.0f} us but drew {e['current_a']:.2f} A; "
                     "flown on the other three")
        lines.append(f"- {thruster_name(int(e['thruster']))} at {at(e['t_s'])}{extra}")
    if not failed:
        lines += [f"- {thruster_name(k)}" for k in metrics["failed_thrusters_detected"]]
    return "\n".join(lines) + "\n"


def fit_box_lines(events: list[dict], metrics: dict) -> str:
    """Spans where the hull left the box its roll/heave/pitch model was fitted in."""
    lines = ["## Fitted-box excursions", ""]
    out_t = None
    spans: list[tuple[float, float, str]] = []
    for e in events:
        if e.get("kind") == "left_fit_box" and out_t is None:
            out_t, first = e["t_s"], e.get("detail", "")
        elif e.get("kind") == "back_in_fit_box" and out_t is not None:
            spans.append((out_t, e["t_s"], first))
            out_t = None
    if out_t is not None:
        spans.append((out_t, float(metrics.get("sim_time_s", out_t)), first))
    n = metrics.get("fit_box_excursions") or len(spans)
    if not spans and not n:
        return "\n".join([*lines, "None: the hull stayed inside the fitted model's range.", ""])
    total = sum(b - a for a, b, _ in spans)
    lines.append(f"{n} excursion(s), {seconds(total)} in all, between {at(spans[0][0])} and "
                 f"{at(spans[-1][1])}: the simulated roll, pitch and heave are extrapolated "
                 f"there (docs/model.md). First: {spans[0][2]}." if spans
                 else f"{n} excursion(s).")
    return "\n".join(lines) + "\n"


def other_events_lines(events: list[dict]) -> str:
    """Every other event, whatever its kind, with all its fields; then the messages."""
    rows = [e for e in events if e.get("kind") not in _SECTIONED | _QUIET]
    lines = ["## Other events", ""]
    if rows:
        lines += ["| t | kind | detail |", "|---|---|---|"]
        lines += [f"| {seconds(e.get('t_s', 0.0))} | {e.get('kind')} | {_fields(e)} |"
                  for e in rows]
    else:
        lines.append("None.")
    texts = [e for e in events if e.get("kind") == "statustext"]
    if texts:
        lines += ["", "Messages from the vehicle (STATUSTEXT):", ""]
        lines += [f"- {seconds(e['t_s'])}: {e.get('detail', '')}" for e in texts]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------ feasibility


def feasibility_lines(f: dict | None, metrics: dict) -> str:
    if not f:
        return ""
    spans = f.get("spans_over_100pct_s") or []
    lines = ["## Can the thrusters follow this reference?", ""]
    if not spans:
        lines.append(f"Yes: its thrust demand peaks at {percent(f['peak_envelope_fraction'])} "
                     f"of the envelope (at {at(f['peak_time_s'])}).")
        return "\n".join(lines) + "\n"
    where = ", ".join(f"{at(a)} to {b:.1f} s" for a, b in spans)
    lines.append(f"Not everywhere: from {where} the reference asks for more thrust than the "
                 f"working thrusters have (peak {percent(f['peak_envelope_fraction'])} of the "
                 f"envelope at {at(f['peak_time_s'])}). No gains can follow it there; the "
                 "figures shade these spans. Fly it re-timed (`roboboat-rehearse --retime`: "
                 "the same path, slowed where it is too expensive).")
    return "\n".join(lines) + "\n"


def retime_lines(r: dict | None, metrics: dict) -> str:
    """What re-timing cost (duration) and gained (tracking error), when it was flown."""
    if not r:
        return ""
    extra = r["duration_s"] - r["original_duration_s"]
    if r["duration_s"] == r["original_duration_s"]:
        return ("## Re-timed reference\n\nNothing to re-time: the reference already fits the "
                f"envelope (peak {percent(r['peak_envelope_fraction'])}); flown as given.\n")
    lines = ["## Re-timed reference", "",
             f"Flown on the re-timed reference: {seconds(r['duration_s'])} instead of "
             f"{seconds(r['original_duration_s'])}, {seconds(extra)} longer "
             f"({r['duration_increase_pct']:.1f} %); its thrust demand peaks at "
             f"{percent(r['peak_envelope_fraction'])} of the envelope instead of "
             f"{percent(r['original_peak_envelope_fraction'])} (slowest "
             f"{percent(r['min_s'])} of the original pace)."]
    g = r.get("as_given")
    if g:
        e = metrics["e_xy_m"]
        lines.append(
            f"\nWhat it gains: worst position error {length(g['e_xy_m']['max'])} -> "
            f"{length(e['max'])}, mean {length(g['e_xy_m']['mean'])} -> {length(e['mean'])} "
            f"(the reference as given flown by {g.get('flown_by', 'roboboat-offline')}, "
            f"the same loop in one process).")
    return "\n".join(lines) + "\n"


def pace_lines(metrics: dict) -> str:
    """Real time only: how late the autopilot's answers reached the simulator, in sim
    time (sitl_summary.json answer_lag), and a warning when that is the machine's doing."""
    r = metrics.get("rehearsal") or {}
    lag = r.get("answer_lag")
    if r.get("mode") != "realtime" or not lag or not lag.get("count"):
        return ""
    text = (f"Real time at {r['speed']:g}x: the autopilot's answers reached the simulator "
            f"{lag['p50_ms']:.0f} ms (median) / {lag['p99_ms']:.0f} ms (p99) / "
            f"{lag['max_ms']:.0f} ms (max) of sim time after their frame.")
    period_ms = 1e3 / CONTROL_HZ
    if lag["p99_ms"] > LAG_WARN_PERIODS * period_ms:
        text += (f" That is more than {LAG_WARN_PERIODS} control periods: this machine did not "
                 f"keep up with --speed {r['speed']:g}, so the controller flew with a delay "
                 "the boat does not have and the tracking above is worse than the boat's; "
                 "rehearse in lockstep (the default) or at a lower --speed.")
    return text + "\n"


# ------------------------------------------------------------------------ the file


def report_text(*, title: str, description: str, metrics: dict, events: list[dict],
                runlog: RunLog | None, plan_s: float | None, thesis: dict | None,
                name: str) -> str:
    """The whole report.md."""
    m = metrics
    _, sentence = verdict(m, events, plan_s)
    parts = [f"# {title}: {sentence}\n", f"\n{description}\n" if description else "",
             "\n" + tracking_sentence(m, runlog) + "\n\n",
             conditions_lines(m.get("conditions"), m), "\n",
             incidents_lines(events, float(m.get("realtime_factor") or 1.0)), "\n",
             thruster_lines(events, m), "\n",
             fit_box_lines(events, m), "\n", "## Tracking\n\n", row_table(name, m, thesis),
             f"\n{seconds(m['sim_time_s'])} simulated in {seconds(m['wall_time_s'])} "
             f"({m['realtime_factor']:.0f}x real time); thrust saturated "
             f"{percent(m['thrust_saturated_fraction'])} of the time; energy "
             f"{m['energy_wh']:.1f} Wh.\n", pace_lines(m), navigation_lines(m)]
    feas = feasibility_lines(m.get("feasibility"), m)
    retimed = retime_lines(m.get("retimed"), m)
    parts += ["\n" + feas if feas else "", "\n" + retimed if retimed else "",
              "\n", other_events_lines(events), incident_lines(m)]
    return "".join(parts)
