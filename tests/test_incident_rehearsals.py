"""The ready incident rehearsals (missions/incidents/, docs/injection.md#ready) flown by
`roboboat-rehearse` in lockstep: each report states what was done when and what the
vehicle did.

Checked on this branch: `squall` and `thruster1_lost`. The other three need the
failsafes (GCS loss, battery, fence with rally points; docs/ardurover.md#failsafes) and
are skipped until the autopilot's parameter table has them; once it does, their outcome
tests below run as they are and are TO BE CHECKED BY THE LEAD after the merge:
    test_gcs_lost_takes_the_failsafe_action_and_keeps_it
    test_battery_sag_returns_the_boat
    test_fence_breach_returns_before_the_margin_to_the_rally_point
Runs are cut (--duration) to what the incident needs, to keep CI short.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from autopilot.core.params import load_param_table
from rehearsal.offline import run_offline
from rehearsal.rehearse import rehearse
from rehearsal.scenario import load_scenario

pytestmark = pytest.mark.process  # starts processes (tests/conftest.py)

REPO = Path(__file__).resolve().parents[1]
INCIDENTS = REPO / "missions" / "incidents"
SIM5 = REPO / "missions" / "thesis" / "sim5.toml"
_TABLE = {s.name: s for s in load_param_table()}
def fly(name: str, tmp_path: Path, duration_s: float | None):
    out = tmp_path / name
    res = rehearse(INCIDENTS / f"{name}.toml", out, duration_s=duration_s, figures=False)
    events = json.loads((out / "events.json").read_text())
    truth = np.genfromtxt(out / "logs" / "sitl" / "truth.csv", delimiter=",", names=True)
    return res, events, truth, (out / "report.md").read_text()


def started(res) -> dict:
    return next(r for r in res.metrics["incidents"] if r["phase"] == "started")


def test_squall_blows_8_mps_for_30_s_and_the_track_is_kept(tmp_path):
    res, events, truth, report = fly("squall", tmp_path, 100.0)
    recs = res.metrics["incidents"]
    assert [r["phase"] for r in recs] == ["started", "restored"]
    t_on, t_off = recs[0]["applied_t_s"], recs[1]["applied_t_s"]
    assert 60.0 <= t_on <= 65.0 and t_off - t_on == pytest.approx(30.0, abs=5.0)
    t = truth["t_s"]
    speed = np.hypot(truth["wind_vx_mps"], truth["wind_vy_mps"])
    assert np.allclose(speed[(t >= t_on) & (t < t_off)], 8.0, atol=1e-6)
    assert np.allclose(speed[(t < t_on) | (t >= t_off)], 2.7042, atol=1e-5)
    # the loop holds against it: compared with the calm run (the same file offline, which
    # plays no incidents: same seed, same hull) the commanded force moves by the squall's
    # push, and the track is kept within 5 cm
    calm = run_offline(load_scenario(REPO / "missions" / "incidents" / "squall.toml"),
                       duration_s=100.0).log
    log = res.log
    n = min(log.n, calm.n)
    tl = log.col("t_s")[:n]
    dtau = np.hypot(log.col("tau_x_n")[:n] - calm.col("tau_x_n")[:n],
                    log.col("tau_y_n")[:n] - calm.col("tau_y_n")[:n])
    assert dtau[tl < t_on].max() < 1e-2
    assert dtau[(tl >= t_on + 3.0) & (tl < t_off)].mean() > 2.0  # [N]
    out = started(res)["outcome"]
    assert out["e_xy_during_m"]["max"] < 0.05
    # the report lists it, events.json has it in time order
    assert "## Incidents" in report and "squall" in report
    inc = [e for e in events if e["kind"] == "incident"]
    assert [e["phase"] for e in inc] == ["started", "restored"] and inc[0]["what"].startswith(
        "squall")


def test_thruster1_lost_on_the_ellipse_is_detected_and_the_track_kept(tmp_path):
    res, _events, truth, report = fly("thruster1_lost", tmp_path, 100.0)
    t_fail = started(res)["applied_t_s"]
    assert 60.0 <= t_fail <= 65.0
    t = truth["t_s"]
    assert np.abs(truth["f1_n"][t >= t_fail + 0.5]).max() < 1e-3
    assert np.abs(truth["f1_n"][(t > 10.0) & (t < t_fail)]).max() > 1.0  # worked before
    m = res.metrics
    assert m["failed_thrusters_detected"] == [1]
    said = started(res)["outcome"]["statustext"]
    assert any("thruster 1" in text for _t, text in said)
    thesis = load_scenario(SIM5).thesis  # the same ellipse with thruster 1 dead
    assert m["e_xy_m"]["mean"] <= 2.0 * thesis["mean_e_xy_m"]
    assert m["e_xy_m"]["max"] <= 2.0 * thesis["max_e_xy_m"]
    assert "thrusters the autopilot declared failed: 1" in report


# --- the failsafe rehearsals ------------------------------------------------------------
def test_gcs_lost_takes_the_failsafe_action_and_keeps_it(tmp_path):
    """The whole ellipse: the silence and the GCS failsafe run on the wall clock, so in
    lockstep they span tens of seconds of the boat's time (docs/failsafes.md#gcs)."""
    res, events, _truth, report = fly("gcs_lost", tmp_path, None)
    rec = started(res)
    said = [text for _t, text in rec["outcome"]["statustext"]]
    assert "GCS Failsafe" in said and "Mode HOLD" in said, said  # FS_ACTION 2: Hold
    fs = [(e["active"], e["action"], e["mode"]) for e in events if e["kind"] == "failsafe"]
    assert fs[0] == (True, "HOLD", 4)
    assert not res.metrics["rehearsal"]["mission_complete"]
    assert "Mission NOT complete: gcs failsafe" in report and "## Incidents" in report
    if len(fs) > 1:  # the GCS spoke again before the ellipse's end: cleared, HOLD kept
        assert fs[1] == (False, "none", 4) and "GCS Failsafe Cleared" in said
        assert "stays in HOLD" in report


def test_battery_sag_returns_the_boat(tmp_path):
    res, _events, truth, _report = fly("battery_sag", tmp_path, 120.0)
    rec = started(res)
    t = truth["t_s"]
    assert truth["voltage_v"][t >= rec["applied_t_s"] + 0.1] == pytest.approx(11.5)
    said = [(ts, text) for ts, text in rec["outcome"]["statustext"]]
    batt = [ts for ts, text in said if "attery" in text]
    assert batt and batt[0] <= rec["applied_t_s"] + 5.0 + 1.0  # BATT_LOW_TIMER + 1 s
    assert any("RTL" in text for _ts, text in said)


def test_fence_breach_returns_before_the_margin_to_the_rally_point(tmp_path):
    _res, _events, truth, _report = fly("fence_breach", tmp_path, 200.0)
    assert truth["x_m"].min() >= -80.0 - 2.0  # never FENCE_MARGIN past the fence
    end = np.hypot(truth["x_m"][-1] + 40.0, truth["y_m"][-1])
    assert end <= _TABLE["WP_RADIUS"].default  # within WP_RADIUS of the rally point (-40, 0)
