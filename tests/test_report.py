"""What a report folder tells its user (rehearsal.report_md, rehearsal.report,
rehearsal.report_folder; docs/report.md): the verdict first, the conditions flown, the
incidents with the vehicle's response, failures and fit-box excursions, numbers rounded
for people; figures that shade the infeasible and saturated spans, mark incidents, and
name the thrusters by where they sit. Synthetic runs and events: no process."""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.patches import Rectangle

from autopilot.vehicle.events import HomeSet, StatusText, ThrusterFailed
from links.sim import THRUSTER_POSITIONS
from rehearsal.report import build_figures, saturated_spans
from rehearsal.report_folder import event_rows, vehicle_event_rows, write_folder
from rehearsal.report_md import (
    LAG_WARN_PERIODS,
    conditions_lines,
    incidents_lines,
    length,
    other_events_lines,
    pace_lines,
    percent,
    report_text,
    seconds,
    thruster_lines,
    verdict,
)
from rehearsal.runlog import IDX, RunLog
from sitl.conditions import from_compass_deg, run_conditions
from sitl.environment import Environment, Flow

T_END_S = 20.0
SAT_SPAN_S = (3.0, 4.0)  # the allocation saturates here
INFEASIBLE_SPAN_S = (6.0, 7.5)  # the reference asks for more than the envelope here
WORST_T_S = 7.0  # the error peaks here, at 0.126 m


def synthetic_log() -> RunLog:
    """20 s on a 10 m circle at 100 Hz, counter-clockwise; a 12.6 cm error bump at 7 s."""
    n = round(T_END_S * 100)
    log = RunLog(n)
    for k in range(n):
        t = k / 100
        th = 2 * math.pi * t / T_END_S
        bump = 0.126 * math.exp(-((t - WORST_T_S) / 0.3) ** 2)
        row = log.row()
        row[IDX["t_s"]] = t
        row[IDX["xd_m"]], row[IDX["yd_m"]] = 10 * math.cos(th), 10 * math.sin(th)
        row[IDX["x_m"]], row[IDX["y_m"]] = (10 + bump) * math.cos(th), (10 + bump) * math.sin(th)
        row[IDX["psi_rad"]] = row[IDX["psid_rad"]] = th + math.pi / 2
        row[IDX["vx_mps"]], row[IDX["vy_mps"]] = -math.sin(th), math.cos(th)
        row[IDX["f1_n"]:IDX["f4_n"] + 1] = (10.0, -10.0, 5.0, -5.0)
        row[IDX["f_max_n"]], row[IDX["f_min_n"]] = 40.0, -30.0
        row[IDX["saturated"]] = float(SAT_SPAN_S[0] <= t <= SAT_SPAN_S[1])
        row[IDX["fdx_n"]] = row[IDX["fdy_n"]] = 0.0
        row[IDX["voltage_v"]], row[IDX["current_a"]] = 13.0, 5.0
        row[IDX["tau_x_n"]] = row[IDX["tau_y_n"]] = row[IDX["tau_n_nm"]] = 0.0
    return log


def metrics(**extra) -> dict:
    m = {"sim_time_s": T_END_S, "wall_time_s": 1.0, "realtime_factor": 20.0, "seed": 3,
         "actuators": "T200", "e_xy_m": {"mean": 0.0081, "max": 0.1256, "min": 0.0,
                                         "rmse": 0.022},
         "e_psi_deg": {"mean": 0.103, "max": 0.5}, "thrust_saturated_fraction": 0.0568,
         "energy_wh": 10.62, "feedback": "truth", "fit_box_excursions": 0, "capsized": False,
         "failed_thrusters_detected": []}
    return m | extra


EVENTS = [
    {"t_s": 0.0, "kind": "first_actuator", "detail": "pwm 1329/1331/1647/1649"},
    {"t_s": 5.0, "kind": "incident", "what": "SIM_WIND_SPD = 8", "detail": "squall for 30 s"},
    {"t_s": 5.0, "kind": "statustext", "detail": "Wind rising"},
    {"t_s": 12.25, "kind": "failsafe", "type": "GCS", "active": True, "action": "RTL"},
    {"t_s": 12.3, "kind": "statustext", "detail": "Failsafe GCS: RTL"},
    {"t_s": 15.0, "kind": "failsafe", "type": "GCS", "active": False, "action": "none",
     "mode": 11},
    {"t_s": 2.0, "kind": "thruster_failed", "thruster": 2, "pwm_us": 1650.0,
     "current_a": 0.0},
    {"t_s": 9.0, "kind": "battery_sag", "volts": 11.2, "detail": "cell 3 low"},
]


# ------------------------------------------------------------------------ verdict


def test_verdict_of_a_complete_run_is_the_first_line_with_its_duration():
    text = report_text(title="sim3 (T200)", description="lemniscate", metrics=metrics(),
                       events=[], runlog=synthetic_log(), plan_s=T_END_S, thesis=None,
                       name="sim3")
    first = text.splitlines()[0]
    assert first == "# sim3 (T200): Mission complete: the 20.0 s track flown to its end."
    assert "Position error mean 0.8 cm, worst 12.6 cm at t = 7.0 s;" in text
    infeasible = metrics(feasibility={"spans_over_100pct_s": [list(INFEASIBLE_SPAN_S)],
                                      "peak_envelope_fraction": 1.06, "peak_time_s": 6.6})
    text = report_text(title="x", description="", metrics=infeasible, events=[],
                       runlog=synthetic_log(), plan_s=T_END_S, thesis=None, name="x")
    assert ("worst 12.6 cm at t = 7.0 s, in the span 6.0-7.5 s where the reference asks for "
            "more thrust than the thrusters have") in text
    assert "from t = 6.0 s to 7.5 s the reference asks for more thrust" in text
    # worst within the catch-up allowance after a span: said as after it, not in it
    before = metrics(feasibility={"spans_over_100pct_s": [[5.0, 6.6]],
                                  "peak_envelope_fraction": 1.06, "peak_time_s": 6.0})
    text = report_text(title="x", description="", metrics=before, events=[],
                       runlog=synthetic_log(), plan_s=T_END_S, thesis=None, name="x")
    assert "worst 12.6 cm at t = 7.0 s, 0.4 s after the span 5.0-6.6 s where" in text


def test_verdicts_of_failed_runs_say_why():
    fs = [{"t_s": 42.04, "kind": "failsafe", "type": "GCS", "active": True, "action": "RTL"}]
    rehearsal = {"rehearsal": {"mission_complete": False, "items_reached": [1, 2]}}
    assert verdict(metrics(**rehearsal), fs, 60.0) == (
        False, "Mission NOT complete: GCS failsafe at t = 42.0 s; the vehicle switched to RTL.")
    assert verdict(metrics(**rehearsal), [], 60.0) == (
        False, "Mission NOT complete: timed out, the mission had not ended when the run "
               "stopped at t = 20.0 s (items reached: [1, 2]).")
    capsized = [{"t_s": 11.5, "kind": "capsized", "detail": "phi 61 deg"}]
    assert verdict(metrics(), capsized, T_END_S)[1] == (
        "Mission NOT complete: the boat capsized at t = 11.5 s.")
    # the offline runner: complete when the whole reference was flown
    assert verdict(metrics(sim_time_s=12.0), [], T_END_S)[0] is False
    assert verdict(metrics(), [], T_END_S)[0] is True
    # shortened on purpose (--duration) is not a failure
    assert verdict(metrics(sim_time_s=10.0, stop_after_s=10.0), [], T_END_S) == (
        False, "Stopped at t = 10.0 s as asked (--duration): 10.0 s of the 20.0 s track "
               "flown, nothing went wrong.")
    # a passive failsafe ("report only") does not end the mission
    passive = [{"t_s": 3.0, "kind": "failsafe", "type": "battery", "action": "none"}]
    assert verdict(metrics(), passive, T_END_S) == (
        True, "Mission complete: the 20.0 s track flown to its end.")


# ------------------------------------------------------------------------ conditions


def test_conditions_are_said_as_a_sailor_says_them():
    # flows travel toward a direction counter-clockwise from east; said: where from, compass
    assert from_compass_deg(0.0) == 270.0  # flowing east: comes from the west
    assert from_compass_deg(90.0) == 180.0  # flowing north: from the south
    assert from_compass_deg(45.0) == 225.0
    env = Environment(Flow(0.2121, 45.0), Flow(2.7042, 33.7), 15.0, 2.0)
    c = run_conditions(env, supply_v=13.0, vessel_profile="thesis", sensors=None, seed=3,
                       faults=[(1, "dead", None, 0.5)])
    text = conditions_lines(c, {"feedback": "truth"})
    assert "- current: 0.21 m/s from 225 deg (compass; setting toward 45 deg)" in text
    assert "- wind: 2.70 m/s from 236 deg" in text
    assert "- random disturbance: up to 15 N, a new value every 2.0 s (seed 3)" in text
    assert "- supply: fixed 13.0 V" in text
    assert "- fault: thruster 1 (fore-starboard) dead from t = 0.5 s" in text
    calm = run_conditions(Environment(), supply_v=None, vessel_profile="realistic",
                          sensors="gnss", seed=0)
    text = conditions_lines(calm, {"feedback": "ekf", "sensors": "gnss"})
    assert "- current: none" in text and "- wind: none" in text
    assert "- supply: the simulated battery" in text
    assert "- feedback: the EKF on the `gnss` sensors" in text
    assert "incidents below changed" not in text
    text = conditions_lines(calm, {"feedback": "ekf", "incidents": [{"phase": "started"}]})
    assert "- these are the conditions at the start: the incidents below changed" in text


def test_numbers_are_rounded_for_people():
    assert length(0.12556) == "12.6 cm" and length(0.0081) == "0.8 cm"
    assert length(3.456) == "3.46 m" and length(12.34) == "12.3 m"
    assert seconds(136.337) == "136.3 s" and seconds(1234.5) == "1234 s"
    assert percent(1.0627) == "106 %" and percent(0.0568) == "5.7 %"


# ------------------------------------------------------------------------ events


def test_incidents_and_failsafes_are_listed_with_the_vehicles_response():
    events = sorted(EVENTS, key=lambda e: e["t_s"])
    text = incidents_lines(events)
    rows = [r for r in text.splitlines() if r.startswith("| ") and not r.startswith("| t ")]
    assert rows == [
        "| 5.0 s | incident: SIM_WIND_SPD = 8 (squall for 30 s) | t = 5.0 s: Wind rising; "
        "t = 12.2 s: GCS failsafe, RTL; t = 12.3 s: Failsafe GCS: RTL |",
        "| 12.2 s | GCS failsafe | RTL |",
        "| 15.0 s | GCS failsafe cleared | stays in RTL |",
    ]
    no_mode = [{"t_s": 1.0, "kind": "failsafe", "type": "fence", "active": False}]
    assert "| 1.0 s | fence failsafe cleared | stays in its mode |" in incidents_lines(no_mode)
    assert "None." in incidents_lines([])
    fault = [{"t_s": 0.0, "kind": "fault", "detail": "thruster 1 dead", "thruster": 1},
             {"t_s": 0.5, "kind": "thruster_failed", "thruster": 1}]
    assert ("| 0.0 s | fault: thruster 1 dead | t = 0.5 s: thruster 1 (fore-starboard) "
            "failed |") in incidents_lines(fault)


def test_thruster_failures_name_where_the_thruster_sits():
    text = thruster_lines(EVENTS, metrics(failed_thrusters_detected=[2]))
    assert ("- thruster 2 (fore-port) at t = 2.0 s: commanded 1650 us but drew 0.00 A; "
            "flown on the other three") in text
    assert THRUSTER_POSITIONS == ("fore-starboard", "fore-port", "aft-starboard", "aft-port")


def test_an_unknown_event_kind_is_listed_with_all_its_fields():
    text = other_events_lines(EVENTS)
    assert "| 9.0 s | battery_sag | volts 11.2, cell 3 low |" in text
    assert "first_actuator" not in text  # bookkeeping, not news
    assert "- 12.3 s: Failsafe GCS: RTL" in text


def test_fit_box_excursions_are_summed_into_spans():
    events = [{"t_s": 87.48, "kind": "left_fit_box", "detail": "phi=-5.1 deg"},
              {"t_s": 87.56, "kind": "back_in_fit_box", "detail": ""},
              {"t_s": 88.94, "kind": "left_fit_box", "detail": "phi=-5.0 deg"},
              {"t_s": 89.14, "kind": "back_in_fit_box", "detail": ""}]
    text = report_text(title="x", description="", metrics=metrics(fit_box_excursions=2),
                       events=events, runlog=None, plan_s=None, thesis=None, name="x")
    assert ("2 excursion(s), 0.3 s in all, between t = 87.5 s and t = 89.1 s" in text)
    assert "First: phi=-5.1 deg." in text


def test_event_rows_keep_every_field_sorted_by_time():
    vehicle = vehicle_event_rows([StatusText(0.1, 6, "x"), HomeSet(0.0, 46.0, 6.0, 0.0),
                                  ThrusterFailed(0.52, 1, 1650.0, 0.01)])
    assert vehicle == [{"kind": "thruster_failed", "t_s": 0.52, "thruster": 1,
                        "pwm_us": 1650.0, "current_a": 0.01}]
    rows = event_rows([{"t_s": 3.0, "kind": "fault", "detail": "1 dead", "thruster": 1}],
                      vehicle, statustext=[(0.6, "thruster 1 failed")])
    assert [r["t_s"] for r in rows] == [0.52, 0.6, 3.0]
    assert rows[2] == {"t_s": 3.0, "kind": "fault", "detail": "1 dead", "thruster": 1}


def test_retime_section_says_what_it_cost_and_gained():
    r = {"original_duration_s": 135.0, "duration_s": 136.337, "duration_increase_pct": 0.99,
         "min_s": 0.8852, "original_peak_envelope_fraction": 1.0627,
         "peak_envelope_fraction": 0.8606,
         "as_given": {"e_xy_m": {"mean": 0.00809, "max": 0.1256}}}
    m = metrics(retimed=r, e_xy_m={"mean": 0.0034, "max": 0.0086, "min": 0.0, "rmse": 0.004})
    text = report_text(title="x", description="", metrics=m, events=[], runlog=None,
                       plan_s=136.337, thesis=None, name="x")
    assert ("136.3 s instead of 135.0 s, 1.3 s longer (1.0 %); its thrust demand peaks at "
            "86 % of the envelope instead of 106 %") in text
    assert "worst position error 12.6 cm -> 0.9 cm, mean 0.8 cm -> 0.3 cm" in text


# ------------------------------------------------------------------------ figures


@pytest.fixture
def figures():
    events = sorted(EVENTS, key=lambda e: e["t_s"])
    figs = build_figures(synthetic_log(), "synthetic", [INFEASIBLE_SPAN_S], events)
    yield figs
    for f in figs.values():
        plt.close(f)


def _spans(ax, gid: str) -> list[tuple[float, float]]:
    out = []
    for p in ax.patches:
        if isinstance(p, Rectangle) and p.get_gid() == gid:
            # axvspan: a rectangle in (data x, axes y) coordinates
            x0, x1 = p.get_x(), p.get_x() + p.get_width()
            out.append((round(x0, 2), round(x1, 2)))
    return out


def test_time_figures_shade_infeasible_and_saturated_spans_and_mark_events(figures):
    assert saturated_spans(np.arange(10) * 0.1, np.array([0, 1, 1, 0, 1, 0, 0, 0, 1, 1])
                           ) == [(0.1, 0.4), (0.8, 0.9)]  # the 0.1 s gap is bridged
    for name in ("e_xy.png", "e_psi.png", "heading.png", "thrusts.png"):
        ax = figures[name].axes[0]
        assert _spans(ax, "infeasible") == [INFEASIBLE_SPAN_S], name
        assert _spans(ax, "saturated") == [SAT_SPAN_S], name
        marks = {(ln.get_gid(), round(ln.get_xdata()[0], 2)) for ln in ax.lines
                 if (ln.get_gid() or "").startswith("event:")}
        assert marks == {("event:thruster_failed", 2.0), ("event:incident", 5.0),
                         ("event:failsafe", 12.25), ("event:failsafe", 15.0)}, name
    labels = [t.get_text() for t in figures["e_xy.png"].axes[0].get_legend().get_texts()]
    assert {"reference infeasible", "thrust saturated", "thruster 2 failed",
            "incident: SIM_WIND_SPD = 8", "failsafe GCS RTL"} <= set(labels)


def test_thrust_legend_says_where_each_thruster_sits_and_no_thesis_notation(figures):
    labels = [t.get_text() for t in figures["thrusts.png"].axes[0].get_legend().get_texts()]
    assert labels[:4] == ["1 fore-starboard", "2 fore-port", "3 aft-starboard", "4 aft-port"]
    for fig in figures.values():
        for ax in fig.axes:
            legend = ax.get_legend()
            for text in (legend.get_texts() if legend else []):
                for notation in ("Ft", "F_dist", "psi_d", "n1", "n2", "ψ"):
                    assert notation not in text.get_text(), (text.get_text(), notation)


def test_path_figure_shows_direction_end_and_worst_point(figures):
    ax = figures["path.png"].axes[0]
    log = synthetic_log()
    x, y = log.col("x_m"), log.col("y_m")
    arrows = [a for a in ax.texts if a.get_gid() == "direction"]
    assert len(arrows) >= 4
    for a in arrows:  # each arrow points the way the boat went (counter-clockwise)
        (x1, y1), (x0, y0) = a.xy, a.xyann
        k = int(np.argmin(np.hypot(x - x0, y - y0)))
        assert (x1 - x0) * log.col("vx_mps")[k] + (y1 - y0) * log.col("vy_mps")[k] > 0
    end = next(ln for ln in ax.lines if ln.get_gid() == "end")
    assert (end.get_xdata()[0], end.get_ydata()[0]) == (x[-1], y[-1])
    worst = next(ln for ln in ax.lines if ln.get_gid() == "worst")
    k = round(WORST_T_S * 100)
    assert (worst.get_xdata()[0], worst.get_ydata()[0]) == (x[k], y[k])
    assert worst.get_label() == "worst: 12.6 cm at t = 7 s"


def test_report_folder_holds_every_file(tmp_path):
    events = sorted(EVENTS, key=lambda e: e["t_s"])
    write_folder(tmp_path, name="x", title="x (T200)", description="", metrics=metrics(),
                 runlog=synthetic_log(), events=events, plan_s=T_END_S, thesis=None,
                 feasibility=None, figures=True)
    for name in ("metrics.json", "log.csv", "events.json", "report.md", "path.png",
                 "e_xy.png", "thrusts.png"):
        assert (tmp_path / name).is_file(), name
    assert (tmp_path / "report.md").read_text().startswith("# x (T200): Mission complete")


def test_the_estimate_figure_follows_the_feedback_flown_not_a_stray_fix_in_the_log():
    """A truth-feedback rehearsal's log can hold one frame of EKF output (the frame before
    AHRS_EKF_TYPE reached the vehicle): the metrics' feedback decides, not that row."""
    log = synthetic_log()
    log.data[: log.n, IDX["gps_x_m"]] = np.nan
    log.data[0, IDX["gps_x_m"]] = log.data[0, IDX["gps_y_m"]] = 0.0
    for on_estimate, expected in ((False, False), (True, True), (None, True)):
        figs = build_figures(log, "one stray fix", on_estimate=on_estimate)
        assert ("estimate.png" in figs) is expected, on_estimate
        for f in figs.values():
            plt.close(f)


def test_an_offline_failsafe_is_logged_under_the_kind_the_autopilot_uses():
    """The offline runner's FailsafeChanged rows are kind "failsafe", as events.jsonl has
    them, so its report lists them with the failsafes and the verdict sees them."""
    from autopilot.vehicle.events import FailsafeChanged

    rows = vehicle_event_rows([FailsafeChanged(3.0, "gcs", True, "RTL", 11)])
    assert rows == [{"kind": "failsafe", "t_s": 3.0, "type": "gcs", "active": True,
                     "action": "RTL", "mode": 11}]
    assert "| 3.0 s | gcs failsafe | RTL |" in incidents_lines(rows)


def test_real_time_answer_lag_is_reported_and_a_machine_that_fell_behind_is_named():
    """The warning is drawn at LAG_WARN_PERIODS control periods of p99 lag (10 ms each at
    100 Hz): below it the sentence only states the lag, above it names the cause."""
    def m(p99_ms):
        return {"rehearsal": {"mode": "realtime", "speed": 5.0, "answer_lag": {
            "count": 900, "p50_ms": 0.0, "p99_ms": p99_ms, "max_ms": 250.0}}}
    kept = pace_lines(m(10.0 * LAG_WARN_PERIODS - 5.0))
    assert "0 ms (median) / 25 ms (p99) / 250 ms (max)" in kept
    assert "did not keep up" not in kept
    late = pace_lines(m(200.0))
    assert "did not keep up with --speed 5" in late and "lockstep" in late
    assert pace_lines({"rehearsal": {"mode": "lockstep", "speed": None}}) == ""
