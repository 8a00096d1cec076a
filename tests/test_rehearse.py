"""roboboat-rehearse: the thesis scenarios through real sitl + autopilot processes over
MAVLink match the in-process reference (rehearsal.offline.run_offline), run
deterministically in lockstep, survive a thruster failure, and a killed autopilot
leaves the simulator's ESCs neutral (docs/rehearsal.md). The full-length thesis runs
are in test_rehearse_thesis.py; the checks here are shortened with --duration."""

from __future__ import annotations

import json
import os
import signal
import time
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest

from gcs_scripts.connection import M
from rehearsal.metrics import without_wall_clock
from rehearsal.mission import load_mission, sitl_args
from rehearsal.offline import run_offline
from rehearsal.processes import ProcessGroup
from rehearsal.rehearse import rehearse
from rehearsal.runlog import RunLog
from rehearsal.scenario import ScenarioError, load_scenario
from rehearsal.stack import connect_gcs, start_stack
from tests.mavlink_vehicle_stub import REPO
from tests.rehearse_checks import THESIS, assert_figures, assert_matches_offline

pytestmark = pytest.mark.process  # starts processes (tests/conftest.py)

SHORT_S = 10.0
def test_mavlink_path_matches_offline_with_the_same_loop(tmp_path):
    """sim 7 (start 0.27 m off the circle) with the disturbance observer off on both
    sides: what the autopilot implements today, so the link itself is what is tested."""
    text = (THESIS / "sim7.toml").read_text().replace(
        'track = "../tracks/', f'track = "{REPO}/missions/tracks/').replace(
        "disturbance_observer = true", "disturbance_observer = false")
    scenario = tmp_path / "sim7_nodob.toml"
    scenario.write_text(text)
    res = rehearse(scenario, tmp_path / "out", duration_s=SHORT_S, figures=False)
    ref = run_offline(load_scenario(scenario), duration_s=SHORT_S).metrics
    assert_matches_offline(res.metrics, ref)
    assert res.metrics["e_xy_m"]["mean"] == pytest.approx(ref["e_xy_m"]["mean"], abs=1e-4)
    for name in ("metrics.json", "log.csv", "events.json", "report.md"):
        assert (tmp_path / "out" / name).is_file()
    assert res.exit_codes == {"roboboat-sitl": 0, "roboboat-autopilot": 0}
    assert res.metrics["vessel_profile"] == "thesis"  # what the sitl says it ran


def test_two_lockstep_runs_with_one_seed_are_identical(tmp_path):
    a = rehearse(THESIS / "sim3.toml", tmp_path / "a", duration_s=5.0, seed=11, figures=False)
    b = rehearse(THESIS / "sim3.toml", tmp_path / "b", duration_s=5.0, seed=11, figures=False)
    assert without_wall_clock(a.metrics) == without_wall_clock(b.metrics)
    la, lb = RunLog.load_csv(str(tmp_path / "a" / "log.csv")), RunLog.load_csv(
        str(tmp_path / "b" / "log.csv"))
    assert la.n == lb.n == 500
    np.testing.assert_array_equal(la.data[:la.n], lb.data[:lb.n])


def _log_time(line: str) -> float:
    return datetime.strptime(line[:23], "%Y-%m-%d %H:%M:%S,%f").timestamp()


def test_killed_autopilot_leaves_the_sitl_esc_neutral(tmp_path):
    """peer timeout 1.0 s wall; then PWM neutral at once and the sitl free-runs."""
    mission = load_mission(THESIS / "sim1.toml")
    with ProcessGroup() as group:
        stack = start_stack(group, tmp_path, sitl_args(mission, 1, None), realtime=False,
                            speed=1.0)
        link = connect_gcs(stack)
        from gcs_scripts.track_files import track_text_for

        link.ftp_put(track_text_for(mission.path).encode(), "/tracks/active.toml")
        link.set_mode("AUTO")
        assert link.wait_ready_to_arm(20)
        link.arm(True)
        assert link.recv("LOCAL_POSITION_NED", 20, lambda m: m.time_boot_ms > 3000)
        link.close()
        os.kill(stack.autopilot.pid, signal.SIGKILL)
        t_kill = time.time()
        stack.autopilot.wait(5)
        sitl_log = tmp_path / "sitl" / "sitl.log"
        gone = None
        deadline = time.monotonic() + 5
        while gone is None and time.monotonic() < deadline:
            gone = next((ln for ln in sitl_log.read_text().splitlines()
                         if "STATUS peer gone" in ln), None)
            time.sleep(0.02)
        assert gone is not None, "the sitl never noticed the autopilot was gone"
        noticed_s = _log_time(gone) - t_kill
        assert noticed_s <= 1.0 + 0.3, f"noticed {noticed_s:.2f} s after the kill"
        time.sleep(1.0)  # free-running in real time meanwhile
        assert stack.sitl.running()
        stack.sitl.stop()
    events = json.loads((tmp_path / "sitl" / "events.json").read_text())
    t_gone = next(e["t_s"] for e in events if e["kind"] == "peer_gone")
    truth = np.loadtxt(tmp_path / "sitl" / "truth.csv", delimiter=",", skiprows=1)
    t, pwm = truth[:, 0], truth[:, 15:19]
    assert np.any(np.abs(pwm[t < t_gone] - 1500) > 5), "it was driving before the kill"
    after = t >= t_gone + 0.5
    assert after.sum() >= 40, "free-running: sim time goes on in real time"
    assert np.all(pwm[after] == 1500.0), "ESC PWM neutral within 0.5 s of noticing"
    assert M.MAV_TYPE_SURFACE_BOAT == 11


@pytest.mark.parametrize(("name", "sensors"), [("lake_square.plan", "rtk"),
                                              ("lake_square.waypoints", None)])
def test_ground_station_mission_files_rehearse_to_completion_in_wind_and_current(
        name, sensors, tmp_path):
    """A QGroundControl .plan and a QGC WPL file from missions/examples fly end to end with
    current, wind and the 15 N disturbance set on the simulator's command line, on the
    EKF: with RTK fixes within 10 cm; with the default standard GNSS within the
    receiver's own 95 % error radius."""
    path = Path(__file__).resolve().parents[1] / "missions" / "examples" / name
    res = rehearse(path, tmp_path / "out", figures=False, sensors=sensors,
                   extra_sitl_args=["--current", "0.2,45", "--wind", "3,30",
                                    "--disturbance", "15"])
    assert res.monitor.completed
    assert res.monitor.reached == [2, 3, 4, 5]  # every navigation item, in order
    m = res.metrics
    assert m["feedback"] == "ekf" and m["sensors"] == (sensors or "gnss")
    if sensors == "rtk":
        assert m["e_xy_m"]["max"] < 0.10  # the square is easy: feedforward + observer
    else:
        assert m["e_xy_m"]["mean"] < m["gps_budget_r95_m"]
        assert m["estimate_error_m"]["p95"] < m["gps_budget_r95_m"]
    assert m["sim_time_s"] > 80.0  # 80 m at 0.8 m/s with stops at the corners
    assert m["vessel_profile"] == "realistic"  # a waypoint file: the default hull
    assert (tmp_path / "out" / "metrics.json").exists()


def test_a_waypoint_mission_flies_the_damped_hull_and_the_thesis_hull_would_capsize(
        tmp_path):
    """Only thesis scenarios fly the thesis's hull (no roll or pitch damping): a
    ground-station mission gets the vessel file's default, `realistic`, and completes
    upright; the same mission on the thesis hull rings its roll up until it capsizes
    (docs/rehearsal.md#split)."""
    square = REPO / "missions" / "examples" / "lake_square.plan"
    assert "--profile" not in sitl_args(load_mission(square), 0, None)
    assert sitl_args(load_mission(THESIS / "sim3.toml"), 0, None)[2:4] == ["--profile",
                                                                          "thesis"]
    squall = REPO / "missions" / "incidents" / "squall.toml"  # [vessel] profile = realistic
    assert sitl_args(load_mission(squall), 0, None)[2:4] == ["--profile", "realistic"]
    bad = tmp_path / "bad.toml"
    bad.write_text(squall.read_text().replace('profile = "realistic"', 'profile = "damped"')
                   .replace('track = "../', f'track = "{REPO}/missions/'))
    with pytest.raises(ScenarioError, match=r"vessel\.profile.*'damped'"):
        load_scenario(bad)
    res = rehearse(square, tmp_path / "default", figures=False, sensors="rtk")
    m = res.metrics
    assert res.monitor.completed and not m["capsized"]
    assert m["vessel_profile"] == "realistic"
    assert m["fit_box_excursions"] <= 5  # roll and pitch stay within the fitted +-5 deg
    assert m["e_xy_m"]["max"] < 0.10
    thesis = rehearse(square, tmp_path / "thesis", figures=False, sensors="rtk",
                      duration_s=25.0, extra_sitl_args=["--profile", "thesis"])
    assert thesis.metrics["vessel_profile"] == "thesis" and thesis.metrics["capsized"]


def test_bare_track_file_in_real_time_at_speed_2_with_figures(tmp_path):
    """A track file (no scenario around it) rehearsed with --realtime --speed 2: the sitl
    paces itself to 2x the wall clock, the track is flown on the EKF with RTK fixes, the
    offline runner's figures are written, the report states how late the answers came.

    Speed 2, not more: the autopilot's step on the EKF costs ~0.9 ms, so 5x needs about
    half a core; with the other CI worker's lockstep pair taking both cores its answers
    fell 200 ms (sim) behind at p99 and the boat lost the line (0.17-3.7 m), as a real
    boat would with that delay. The report warns of it (test_report.py)."""
    track = REPO / "missions" / "tracks" / "track5_line.toml"
    res = rehearse(track, tmp_path / "rt", realtime=True, speed=2.0, duration_s=10.0,
                   sensors="rtk")
    m = res.metrics
    assert m["sim_time_s"] == pytest.approx(10.0, abs=0.011)
    summary = json.loads((tmp_path / "rt" / "logs" / "sitl" / "sitl_summary.json").read_text())
    assert summary["mode"] == "realtime"
    assert summary["sim_time_s"] / summary["wall_time_s"] == pytest.approx(2.0, rel=0.05)
    # the plan's own figure (arming to the end seen over MAVLink) includes the link's latency
    assert 1.5 < m["realtime_factor"] <= 2.1
    lag = m["rehearsal"]["answer_lag"]
    assert lag == summary["answer_lag"] and lag["count"] > 500  # 1000 frames, drained in batches
    assert 0.0 <= lag["p50_ms"] <= lag["p99_ms"] <= lag["max_ms"]
    report = (tmp_path / "rt" / "report.md").read_text()
    assert "of sim time after their frame" in report
    assert m["e_xy_m"]["max"] < 0.10
    # a bare track is judged against the envelope too: sim 8's fixed heading crabs the
    # boat sideways at up to 1.06 m/s in the track's last seconds
    f = m["feasibility"]
    assert f["peak_envelope_fraction"] > 1.0 and f["spans_over_100pct_s"][-1][1] == \
        pytest.approx(60.0, abs=0.1)
    assert "Not everywhere: from" in report
    assert res.exit_codes == {"roboboat-sitl": 0, "roboboat-autopilot": 0}
    assert_figures(tmp_path / "rt")
