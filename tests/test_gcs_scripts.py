"""gcs_scripts tools as a user runs them (`python -m gcs_scripts.<tool>`), against real
vehicle-side state machines in other processes: tests.mavlink_vehicle_stub (mission and
parameter protocols), tests.ftp_vehicle_stub (FTP), and the real roboboat-sitl +
roboboat-autopilot pair for arm / mode / start / monitor."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tomllib

import pymap3d
import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil

from autopilot.core.params import load_param_table
from autopilot.mavlink.mission_store import MissionItem
from autopilot.planning.tracks import track_from_table
from gcs_scripts.connection import GcsError, connect
from gcs_scripts.mission_files import read_plan, read_wpl, write_wpl
from gcs_scripts.mission_transfer import download_items, upload_items
from gcs_scripts.track_files import track_text_for
from rehearsal.scenario import load_scenario
from tests.mavlink_vehicle_stub import REPO

pytestmark = pytest.mark.process  # starts processes (tests/conftest.py)

M = mavutil.mavlink
HOME = (46.45, 6.6, 372.0)
MISSIONS = REPO / "missions"


def local_mission(points_enu_m: list[tuple[float, float]], home=HOME,
                  speed_mps: float = 1.0) -> list[MissionItem]:
    """Home + DO_CHANGE_SPEED + one NAV_WAYPOINT per local ENU point (relative frame)."""
    items = [MissionItem.from_float_fields(0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
                                           (0, 0, 0, 0), home[0], home[1], home[2])]
    items.append(MissionItem(1, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED,
                             param1=1, param2=speed_mps, param3=-1))
    for e, n in points_enu_m:
        lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, *home)
        items.append(MissionItem.from_float_fields(
            len(items), M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
            (0, 1.0, 0, math.nan), float(lat), float(lon), 0.0))
    return items


def tool(name: str, *args: str, timeout_s: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", f"gcs_scripts.{name}", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout_s)


# --- mission + parameter protocol (vehicle_stub, tests/conftest.py) --------------------
def test_waypoints_file_uploads_and_downloads_item_for_item(vehicle_stub, tmp_path):
    mission = local_mission([(10.0, 0.0), (10.0, 10.0), (0.0, 10.0)])
    wpl = tmp_path / "square.waypoints"
    write_wpl(wpl, mission)
    up = tool("upload_mission", str(wpl), "--connect", f"udpout:127.0.0.1:{vehicle_stub.port}")
    assert up.returncode == 0, up.stderr
    assert "5 items" in up.stdout
    out = tmp_path / "back.plan"
    down = tool("download_mission", str(out), "--connect", f"udpout:127.0.0.1:{vehicle_stub.port}")
    assert down.returncode == 0, down.stderr
    back = read_plan(out)
    assert len(back) == len(mission) == 5
    assert back[1:] == read_wpl(wpl)[1:], "items 1.. must come back exactly as uploaded"
    assert (back[0].lat_deg, back[0].lon_deg) == pytest.approx(HOME[:2], abs=1e-7)
    wpl_back = tmp_path / "back.waypoints"
    assert tool("download_mission", str(wpl_back), "--connect",
                f"udpout:127.0.0.1:{vehicle_stub.port}").returncode == 0
    assert read_wpl(wpl_back)[1:] == back[1:]


def test_refused_upload_names_the_mission_result_and_keeps_the_old_list(vehicle_stub):
    link = connect(f"udpout:127.0.0.1:{vehicle_stub.port}")
    try:
        good = local_mission([(5.0, 0.0), (5.0, 5.0)])
        upload_items(link, good)
        bad = [*good, MissionItem(len(good), 99, M.MAV_CMD_NAV_WAYPOINT, x=464500000,
                                  y=66000000)]
        with pytest.raises(GcsError, match="UNSUPPORTED_FRAME"):
            upload_items(link, bad)
        assert download_items(link)[1:] == good[1:]
    finally:
        link.close()


def test_param_get_set_and_out_of_range_refusal(vehicle_stub):
    url = ["--connect", f"udpout:127.0.0.1:{vehicle_stub.port}"]
    spec = {s.name: s for s in load_param_table()}["PID_X_P"]
    ok = tool("param", "set", "PID_X_P", "1234.5", *url)
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.split() == ["PID_X_P", "1234.5"]
    refused = tool("param", "set", "PID_X_P", str(spec.max * 10), *url)
    assert refused.returncode == 1
    assert "refused" in refused.stderr and "1234.5" in refused.stderr
    got = tool("param", "get", "PID_X_P", *url)
    assert got.stdout.split() == ["PID_X_P", "1234.5"], "the old value must stay"
    listed = tool("param", "list", *url)
    assert listed.returncode == 0, listed.stderr
    assert len(listed.stdout.splitlines()) == len(load_param_table())
    unknown = tool("param", "get", "NO_SUCH_PARAM", *url)
    assert unknown.returncode == 1 and "NO_SUCH_PARAM" in unknown.stderr


# --- track files over FTP (ftp_stub, tests/conftest.py) -------------------------------
def test_track_file_lands_byte_exact_in_tracks_active(ftp_stub):
    s, root = ftp_stub
    track = MISSIONS / "tracks" / "track2_lemniscate.toml"
    r = tool("upload_mission", str(track), "--connect", f"udpout:127.0.0.1:{s.port}")
    assert r.returncode == 0, r.stderr
    assert (root / "tracks" / "active.toml").read_bytes() == track.read_bytes()


def test_scenario_uploads_the_track_it_flies(ftp_stub):
    """sim 9: ellipse track with the scenario's own polynomial heading 0.16 t^2 deg."""
    s, root = ftp_stub
    scenario = MISSIONS / "thesis" / "sim9.toml"
    r = tool("upload_mission", str(scenario), "--connect", f"udpout:127.0.0.1:{s.port}")
    assert r.returncode == 0, r.stderr
    uploaded = (root / "tracks" / "active.toml").read_text()
    traj = track_from_table(tomllib.loads(uploaded), "active.toml")
    ref = load_scenario(scenario).trajectory
    assert traj.duration_s == ref.duration_s
    for t in (0.0, 17.3, 60.0, ref.duration_s * 0.77):
        a, b = traj.sample(t), ref.sample(t)
        assert (a.x_m, a.y_m, a.psi_rad) == (b.x_m, b.y_m, b.psi_rad)
    assert uploaded == track_text_for(scenario)


def test_bad_track_is_refused_locally_with_the_field_named(ftp_stub, tmp_path):
    s, root = ftp_stub
    bad = tmp_path / "bad.toml"
    bad.write_text((MISSIONS / "tracks" / "track5_line.toml").read_text()
                   .replace("direction_deg", "directon_deg"))
    before = (root / "tracks" / "active.toml").read_bytes()
    r = tool("upload_mission", str(bad), "--connect", f"udpout:127.0.0.1:{s.port}")
    assert r.returncode == 1
    assert "directon_deg" in r.stderr and str(bad) in r.stderr
    assert (root / "tracks" / "active.toml").read_bytes() == before


def test_vehicle_side_refusal_is_reported_with_its_reason(ftp_stub):
    """Bypass the local check: the vehicle's NAK + STATUSTEXT must surface as an error."""
    s, root = ftp_stub
    link = connect(f"udpout:127.0.0.1:{s.port}")
    try:
        if not (root / "tracks" / "active.toml").exists():  # run alone: a good one first
            link.ftp_put(SHORT_LINE.encode(), "/tracks/active.toml")
        before = (root / "tracks" / "active.toml").read_bytes()
        with pytest.raises(GcsError, match=r"refused.*duration_s"):
            link.ftp_put(b'shape = "line"\nduration_s = -1.0\n', "/tracks/active.toml")
        assert (root / "tracks" / "active.toml").read_bytes() == before
        assert link.ftp_get("/tracks/active.toml") == before
    finally:
        link.close()


def test_missing_file_and_no_vehicle_give_one_clear_line():
    r = tool("upload_mission", "nope.plan")
    assert r.returncode == 2 and "nope.plan: no such file" in r.stderr
    r = tool("arm", "--connect", "udpout:127.0.0.1:9", "--heartbeat-timeout", "0.5")
    assert r.returncode == 1
    assert r.stderr.strip() == "arm: error: no vehicle heartbeat on udpout:127.0.0.1:9 within 0.5 s"


# --- arm / mode / start / monitor on the real sitl + autopilot ------------------------
SHORT_LINE = """shape = "line"
duration_s = 4.0
speed_start_mps = 0.3
speed_end_mps = 0.6
speed_mean_mps = 0.45
direction_deg = 30.0

[heading]
law = "fixed"
psi_deg = 0.0
"""


def test_mode_arm_start_and_monitor_fly_a_track_to_completion(tmp_path):
    from rehearsal.processes import ProcessGroup
    from rehearsal.stack import start_stack, wait_ready

    track = tmp_path / "short_line.toml"
    track.write_text(SHORT_LINE)
    with ProcessGroup() as group:
        stack = start_stack(group, tmp_path / "logs", [], realtime=False, speed=1.0)
        url = ["--connect", f"tcp:127.0.0.1:{wait_ready(stack)}"]
        assert tool("upload_mission", str(track), *url).returncode == 0
        refused = tool("mode", "FOLLOW", *url)  # an ArduRover mode this boat lacks
        assert refused.returncode == 1 and "DO_SET_MODE refused" in refused.stderr
        assert "Mode 6 (FOLLOW) not supported" in refused.stderr
        r = tool("mode", "AUTO", *url)
        assert (r.returncode, r.stdout.strip()) == (0, "mode AUTO (10)"), r.stderr
        monitor = subprocess.Popen([sys.executable, "-m", "gcs_scripts.monitor", "--timeout",
                                    "40", "--no-progress", *url], cwd=REPO, text=True,
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            for _ in range(40):  # the sitl needs a moment before pre-arm checks pass
                armed = tool("arm", *url)
                if armed.returncode == 0:
                    break
            assert armed.stdout.strip() == "armed", armed.stderr
            assert tool("start", *url).returncode == 0
            out, err = monitor.communicate(timeout=45)
        finally:
            if monitor.poll() is None:
                monitor.kill()
                monitor.wait()
        assert monitor.returncode == 0, err
        assert out.startswith("mission complete") and "items reached: 1" in out
        assert tool("arm", "--disarm", *url).stdout.strip() == "disarmed"


def test_motor_test_goto_hold_and_rtl_tools_fly_the_operator_modes(tmp_path):
    """The field day by hand: spin thruster 2 disarmed, arm, go 6 m east, pause, return."""
    from rehearsal.processes import ProcessGroup
    from rehearsal.stack import start_stack, wait_ready

    with ProcessGroup() as group:
        stack = start_stack(group, tmp_path / "logs", [], realtime=False, speed=1.0)
        url = ["--connect", f"tcp:127.0.0.1:{wait_ready(stack)}"]
        r = tool("motor_test", "2", "--pwm", "1700", "--seconds", "1", *url)
        assert r.returncode == 0, r.stderr
        assert r.stdout.startswith("Motor Test: thruster 2 done, peak current")
        assert float(r.stdout.split("current ")[1].split(" A")[0]) > 1.0
        for _ in range(40):  # the sitl needs a moment before pre-arm checks pass
            if tool("arm", *url).returncode == 0:
                break
        r = tool("goto", "--from-home", "6", "0", "--speed", "1.0", "--wait", "30", *url)
        assert (r.returncode, r.stdout.split(" at ")[0]) == (0, "arrived"), r.stderr
        assert tool("hold", *url).stdout.strip() == "mode HOLD (4)"
        r = tool("rtl", "--wait", "40", *url)
        assert r.stdout.strip() == "mode RTL (11): reached destination", r.stderr
        assert tool("arm", "--disarm", *url).returncode == 0
