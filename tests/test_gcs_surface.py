"""The vehicle as a QGroundControl-like client and a second ground station see it, over
real sockets to real roboboat-sitl + roboboat-autopilot processes (docs/links.md#streams,
docs/qgc.md#connecting): QGC's connect sequence answered, per-link stream rates, and
during a mission VFR_HUD, BATTERY_STATUS with a falling remaining percentage and
ESC_TELEMETRY for all four thrusters.

One stack for the module (lockstep, no sensor noise); the tests run in file order.
"""

from __future__ import annotations

import math
import time
from collections import Counter

import pymap3d
import pytest

from gcs_scripts.connection import M, connect
from gcs_scripts.mission_transfer import upload_items
from gcs_scripts.param import set_param
from rehearsal.processes import ProcessGroup
from rehearsal.stack import start_stack, wait_ready
from tests.qgc_replay import (
    AVAILABLE_MODES,
    COMPONENT_INFORMATION,
    COMPONENT_METADATA,
    QgcLikeClient,
)
from tests.test_gcs_scripts import local_mission

pytestmark = pytest.mark.process  # starts processes (tests/conftest.py)

SITL_HOME = (46.45, 6.6, 372.0)  # roboboat-sitl's default --home
U_ENU_M = [(8.0, 0.0), (8.0, 6.0), (0.0, 6.0)]  # at 1 m/s


@pytest.fixture(scope="module")
def port(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("surface")
    with ProcessGroup() as group:
        stack = start_stack(group, tmp, ["--no-noise"], realtime=False, speed=1.0)
        yield wait_ready(stack)


@pytest.fixture(scope="module")
def qgc(port):
    client = QgcLikeClient(f"tcp:127.0.0.1:{port}")
    yield client
    client.close()


def rates_hz(conns: list, seconds: float) -> list[Counter]:
    """Messages per second of each type, per connection, read side by side."""
    counts = [Counter() for _ in conns]
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        idle = True
        for conn, count in zip(conns, counts, strict=True):
            while (m := conn.recv_match(blocking=False)) is not None:
                count[m.get_type()] += 1
                idle = False
        if idle:
            time.sleep(0.005)
    return [Counter({k: v / seconds for k, v in c.items()}) for c in counts]


def test_qgc_connect_sequence_is_answered_and_fence_and_rally_are_offered(qgc, port):
    qgc.initialize_stream_rates()
    res = qgc.initial_connect()
    assert res.acks[M.MAVLINK_MSG_ID_AUTOPILOT_VERSION] == [M.MAV_RESULT_ACCEPTED]
    assert res.flight_sw_version >> 24 == 4  # QGC's ArduPilot plugin wants 4.x
    for name in ("MISSION_FENCE", "MISSION_RALLY", "MISSION_INT", "COMMAND_INT", "MAVLINK2",
                 "FTP", "PARAM_FLOAT"):
        assert res.capabilities & getattr(M, f"MAV_PROTOCOL_CAPABILITY_{name}"), name
    # QGC's next requests get clean refusals, so its state machine moves on
    for msg_id in (AVAILABLE_MODES, COMPONENT_METADATA, COMPONENT_INFORMATION):
        assert res.acks[msg_id] == [M.MAV_RESULT_UNSUPPORTED]
    # the setup pages find ArduRover's names
    p = res.params
    assert (p["FRAME_CLASS"], p["FRAME_TYPE"]) == ((2.0, 6), (2.0, 6))  # boat, OmniX
    assert {"SYSID_THISMAV", "WP_SPEED", "CRUISE_SPEED", "BATT_MONITOR", "BATT_CAPACITY",
            "SR0_EXTRA1", "SR1_EXTRA3", "FS_GCS_ENABLE"} <= set(p)
    # QGC downloads fence and rally because the capability bits are there
    assert res.mission == [] or res.mission[0].seq == 0
    assert res.fence == [] and res.rally == []
    # its SYSTEM_TIME set the vehicle's clock (sim time stands still until armed)
    st = qgc.link.recv("SYSTEM_TIME", 3.0)
    assert abs(st.time_unix_usec - res.system_time_sent_usec) < 60e6
    # QGC's rates: EXTRA1 10 Hz (ATTITUDE, ESC), EXTRA2 10 Hz (VFR_HUD), EXTRA3 3 Hz,
    # POSITION 3 Hz, the rest 2 Hz; HOME_POSITION and EXTENDED_SYS_STATE 1 Hz as asked
    assert qgc.link.wait_ready_to_arm(20.0)  # frames and home: every message has data
    (r,) = rates_hz([qgc.link.conn], 2.0)
    expected = {"ATTITUDE": 10, "ESC_TELEMETRY_1_TO_4": 10, "VFR_HUD": 10,
                "BATTERY_STATUS": 3, "SYSTEM_TIME": 3, "EKF_STATUS_REPORT": 3,
                "GLOBAL_POSITION_INT": 3, "LOCAL_POSITION_NED": 3, "SYS_STATUS": 2,
                "GPS_RAW_INT": 2, "RC_CHANNELS": 2, "SERVO_OUTPUT_RAW": 2, "RAW_IMU": 2,
                "HOME_POSITION": 1, "EXTENDED_SYS_STATE": 1, "HEARTBEAT": 1}
    for name, hz in expected.items():
        assert r[name] == pytest.approx(hz, abs=max(0.6, 0.15 * hz)), (name, r[name])


def test_timesync_is_answered_on_the_vehicle_clock(qgc):
    ts1 = time.time_ns()
    qgc.link.conn.mav.timesync_send(0, ts1)
    reply = qgc.link.recv("TIMESYNC", 2.0, lambda m: m.ts1 == ts1)
    boot = qgc.link.recv("SYSTEM_TIME", 2.0)
    assert reply.tc1 == pytest.approx(boot.time_boot_ms * 1e6, abs=1e9)


def test_two_links_keep_their_own_stream_rates(qgc, port):
    other = connect(f"tcp:127.0.0.1:{port}", 10.0, source_system=254)
    plain = connect(f"tcp:127.0.0.1:{port}", 10.0, source_system=253)
    try:
        mav = other.conn.mav
        mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_ALL, 0, 0)  # stop everything
        assert other.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL,
                                  (M.MAVLINK_MSG_ID_ATTITUDE, 500_000)) == M.MAV_RESULT_ACCEPTED
        time.sleep(0.3)
        for c in (qgc.link, other, plain):
            while c.conn.recv_match(blocking=False) is not None:
                pass
        r_qgc, r_other, r_plain = rates_hz([qgc.link.conn, other.conn, plain.conn], 3.0)
    finally:
        other.close()
        plain.close()
    assert r_qgc["ATTITUDE"] == pytest.approx(10, abs=1.5)  # untouched by the other link
    assert r_qgc["VFR_HUD"] == pytest.approx(10, abs=1.5)
    assert r_other["ATTITUDE"] == pytest.approx(2, abs=0.5)
    for name in ("VFR_HUD", "GLOBAL_POSITION_INT", "BATTERY_STATUS", "SYS_STATUS"):
        assert r_other[name] == 0, name
    assert r_other["HEARTBEAT"] == pytest.approx(1, abs=0.4)
    for name in ("ATTITUDE", "VFR_HUD", "GLOBAL_POSITION_INT", "BATTERY_STATUS"):
        assert r_plain[name] == pytest.approx(1, abs=0.4), name  # ArduRover's SRn_ default


def test_during_a_mission_qgc_sees_speed_a_falling_battery_and_all_four_escs(qgc):
    link = qgc.link
    capacity_mah = 200  # a small pack (the autopilot's belief) so one mission shows it
    assert set_param(link, "BATT_CAPACITY", capacity_mah) == capacity_mah
    # streams run on the wall clock and lockstep at 10-20x (a 30 s mission in 2-3 s of
    # wall): BATTERY_STATUS and ATTITUDE (the mission's clock) every 20 ms, so their
    # samples cover the mission's sim time densely
    for msg_id in (M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_ATTITUDE):
        link.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, 20_000))
    items = local_mission(U_ENU_M, home=SITL_HOME, speed_mps=1.0)
    upload_items(link, items)
    assert link.wait_ready_to_arm(20.0)
    link.set_mode("AUTO")
    link.arm()
    battery, hud, escs, targets, boot_ms = [], [], [], [], []
    done = None
    end = time.monotonic() + 60
    while done is None and time.monotonic() < end:
        m = link.recv(["BATTERY_STATUS", "VFR_HUD", "ESC_TELEMETRY_1_TO_4",
                       "POSITION_TARGET_GLOBAL_INT", "MISSION_CURRENT", "ATTITUDE"], 1.0)
        kind = None if m is None else m.get_type()
        if kind == "BATTERY_STATUS" and m.battery_remaining >= 0:
            battery.append(m)
        elif kind == "VFR_HUD":
            hud.append(m)
        elif kind == "ESC_TELEMETRY_1_TO_4":
            escs.append(m)
        elif kind == "POSITION_TARGET_GLOBAL_INT":
            targets.append(m)
        elif kind == "ATTITUDE":
            boot_ms.append(m.time_boot_ms)
        elif kind == "MISSION_CURRENT" and m.mission_state == M.MISSION_STATE_COMPLETE:
            done = m
    assert done is not None, "mission did not complete"
    mission_s = (boot_ms[-1] - boot_ms[0]) / 1000.0
    assert mission_s > 25.0  # 22 m at 1 m/s with 0.2 m/s^2 ramps
    # battery: remaining = (capacity - consumed) / capacity, falling through the mission
    pct = [b.battery_remaining for b in battery]
    assert pct == sorted(pct, reverse=True) and pct[0] - pct[-1] >= 5, pct
    for b in battery:
        assert b.battery_remaining == int(100 * (capacity_mah - b.current_consumed)
                                          / capacity_mah)
    # consumed charge ~ the mean of the reported currents over the mission's sim time
    mean_a = sum(b.current_battery for b in battery) / len(battery) / 100.0
    consumed = battery[-1].current_consumed - battery[0].current_consumed
    assert consumed == pytest.approx(mean_a * mission_s / 3.6, rel=0.35)
    # HUD: the mission's 1 m/s, the thrusters working, an airspeed-less boat
    assert max(h.groundspeed for h in hud) == pytest.approx(1.0, abs=0.2)
    assert max(h.throttle for h in hud) > 2
    assert all(h.airspeed == h.groundspeed for h in hud)
    # each of the four ESCs spun, drew current, reported the 4S pack's voltage
    for k in range(4):
        assert max(e.rpm[k] for e in escs) > 100, k
        assert max(e.current[k] for e in escs) > 0, k
        assert 14.0 < escs[-1].voltage[k] / 100.0 < 17.0, k
    # where AUTO was heading: the mission's waypoints
    waypoints = {(round(lat * 1e7), round(lon * 1e7)) for lat, lon, _ in
                 (pymap3d.enu2geodetic(e, n, 0.0, *SITL_HOME) for e, n in U_ENU_M)}
    seen = {(t.lat_int, t.lon_int) for t in targets}
    assert seen and all(min(math.hypot(a - wa, b - wb) for wa, wb in waypoints) <= 2
                        for a, b in seen), (seen, waypoints)
