"""QGroundControl's boat sequences replayed with pymavlink exactly as its source sends
them (docs/qgc.md), against the real roboboat-sitl (lockstep, thesis sim 3's current,
wind and 15 N disturbance) + roboboat-autopilot with sim 3's loop parameters:

- Start Mission from disarmed (APMFirmwarePlugin::startMission): DO_SET_MODE GUIDED,
  wait for the heartbeat to show it; ARM_DISARM 1, wait for armed; MISSION_START;
- Pause (the ArduRover plugin's pause mode): DO_SET_MODE HOLD, mid-mission; the boat
  holds position and heading; Continue (startMission while flying): DO_SET_MODE AUTO;
- Go to location (guidedModeGotoLocation): DO_REPOSITION as COMMAND_INT, MAV_FRAME_GLOBAL,
  param1 -1, param2 CHANGE_MODE, param4 NaN, z the altitude AMSL; and its fallback,
  GUIDED then a legacy MISSION_ITEM with current = 2;
- RTL (guidedModeRTL): DO_SET_MODE RTL.
One stack serves the module; the tests run in order, each leaving the boat where the
next one starts (the stack is lockstep, so a minute of holding costs seconds)."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass

import pymap3d
import pytest

from gcs_scripts.connection import Link, M
from rehearsal.processes import ProcessGroup
from rehearsal.scenario import autopilot_params, load_scenario
from rehearsal.stack import Stack, connect_gcs, start_stack
from sitl.sensors import Home

pytestmark = pytest.mark.process  # starts processes (tests/conftest.py)

SIM3 = load_scenario("missions/thesis/sim3.toml")
HOME = (Home().lat_deg, Home().lon_deg, Home().alt_m)
WP_RADIUS_M = 0.5
MISSION_ENU_M = [(10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]  # items 2, 3, 4


def sim3_sitl_args() -> list[str]:
    env = SIM3.environment
    return ["--seed", "3", "--profile", "thesis", "--supply", "13.0",
            f"--current={env.current.speed_mps!r},{env.current.direction_deg!r}",
            f"--wind={env.wind.speed_mps!r},{env.wind.direction_deg!r}",
            f"--disturbance={env.disturbance_magnitude_n!r},{env.disturbance_hold_s!r}"]


def latlon(e: float, n: float) -> tuple[float, float]:
    lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, *HOME)
    return float(lat), float(lon)


@dataclass
class Qgc:
    """The ground station's side: the link, and what it has seen."""

    stack: Stack
    link: Link

    @property
    def mav(self):
        return self.link.conn.mav

    def set_mode_and_validate(self, mode: int) -> None:
        """QGC's _setFlightModeAndValidate: DO_SET_MODE (COMMAND_LONG), the heartbeat."""
        self.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0,
                                   M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode, 0, 0, 0, 0, 0)
        ack = self.link.recv("COMMAND_ACK", 3, lambda m: m.command == M.MAV_CMD_DO_SET_MODE)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, self.texts()
        assert self.link.wait_heartbeat_where(lambda m: m.custom_mode == mode, 3) is not None

    def texts(self) -> list[str]:
        return [s.text for s in self.link.statustext]

    def position(self) -> tuple[float, float, float]:
        """ENU east, north [m] and the vehicle's clock [s]."""
        m = self.link.recv("LOCAL_POSITION_NED", 3)
        return m.y, m.x, m.time_boot_ms / 1000.0

    def wait_reached(self, seq: int, timeout_s: float = 60.0):
        m = self.link.recv("MISSION_ITEM_REACHED", timeout_s, lambda r: r.seq == seq)
        assert m is not None, f"item {seq} not reached; {self.texts()[-6:]}"
        return m


@pytest.fixture(scope="module")
def qgc(tmp_path_factory) -> Iterator[Qgc]:
    with ProcessGroup() as group:
        stack = start_stack(group, tmp_path_factory.mktemp("qgc") / "logs", sim3_sitl_args(),
                            realtime=False, speed=1.0)
        link = connect_gcs(stack)
        try:
            for name, value in autopilot_params(SIM3).items():
                link.conn.mav.param_set_send(1, 1, name.encode(), value,
                                             M.MAV_PARAM_TYPE_REAL32)
                assert link.recv("PARAM_VALUE", 3, lambda m, n=name: m.param_id == n)
            for msg_id in (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_ATTITUDE,
                           M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT):
                link.command_ok(M.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, 50_000))  # 20 Hz
            yield Qgc(stack, link)
        finally:
            link.close()


def upload(q: Qgc) -> None:
    items = [M.MAVLink_mission_item_int_message(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0,
                                                round(HOME[0] * 1e7), round(HOME[1] * 1e7),
                                                0, 0),
             M.MAVLink_mission_item_int_message(1, 1, 1, 2, M.MAV_CMD_DO_CHANGE_SPEED, 0, 1,
                                                1, 1.0, -1, 0, 0, 0, 0, 0)]
    for k, (e, n) in enumerate(MISSION_ENU_M, start=2):
        lat, lon = latlon(e, n)
        items.append(M.MAVLink_mission_item_int_message(
            1, 1, k, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0,
            math.nan, round(lat * 1e7), round(lon * 1e7), 0, 0))
    q.mav.mission_count_send(1, 1, len(items), 0)
    while True:
        m = q.link.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 5)
        assert m is not None, "upload stalled"
        if m.get_type() == "MISSION_ACK":
            assert m.type == M.MAV_MISSION_ACCEPTED
            return
        q.mav.send(items[m.seq])


def test_start_mission_from_disarmed_guided_arm_mission_start_flies_the_mission(qgc):
    upload(qgc)
    assert qgc.link.wait_ready_to_arm(20)
    qgc.set_mode_and_validate(15)  # GUIDED: from disarmed, QGC's first step for a boat
    qgc.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert qgc.link.wait_heartbeat_where(
        lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 5) is not None
    qgc.mav.command_long_send(1, 1, M.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = qgc.link.recv("COMMAND_ACK", 3, lambda m: m.command == M.MAV_CMD_MISSION_START)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert qgc.link.wait_heartbeat_where(lambda m: m.custom_mode == 10, 3) is not None
    qgc.wait_reached(2)
    e, n, _ = qgc.position()
    assert math.hypot(e - 10.0, n) < 1.5  # on its way past item 2


def test_pause_in_hold_holds_half_a_metre_and_3_deg_for_60_s_then_continue_resumes(qgc):
    """In sim 3's current, wind and 15 N disturbance. The boat is paused cruising up the
    second leg; after braking (10 s) it must stay within 0.5 m of the point it came to
    rest at, and of the point its reference holds (NAV_CONTROLLER_OUTPUT xtrack_error),
    with the heading it had, for 60 s of its clock."""
    deadline = time.monotonic() + 60.0  # wall s; the mission runs from the test above
    while True:  # the newest position: half way up the second leg, cruising
        pos = qgc.link.recv("LOCAL_POSITION_NED", 3)
        assert pos is not None and time.monotonic() < deadline, \
            "the boat is not cruising up the second leg (run with the start-mission test)"
        if pos.x > 4.0:
            break
    att = qgc.link.recv("ATTITUDE", 3)
    assert math.hypot(pos.vx, pos.vy) == pytest.approx(1.0, abs=0.1)
    qgc.set_mode_and_validate(4)  # HOLD: QGC's pause
    t_hold = pos.time_boot_ms / 1000.0
    rest, devs, xtrack, heading_devs, t = None, [], [], [], t_hold
    while t < t_hold + 10.0 + 60.0:
        m = qgc.link.recv(["LOCAL_POSITION_NED", "ATTITUDE", "NAV_CONTROLLER_OUTPUT"], 3)
        if m.get_type() == "NAV_CONTROLLER_OUTPUT":
            if t >= t_hold + 10.0:
                xtrack.append(m.xtrack_error)
            continue
        t = m.time_boot_ms / 1000.0
        if t < t_hold + 10.0:
            continue  # braking
        if m.get_type() == "ATTITUDE":
            heading_devs.append(abs(math.degrees(
                (m.yaw - att.yaw + math.pi) % (2 * math.pi) - math.pi)))
            continue
        rest = rest or (m.y, m.x)
        devs.append(math.hypot(m.y - rest[0], m.x - rest[1]))
    print(f"HOLD for 60 s in sim 3 weather: {len(devs)} positions, max {max(devs):.3f} m "
          f"from rest, max xtrack {max(xtrack):.3f} m, max heading change "
          f"{max(heading_devs):.2f} deg")  # the figure quoted in the README (pytest -s)
    assert len(devs) > 50 and len(heading_devs) > 50 and xtrack  # the whole minute
    assert math.hypot(rest[0] - pos.y, rest[1] - pos.x) < 4.0  # it stopped, braking
    assert max(devs) < 0.5, f"held within {max(devs):.3f} m of where it stopped"
    assert max(xtrack) < 0.5, f"held within {max(xtrack):.3f} m of its hold point"
    assert max(heading_devs) < 3.0, f"heading within {max(heading_devs):.2f} deg"
    # Continue: QGC's startMission on a flying vehicle only switches to AUTO
    qgc.set_mode_and_validate(10)
    reached = [qgc.wait_reached(3).seq, qgc.wait_reached(4).seq]
    assert reached == [3, 4]  # resumed at the current item, not restarted
    done = qgc.link.recv("MISSION_CURRENT", 60, lambda m: m.mission_state ==
                         M.MISSION_STATE_COMPLETE)
    assert done is not None


def test_go_to_location_by_do_reposition_command_int_arrives_within_wp_radius(qgc):
    lat, lon = latlon(5.0, 4.0)
    qgc.mav.command_int_send(1, 1, M.MAV_FRAME_GLOBAL, M.MAV_CMD_DO_REPOSITION, 0, 0,
                             -1.0, M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0.0, math.nan,
                             round(lat * 1e7), round(lon * 1e7), HOME[2])
    ack = qgc.link.recv("COMMAND_ACK", 3, lambda m: m.command == M.MAV_CMD_DO_REPOSITION)
    assert ack.result == M.MAV_RESULT_ACCEPTED  # QGC then never falls back
    assert qgc.link.wait_heartbeat_where(lambda m: m.custom_mode == 15, 3) is not None
    qgc.wait_reached(0)  # ArduRover reports a GUIDED arrival as item 0
    e, n, _ = qgc.position()
    assert math.hypot(e - 5.0, n - 4.0) < WP_RADIUS_M


def test_go_to_fallback_guided_then_mission_item_current_2_arrives(qgc):
    qgc.set_mode_and_validate(15)
    lat, lon = latlon(2.0, 8.0)
    qgc.mav.mission_item_send(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_WAYPOINT,
                              2, 1, 0, 0, 0, 0, lat, lon, 0.0)
    ack = qgc.link.recv("MISSION_ACK", 3)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    qgc.wait_reached(0)
    e, n, _ = qgc.position()
    assert math.hypot(e - 2.0, n - 8.0) < 0.6  # float32 degrees: a few cm of rounding


def test_rtl_ends_within_wp_radius_of_home(qgc):
    qgc.set_mode_and_validate(11)
    assert qgc.link.wait_statustext("Reached destination", 60) == "Reached destination"
    e, n, _ = qgc.position()
    assert math.hypot(e, n) < WP_RADIUS_M
