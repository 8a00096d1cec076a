"""`roboboat-rehearse --retime` (rehearsal.retime; docs/report.md#retime): sim 3's
reference asks for 106 % of the thrust envelope around t = 104-109 s (README table);
re-timed, it is written as a track file with a [time_map], uploaded by MAVLink FTP to
the autopilot process, flown in lockstep, and the report says how much longer it took
and what it gained. Numbers are held against roboboat-offline --retime."""

from __future__ import annotations

import json

import pytest

from rehearsal.offline import main as offline_main
from rehearsal.rehearse import main
from rehearsal.report_md import length, seconds
from rehearsal.retime import RETIMED_TRACK_FILE
from tests.mavlink_vehicle_stub import REPO

pytestmark = pytest.mark.process  # starts roboboat-sitl and roboboat-autopilot

SIM3 = REPO / "missions" / "thesis" / "sim3.toml"


def test_rehearse_retime_flies_the_retimed_track_and_reports_cost_and_gain(tmp_path):
    out, ref_out = tmp_path / "rehearsal", tmp_path / "offline"
    assert main([str(SIM3), "--out", str(out), "--retime", "--no-figures"]) == 0
    assert offline_main([str(SIM3), "--out", str(ref_out), "--retime", "--no-figures"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    ref = json.loads((ref_out / "metrics.json").read_text())
    r, rr = m["retimed"], ref["retimed"]
    # the same re-timing on both paths: 135 s -> 136.3 s, peak 106 % -> 86 %
    for key in ("original_duration_s", "duration_s", "peak_envelope_fraction",
                "original_peak_envelope_fraction"):
        assert r[key] == rr[key], key
    assert r["duration_s"] - r["original_duration_s"] == pytest.approx(1.34, abs=0.05)
    assert r["original_peak_envelope_fraction"] > 1.0 > 0.91 > r["peak_envelope_fraction"]
    # what the vehicle flew was the re-timed track uploaded by FTP: its duration
    uploaded = (out / "logs" / "autopilot" / "ftp" / "tracks" / "active.toml").read_text()
    assert "[time_map]" in uploaded
    assert uploaded == (out / RETIMED_TRACK_FILE).read_text()
    assert m["sim_time_s"] == pytest.approx(r["duration_s"], abs=0.011)
    assert m["rehearsal"]["mission_complete"] is True
    # tracked as the offline runner tracks it (docs/rehearsal.md#tolerances)
    for key in ("mean", "max"):
        assert m["e_xy_m"][key] == pytest.approx(ref["e_xy_m"][key], rel=0.05, abs=0.005)
    # the gain: the 12.6 cm peak in the infeasible span is gone (below a quarter of it)
    given = r["as_given"]["e_xy_m"]
    assert given["max"] == pytest.approx(rr["as_given"]["e_xy_m"]["max"], rel=1e-9)
    assert given["max"] > 0.10 and m["e_xy_m"]["max"] < 0.25 * given["max"]
    report = (out / "report.md").read_text()
    assert report.splitlines()[0].endswith(
        f"Mission complete: the {seconds(r['duration_s'])} track flown to its end.")
    extra = r["duration_s"] - r["original_duration_s"]
    assert (f"{seconds(r['duration_s'])} instead of {seconds(r['original_duration_s'])}, "
            f"{seconds(extra)} longer") in report
    assert (f"worst position error {length(given['max'])} -> {length(m['e_xy_m']['max'])}"
            in report)
    # the conditions flown are the sitl's own record (sitl_summary.json)
    c = m["conditions"]
    assert c["current"]["speed_mps"] == pytest.approx(0.2121)
    assert c["current"]["from_deg"] == pytest.approx(225.0)
    assert c["supply_v"] == 13.0 and c["seed"] == 3
    assert "- current: 0.21 m/s from 225 deg" in report
