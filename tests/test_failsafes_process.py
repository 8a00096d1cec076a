"""The failsafes on the real stack: roboboat-sitl (lockstep, calm water) and
roboboat-autopilot over real sockets, a pymavlink ground station (docs/failsafes.md):

- GCS heartbeats stopped mid-transit with FS_GCS_ENABLE = 1: FS_ACTION's mode within
  FS_GCS_TIMEOUT + FS_TIMEOUT + 1 s (wall clock, as heartbeats are), with its
  STATUSTEXT; heartbeats back: "GCS Failsafe Cleared", the mode stays;
- a mission leaving an inclusion fence: FENCE_ACTION's RTL before the boat is
  FENCE_MARGIN past the fence, and RTL ends within WP_RADIUS of the nearest rally point;
- a small BATT_CAPACITY: the mission hits BATT_LOW_MAH and the boat returns home;
- the simulator frozen (SIGSTOP) mid-mission: the autopilot says the link is lost, and
  cleared when frames come back (SIGCONT), and carries on.
Positions are the simulator's truth (truth.csv) at the autopilot's event times
(events.jsonl), both on sim time."""

from __future__ import annotations

import csv
import json
import math
import signal
import time
from pathlib import Path

import pymap3d
import pytest

from autopilot.mavlink.mission_store import FENCE, MISSION, RALLY, MissionItem
from gcs_scripts.connection import Link, M
from gcs_scripts.mission_transfer import upload_items
from rehearsal.processes import ProcessGroup
from rehearsal.stack import connect_gcs, start_stack
from sitl.sensors import Home

pytestmark = pytest.mark.process  # starts processes (tests/conftest.py)

HOME = (Home().lat_deg, Home().lon_deg, Home().alt_m)
WP_RADIUS_M = 0.5  # the parameter's default
#: The EKF's position error on the sitl's default GPS (docs/navigation.md): the vehicle
#: judges arrival on its estimate, so the truth is within WP_RADIUS plus this [m].
EKF_ERROR_M = 1.0
FENCE_MARGIN_M = 2.0


def item(seq: int, command: int, e: float, n: float, mission_type: int = MISSION,
         p1: float = 0.0) -> MissionItem:
    lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, *HOME)
    frame = M.MAV_FRAME_GLOBAL if mission_type != MISSION else \
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    return MissionItem(seq, frame, command, param1=p1, x=round(float(lat) * 1e7),
                       y=round(float(lon) * 1e7), mission_type=mission_type)


def set_params(link: Link, **values: float) -> None:
    for name, value in values.items():
        link.conn.mav.param_set_send(link.target_system, link.target_component,
                                     name.encode(), float(value), M.MAV_PARAM_TYPE_REAL32)
        got = link.recv("PARAM_VALUE", 3, lambda m, n=name: m.param_id == n)
        assert got is not None and got.param_value == pytest.approx(value), name


def mission_to(link: Link, e: float, n: float) -> None:
    upload_items(link, [item(0, M.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0),
                        item(1, M.MAV_CMD_NAV_WAYPOINT, e, n)])


def start_mission(link: Link) -> None:
    assert link.wait_ready_to_arm(20), [s.text for s in link.statustext]
    link.set_mode("AUTO")
    link.arm()


def failsafe_events(log_dir: Path) -> list[dict]:
    lines = (log_dir / "autopilot" / "events.jsonl").read_text().splitlines()
    return [r for r in map(json.loads, lines) if r["kind"] == "failsafe"]


def truth(log_dir: Path) -> list[dict[str, float]]:
    with (log_dir / "sitl" / "truth.csv").open() as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def at(rows: list[dict[str, float]], t_s: float) -> dict[str, float]:
    return min(rows, key=lambda r: abs(r["t_s"] - t_s))


def estimate(link: Link) -> tuple[float, float]:
    """The vehicle's own position (LOCAL_POSITION_NED): east, north [m]."""
    m = link.recv("LOCAL_POSITION_NED", 3)
    return m.y, m.x


def texts(link: Link) -> list[str]:
    return [s.text for s in link.statustext]


def test_gcs_heartbeats_stop_fs_action_within_the_timeouts_and_the_mode_stays(tmp_path):
    with ProcessGroup() as group:
        stack = start_stack(group, tmp_path, [], realtime=False, speed=1.0)
        link = connect_gcs(stack)
        set_params(link, FS_GCS_ENABLE=1, FS_GCS_TIMEOUT=2.0, FS_TIMEOUT=1.0, FS_ACTION=1)
        mission_to(link, 300.0, 0.0)
        start_mission(link)
        assert link.recv("MISSION_CURRENT", 10, lambda m: m.mission_state ==
                         M.MISSION_STATE_ACTIVE) is not None
        link.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        t_last = time.monotonic()  # from here the ground station is silent
        beat = None
        while time.monotonic() - t_last < 6.0:
            m = link.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
            if m is not None and m.get_srcSystem() == 1 and m.custom_mode == 11:
                beat = m
                break
        dt = time.monotonic() - t_last
        assert beat is not None, texts(link)
        print(f"GCS failsafe: RTL {dt:.2f} s after the last GCS heartbeat")
        assert 3.0 <= dt <= 2.0 + 1.0 + 1.0  # FS_GCS_TIMEOUT + FS_TIMEOUT (+ 1 s)
        assert beat.system_status == M.MAV_STATE_CRITICAL
        assert "GCS Failsafe" in texts(link)
        # heartbeats again (Link.recv sends them): cleared, and still RTL
        assert link.wait_statustext("GCS Failsafe Cleared", 5) == "GCS Failsafe Cleared"
        t0 = time.monotonic()
        while time.monotonic() - t0 < 2.0:
            m = link.recv("HEARTBEAT", 1.5)
            assert m.custom_mode == 11
        assert m.system_status == M.MAV_STATE_ACTIVE
        link.close()
    events = failsafe_events(tmp_path)
    assert [(e["type"], e["active"], e["action"]) for e in events] == [
        ("gcs", True, "RTL"), ("gcs", False, "none")]


def test_mission_leaving_an_inclusion_fence_rtl_before_the_margin_to_the_nearest_rally(
        tmp_path):
    fence_e = 15.0
    box = [(-10.0, -10.0), (fence_e, -10.0), (fence_e, 10.0), (-10.0, 10.0)]
    rally = (8.0, 6.0)  # 9.2 m from the breach point, home 15 m
    with ProcessGroup() as group:
        stack = start_stack(group, tmp_path, [], realtime=False, speed=1.0)
        link = connect_gcs(stack)
        set_params(link, FENCE_ENABLE=1, FENCE_TYPE=4, FENCE_ACTION=1,
                   FENCE_MARGIN=FENCE_MARGIN_M)
        upload_items(link, [item(i, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, e, n, FENCE,
                                 p1=4) for i, (e, n) in enumerate(box)], FENCE)
        upload_items(link, [item(0, M.MAV_CMD_NAV_RALLY_POINT, *rally, RALLY)], RALLY)
        mission_to(link, 40.0, 0.0)
        start_mission(link)
        assert link.recv("FENCE_STATUS", 5, lambda m: m.breach_status == 0) is not None
        assert link.wait_statustext("Polygon fence breached", 120).startswith(
            "Polygon fence breached")
        since = len(link.statustext)  # lockstep is fast: RTL may end while we look
        assert link.recv("FENCE_STATUS", 5, lambda m: m.breach_status == 1
                         and m.breach_type == M.FENCE_BREACH_BOUNDARY) is not None
        assert link.recv("HEARTBEAT", 3, lambda m: m.custom_mode == 11) is not None
        assert link.wait_statustext("Reached destination", 120, since) == \
            "Reached destination"
        est = estimate(link)
        assert "Fence Failsafe Cleared" in texts(link)  # back inside on the way
        link.close()
    events = failsafe_events(tmp_path)
    assert [(e["type"], e["active"], e["action"]) for e in events] == [
        ("fence", True, "RTL"), ("fence", False, "none")]
    rows = truth(tmp_path)
    x_breach = at(rows, events[0]["t_s"])["x_m"]
    x_max = max(r["x_m"] for r in rows)
    end = rows[-1]
    d_rally = math.hypot(end["x_m"] - rally[0], end["y_m"] - rally[1])
    print(f"fence at {fence_e} m: RTL at x = {x_breach:.3f} m, farthest {x_max:.2f} m, "
          f"RTL ended {math.hypot(est[0] - rally[0], est[1] - rally[1]):.2f} m from the "
          f"rally point by its estimate, {d_rally:.2f} m truly")
    # checked on every control step, on the EKF's estimate (as ArduPilot does): the true
    # position at the breach is the fence line within the estimate's error (GPS noise)
    assert fence_e - 1.0 < x_breach < fence_e + 0.05
    assert x_max < fence_e + FENCE_MARGIN_M
    assert math.hypot(est[0] - rally[0], est[1] - rally[1]) < WP_RADIUS_M
    assert d_rally < WP_RADIUS_M + EKF_ERROR_M


def test_small_batt_capacity_hits_batt_low_mah_and_the_boat_returns_home(tmp_path):
    capacity, low = 40, 30  # low once 10 mAh are used
    with ProcessGroup() as group:
        stack = start_stack(group, tmp_path, [], realtime=False, speed=1.0)
        link = connect_gcs(stack)
        set_params(link, BATT_CAPACITY=capacity, BATT_LOW_MAH=low, BATT_FS_LOW_ACT=1,
                   WP_SPEED=1.0)
        mission_to(link, 200.0, 0.0)
        start_mission(link)
        text = link.wait_statustext("Battery 1 is low", 180)
        since = len(link.statustext)  # lockstep is fast: RTL may end while we look
        bat = link.recv("BATTERY_STATUS", 5)
        assert link.recv("HEARTBEAT", 3, lambda m: m.custom_mode == 11
                         and m.system_status == M.MAV_STATE_CRITICAL) is not None
        assert link.wait_statustext("Reached destination", 180, since) == \
            "Reached destination"
        est = estimate(link)
        link.close()
    events = failsafe_events(tmp_path)
    assert [(e["type"], e["action"]) for e in events] == [("battery_low", "RTL")]
    rows = truth(tmp_path)
    turned = at(rows, events[0]["t_s"])
    end = rows[-1]
    print(f"battery low ({text}) at x = {turned['x_m']:.1f} m, t = {turned['t_s']:.1f} s; "
          f"next BATTERY_STATUS {bat.current_consumed} mAh, {bat.battery_remaining} %; "
          f"RTL ended {math.hypot(*est):.2f} m from home by its estimate, "
          f"{math.hypot(end['x_m'], end['y_m']):.2f} m truly")
    assert bat.current_consumed >= capacity - low
    assert bat.battery_remaining <= round(100 * low / capacity)
    assert turned["x_m"] > 5.0  # it was on its way out
    assert math.hypot(*est) < WP_RADIUS_M
    assert math.hypot(end["x_m"], end["y_m"]) < WP_RADIUS_M + EKF_ERROR_M


def test_simulator_frozen_the_autopilot_says_the_link_is_lost_and_recovers(tmp_path):
    with ProcessGroup() as group:
        stack = start_stack(group, tmp_path, [], realtime=False, speed=1.0)
        link = connect_gcs(stack)
        mission_to(link, 300.0, 0.0)
        start_mission(link)
        assert link.recv("MISSION_CURRENT", 10, lambda m: m.mission_state ==
                         M.MISSION_STATE_ACTIVE) is not None
        stack.sitl.signal(signal.SIGSTOP)  # no more frames, the process stays
        t_stop = time.monotonic()
        try:
            said = link.wait_statustext("Sim link Failsafe", 5)
            dt = time.monotonic() - t_stop
            beat = link.recv("HEARTBEAT", 2)
            status = link.recv("SYS_STATUS", 3)
        finally:
            stack.sitl.signal(signal.SIGCONT)
        print(f"sim link: '{said}' {dt:.2f} s after the simulator froze")
        assert said == "Sim link Failsafe: no sensor frames"
        assert 1.4 < dt < 2.5  # the 1.5 s frame timeout, counted from the last frame
        assert beat.system_status == M.MAV_STATE_CRITICAL
        assert not status.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_3D_GYRO
        assert link.wait_statustext("Sim link Failsafe Cleared", 5) == \
            "Sim link Failsafe Cleared"
        assert link.recv("HEARTBEAT", 3, lambda m: m.system_status == M.MAV_STATE_ACTIVE
                         and m.custom_mode == 10) is not None  # still flying its mission
        link.close()
    events = failsafe_events(tmp_path)
    assert [(e["type"], e["active"]) for e in events[:2]] == [("sim_link", True),
                                                              ("sim_link", False)]
