"""MAVSDK 4 (the native ctypes binding, no mavsdk_server) as a ground station drives the
real `roboboat-sitl --lockstep` + `roboboat-autopilot` pair over UDP (docs/links.md, "GCS
clients (QGroundControl, MAVProxy, MAVSDK ...)"): the autopilot sends to an extra
`--out udp:127.0.0.1:PORT` endpoint and MAVSDK listens there (`udpin://`).

Proves what MAVSDK needs from a vehicle claiming MAV_AUTOPILOT_ARDUPILOTMEGA +
MAV_TYPE_SURFACE_BOAT: discovery, telemetry (position, heading, health from SYS_STATUS,
battery, GPS, ArduRover mode decoding), arming through the action plugin, the mission
protocol through mission_raw (ArduPilot convention: item 0 is home, downloads return
the current home there), and a mission flown in AUTO with progress to completion.

Not tested because the incompatibility is MAVSDK's, not the autopilot's: MAVSDK's
high-level `mission` plugin is PX4-only (MAVSDK issues #1568, #2029). It uploads the
first waypoint as seq 0, which ArduPilot (and this autopilot) treat as home, so that
waypoint is lost; and its download rejects item 0 (MAV_FRAME_GLOBAL home) with
"Waypoint frame 0 not supported". ArduPilot users are told to use mission_raw.
`action.goto_location` (MAVSDK switches to what it calls Offboard, ArduRover's GUIDED,
then sends DO_REPOSITION with its yaw in radians, NaN here) and `action.hold` (ArduRover
HOLD, which on this boat holds position and heading) are exercised with a mission of
loiter items (LOITER_TIME, LOITER_TURNS) flown to completion.

The last test pins a bug MAVSDK showed (now fixed): a boat started off the sitl's ENU
origin was reported (GLOBAL_POSITION_INT, GPS_RAW_INT) with its start offset counted
twice, and waypoint missions were flown shifted by it; the autopilot now keeps the local
frame's geodetic origin apart from home.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import AsyncGenerator, Awaitable, Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import pymap3d
import pytest

from gcs_scripts.connection import M
from rehearsal.processes import ProcessGroup, free_port
from rehearsal.stack import Stack, start_stack, wait_ready

pytestmark = pytest.mark.process  # starts processes (tests/conftest.py)

pytest.importorskip("mavsdk", minversion="4.0", reason="pip install 'mavsdk>=4.0' "
                    "(MAVSDK's native Python binding; the 3.x gRPC API differs)")
try:
    from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk, System
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission_raw import (
        MissionItem,
        MissionProgress,
        MissionRawAsync,
        MissionRawError,
        MissionRawResult,
    )
    from mavsdk.asyncio.plugins.telemetry import FixType, FlightMode, TelemetryAsync
except OSError as exc:  # the wheel's libcmavsdk.so does not load on this platform
    pytest.skip(f"mavsdk is installed but its native library fails to load: {exc}",
                allow_module_level=True)

T = TypeVar("T")

# Where the simulator puts the boat: ENU origin (sitl --home) and initial pose (--start).
HOME = (46.45, 6.60, 372.0)  # lat deg, lon deg, alt m AMSL: the sitl's default home
START_PSI_DEG = 30.0  # initial yaw, CCW from east; the boat starts at the ENU origin
OFF_ORIGIN_ENU_M = (4.0, -3.0)  # start position of the off-origin test
# Compass heading (clockwise from north) of an ENU yaw psi: 90 deg - psi.
START_HEADING_DEG = 90.0 - START_PSI_DEG
# A fully charged 4S LiPo at rest: 4 cells (sitl/data/roboboat.toml [battery]) x 4.2 V
# (LiPo full-charge cell voltage, assumed).
FULL_4S_V = 4 * 4.2
# Mission: DO_CHANGE_SPEED then two waypoints, ENU metres from home.
SPEED_MPS = 1.5
WAYPOINTS_ENU_M = [(6.0, 0.0), (6.0, 6.0)]
ACCEPTANCE_RADIUS_M = 1.0

DISCOVERY_TIMEOUT_S = 10.0
SESSION_TIMEOUT_S = 30.0


# ----------------------------------------------------------------------------- helpers
@dataclass
class Rig:
    """The running sitl + autopilot pair and the UDP port MAVSDK listens on."""

    stack: Stack
    udp_port: int


@contextlib.contextmanager
def running_rig(log_dir: Path, east_north_m: tuple[float, float] = (0.0, 0.0)
                ) -> Iterator[Rig]:
    """sitl --lockstep at HOME with the boat at `east_north_m`, heading START_PSI_DEG,
    and an autopilot with an extra UDP endpoint; both stopped on exit."""
    udp_port = free_port("udp")
    e, n = east_north_m
    with ProcessGroup() as group:
        stack = start_stack(group, log_dir, [
            "--home", ",".join(map(repr, HOME)), f"--start={e!r},{n!r},{START_PSI_DEG!r},0,0,0"],
            realtime=False, speed=1.0, autopilot_extra=["--out", f"udp:127.0.0.1:{udp_port}"])
        wait_ready(stack)
        yield Rig(stack, udp_port)


@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> Iterator[Rig]:
    """One pair for the module; each test opens its own MAVSDK ground station."""
    with running_rig(tmp_path_factory.mktemp("mavsdk") / "logs") as r:
        yield r


def run_gcs(rig: Rig, body: Callable[[System], Awaitable[T]]) -> T:
    """A fresh MAVSDK ground station listening on the autopilot's UDP endpoint runs
    `body(system)` once the autopilot is discovered. A process that died is reported
    with its last output rather than as a MAVSDK timeout."""

    async def session() -> T:
        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(cfg) as mavsdk:
            await mavsdk.add_any_connection(f"udpin://127.0.0.1:{rig.udp_port}")
            system = await mavsdk.first_autopilot(timeout_s=DISCOVERY_TIMEOUT_S)
            assert system is not None, f"MAVSDK discovered no autopilot within " \
                                       f"{DISCOVERY_TIMEOUT_S:g} s"
            return await body(system)

    try:
        return asyncio.run(asyncio.wait_for(session(), SESSION_TIMEOUT_S))
    except BaseException:
        rig.stack.check_alive()
        raise


async def first_match(updates: AsyncGenerator[T, None], accept: Callable[[T], bool],
                      timeout_s: float, what: str) -> T:
    """The first update `accept`s; closing the generator unsubscribes in MAVSDK."""
    last: T | None = None
    async with contextlib.aclosing(updates) as gen:
        try:
            async with asyncio.timeout(timeout_s):
                async for value in gen:
                    last = value
                    if accept(value):
                        return value
        except TimeoutError:
            pass
    raise AssertionError(f"MAVSDK reported no {what} within {timeout_s:g} s; last: {last}")


def enu_of(lat_deg: float, lon_deg: float) -> tuple[float, float]:
    e, n, _ = pymap3d.geodetic2enu(lat_deg, lon_deg, HOME[2], *HOME)
    return float(e), float(n)


def mission_items() -> list[MissionItem]:
    """Home placeholder (seq 0, the single `current` item MAVSDK insists on), then
    DO_CHANGE_SPEED and NAV_WAYPOINTs in the relative-altitude frame, as mission_raw
    users must write them for ArduPilot. Item 0 deliberately lies (0 N 0 E): ArduPilot
    ignores the uploaded home and reports its own on download."""
    items = [MissionItem(0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 1, 1,
                         0.0, 0.0, 0.0, 0.0, 0, 0, 0.0, M.MAV_MISSION_TYPE_MISSION),
             MissionItem(1, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, 0, 1,
                         1.0, SPEED_MPS, -1.0, 0.0, 0, 0, 0.0, M.MAV_MISSION_TYPE_MISSION)]
    for e, n in WAYPOINTS_ENU_M:
        lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, *HOME)
        items.append(MissionItem(len(items), M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                 M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, ACCEPTANCE_RADIUS_M, 0.0,
                                 math.nan, round(float(lat) * 1e7), round(float(lon) * 1e7),
                                 0.0, M.MAV_MISSION_TYPE_MISSION))
    return items


def same_item(a: MissionItem, b: MissionItem) -> bool:
    """Field-for-field equality (NaN equals NaN) except `current`, which only marks the
    upload's start item."""
    fields = ("seq", "frame", "command", "autocontinue", "param1", "param2", "param3",
              "param4", "x", "y", "z", "mission_type")
    return all(getattr(a, f) == getattr(b, f)
               or (isinstance(getattr(a, f), float) and math.isnan(getattr(a, f))
                   and math.isnan(getattr(b, f)))
               for f in fields)


async def wait_armable(telemetry: TelemetryAsync) -> None:
    await first_match(telemetry.subscribe_health(), lambda h: h.is_armable, 10.0,
                      "health with is_armable (SYS_STATUS PREARM_CHECK healthy)")


# ----------------------------------------------------------------------------- tests
def test_mavsdk_discovers_sysid_1_compid_1_as_an_ardupilot_autopilot(rig):
    async def body(system: System):
        return (await system.get_system_id(), await system.component_ids(),
                await system.autopilot_type(), await system.has_autopilot())

    t0 = time.monotonic()
    sysid, compids, autopilot, has_autopilot = run_gcs(rig, body)
    assert time.monotonic() - t0 < 5.0, "discovery takes one heartbeat (1 Hz), not 5 s"
    assert (sysid, has_autopilot) == (1, True)
    assert 1 in compids
    assert autopilot == Autopilot.ARDUPILOT  # MAV_AUTOPILOT_ARDUPILOTMEGA decoded


async def latest(tel: TelemetryAsync) -> dict[str, object]:
    """One update of each telemetry topic the tests read, subscribed concurrently (the
    streams run at 1-4 Hz, so one after another would take seconds). Pass the plugin
    that has been listening: a new TelemetryAsync starts from MAVSDK's defaults (health
    all False until its first SYS_STATUS)."""
    topics = {"health": tel.subscribe_health, "position": tel.subscribe_position,
              "home": tel.subscribe_home, "heading": tel.subscribe_heading,
              "euler": tel.subscribe_attitude_euler, "gps": tel.subscribe_gps_info,
              "battery": tel.subscribe_battery, "mode": tel.subscribe_flight_mode,
              "armed": tel.subscribe_armed}
    # HOME_POSITION is sent when home is set and on request, not streamed (as on
    # ArduPilot): a subscriber that comes later asks for a rate, as QGroundControl does
    await tel.set_rate_home(1.0)
    values = await asyncio.gather(*(first_match(sub(), lambda _: True, 5.0, name)
                                    for name, sub in topics.items()))
    return dict(zip(topics, values, strict=True))


def test_mavsdk_telemetry_reports_home_pose_health_battery_and_ardurover_manual(rig):
    async def body(system: System):
        tel = TelemetryAsync(system)
        await wait_armable(tel)
        return await latest(tel)

    t = run_gcs(rig, body)
    h = t["health"]
    assert (h.is_gyrometer_calibration_ok, h.is_accelerometer_calibration_ok,
            h.is_magnetometer_calibration_ok) == (True, True, True)
    assert (h.is_local_position_ok, h.is_global_position_ok, h.is_home_position_ok) == \
           (True, True, True)
    # The boat floats at the sitl's home 46.45 N 6.60 E, within 0.3 m, on the water.
    e, n = enu_of(t["position"].latitude_deg, t["position"].longitude_deg)
    assert math.hypot(e, n) < 0.3, (e, n)
    assert t["position"].absolute_altitude_m == pytest.approx(HOME[2], abs=0.5)
    # Home is the first 3-D fix, i.e. where the boat started (ArduPilot sets it likewise).
    he, hn = enu_of(t["home"].latitude_deg, t["home"].longitude_deg)
    assert math.hypot(he, hn) < 0.3, (he, hn)
    # psi = 30 deg CCW from east is a compass heading of 60 deg (GLOBAL_POSITION_INT.hdg
    # and ATTITUDE.yaw, both NED), within 1 deg.
    assert t["heading"].heading_deg == pytest.approx(START_HEADING_DEG, abs=1.0)
    assert t["euler"].yaw_deg == pytest.approx(START_HEADING_DEG, abs=1.0)
    assert abs(t["euler"].roll_deg) < 2.0 and abs(t["euler"].pitch_deg) < 2.0
    assert t["gps"].fix_type in (FixType.FIX_3D, FixType.FIX_DGPS, FixType.RTK_FLOAT,
                                 FixType.RTK_FIXED)
    assert t["gps"].num_satellites >= 6
    assert t["battery"].voltage_v == pytest.approx(FULL_4S_V, abs=0.2)
    # custom_mode 0 decoded with ArduRover's table (MAVSDK picks it for SURFACE_BOAT).
    assert t["mode"] == FlightMode.MANUAL
    assert t["armed"] is False


def test_mavsdk_action_arms_and_disarms_within_2_s(rig):
    async def body(system: System):
        tel, action = TelemetryAsync(system), ActionAsync(system)
        await wait_armable(tel)
        t0 = time.monotonic()
        await action.arm()  # raises ActionError unless COMMAND_ACK ACCEPTED
        await first_match(tel.subscribe_armed(), lambda a: a, 2.0, "armed = True")
        t_arm = time.monotonic() - t0
        t0 = time.monotonic()
        await action.disarm()
        await first_match(tel.subscribe_armed(), lambda a: not a, 2.0, "armed = False")
        return t_arm, time.monotonic() - t0

    t_arm_s, t_disarm_s = run_gcs(rig, body)
    assert t_arm_s < 2.0 and t_disarm_s < 2.0


def test_mavsdk_start_mission_without_a_mission_is_denied_and_mode_stays_manual(rig):
    async def body(system: System):
        tel, mission = TelemetryAsync(system), MissionRawAsync(system)
        await mission.clear_mission()
        with pytest.raises(MissionRawError) as refused:
            await mission.start_mission()  # DO_SET_MODE AUTO, answered DENIED
        await asyncio.sleep(1.5)  # a wrongly accepted AUTO would show in the 1 Hz heartbeat
        mode = await first_match(tel.subscribe_flight_mode(), lambda m: True, 3, "mode")
        return refused.value.result, mode

    result, mode = run_gcs(rig, body)
    assert result == MissionRawResult.DENIED
    assert mode == FlightMode.MANUAL


def test_mavsdk_mission_raw_round_trip_returns_every_item_and_the_current_home(rig):
    async def body(system: System):
        mission = MissionRawAsync(system)
        await mission.upload_mission(mission_items())
        downloaded = await mission.download_mission()
        tel = TelemetryAsync(system)
        await tel.set_rate_home(1.0)  # not streamed unless asked for (see latest())
        home = await first_match(tel.subscribe_home(), lambda h: True, 5, "home")
        return downloaded, home

    downloaded, home = run_gcs(rig, body)
    uploaded = mission_items()
    assert len(downloaded) == len(uploaded) == 4
    assert all(same_item(d, u) for d, u in zip(downloaded[1:], uploaded[1:], strict=True)), \
        "items 1.. come back exactly as uploaded:\n" + "\n".join(map(str, downloaded))
    # Item 0 is the vehicle's home, not the uploaded placeholder (ArduPilot convention).
    item0 = downloaded[0]
    assert (item0.frame, item0.command) == (M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT)
    assert (item0.x, item0.y) == (round(home.latitude_deg * 1e7),
                                  round(home.longitude_deg * 1e7))
    assert item0.z == pytest.approx(home.absolute_altitude_m, abs=0.01)


@dataclass
class Flight:
    """What MAVSDK saw of one mission flown in AUTO."""

    mode: FlightMode  # right after start_mission()
    progress: list[MissionProgress]
    wall_s: float  # start_mission() to progress current == total
    finished: bool  # is_mission_finished()
    end_east_north_m: tuple[float, float]  # reported position at the end


async def finished_soon(mission: MissionRawAsync, within_s: float = 2.0) -> bool:
    """is_mission_finished(), polled for a moment: it can lag the progress callback that
    said current == total (the vehicle sends MISSION_ITEM_REACHED and MISSION_CURRENT with
    state COMPLETE together; seen in about one run in ten, on both tests that ask)."""
    deadline = time.monotonic() + within_s
    while not (finished := await mission.is_mission_finished()) \
            and time.monotonic() < deadline:
        await asyncio.sleep(0.05)
    return finished


async def fly_mission(system: System) -> Flight:
    """Upload mission_items(), arm, start_mission(), record progress to completion,
    disarm."""
    tel, action, mission = (TelemetryAsync(system), ActionAsync(system),
                            MissionRawAsync(system))
    await mission.upload_mission(mission_items())
    await wait_armable(tel)
    await action.arm()
    progress: list[MissionProgress] = []

    async def record_progress() -> None:
        async with contextlib.aclosing(mission.subscribe_mission_progress()) as gen:
            async for p in gen:
                progress.append(p)
                if p.total > 0 and p.current == p.total:
                    return

    recorder = asyncio.create_task(record_progress())
    await asyncio.sleep(0)  # subscribe before the mode change
    t0 = time.monotonic()
    await mission.start_mission()  # DO_SET_MODE to ArduRover AUTO (10)
    mode = await first_match(tel.subscribe_flight_mode(),
                             lambda m: m == FlightMode.MISSION, 3.0, "mode MISSION (AUTO)")
    try:
        await asyncio.wait_for(recorder, 20.0)
    except TimeoutError:
        raise AssertionError(f"mission did not complete in 20 s; progress {progress}") \
            from None
    wall_s = time.monotonic() - t0
    finished = await finished_soon(mission)
    position = await first_match(tel.subscribe_position(), lambda p: True, 5, "position")
    await action.disarm()
    await first_match(tel.subscribe_armed(), lambda a: not a, 2.0, "armed = False")
    return Flight(mode, progress, wall_s, finished,
                  enu_of(position.latitude_deg, position.longitude_deg))


def test_mavsdk_flies_a_two_waypoint_mission_in_auto_to_completion(rig):
    flight = run_gcs(rig, fly_mission)
    mode, progress, t_mission_s, finished = (flight.mode, flight.progress, flight.wall_s,
                                             flight.finished)
    assert mode == FlightMode.MISSION
    currents = [p.current for p in progress]
    assert currents == sorted(currents), f"progress never goes back: {currents}"
    assert progress[-1].current == progress[-1].total == 4  # mission_raw: items incl. home
    assert any(c < 4 for c in currents), f"progress advanced, not only reported done: {currents}"
    assert finished is True
    e, n = flight.end_east_north_m
    last_e, last_n = WAYPOINTS_ENU_M[-1]
    assert math.hypot(e - last_e, n - last_n) < ACCEPTANCE_RADIUS_M, (e, n)
    # 12 m at 1.5 m/s with acceleration and the turn: the autopilot plans ~20 s of
    # simulator time (its STATUSTEXT says so); lockstep runs it faster than real time.
    assert t_mission_s < 15.0


def test_mavsdk_boat_started_off_the_sitl_origin_is_reported_and_flown_where_it_is(
        tmp_path):
    """Home (first fix) = the start; the reported position is the true one, not the
    start offset counted twice; and waypoints (geodetic) are reached where they are,
    not shifted by the start offset."""

    async def body(system: System):
        return await latest(TelemetryAsync(system)), await fly_mission(system)

    with running_rig(tmp_path / "logs", OFF_ORIGIN_ENU_M) as off_rig:
        t, flight = run_gcs(off_rig, body)
    e, n = enu_of(t["position"].latitude_deg, t["position"].longitude_deg)
    he, hn = enu_of(t["home"].latitude_deg, t["home"].longitude_deg)
    start_e, start_n = OFF_ORIGIN_ENU_M
    assert math.hypot(he - start_e, hn - start_n) < 0.3, (he, hn)  # home: the start
    assert math.hypot(e - start_e, n - start_n) < 0.3, (e, n)  # position: also the start
    end_e, end_n = flight.end_east_north_m
    last_e, last_n = WAYPOINTS_ENU_M[-1]
    assert flight.finished is True
    assert math.hypot(end_e - last_e, end_n - last_n) < ACCEPTANCE_RADIUS_M, (end_e, end_n)


def loiter_mission_items() -> list[MissionItem]:
    """Home placeholder, speed, a LOITER_TIME (3 s) and a LOITER_TURNS (one turn of
    1.5 m radius, counter-clockwise) between two waypoints."""
    def located(seq: int, command: int, e: float, n: float, p1: float = 0.0,
                p3: float = 0.0) -> MissionItem:
        lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, *HOME)
        return MissionItem(seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, command, 0, 1, p1, 0.0, p3,
                           0.0, round(float(lat) * 1e7), round(float(lon) * 1e7), 0.0,
                           M.MAV_MISSION_TYPE_MISSION)

    items = mission_items()[:2]  # home placeholder, DO_CHANGE_SPEED
    items.append(located(2, M.MAV_CMD_NAV_LOITER_TIME, 4.0, 0.0, p1=3.0))
    items.append(located(3, M.MAV_CMD_NAV_LOITER_TURNS, 4.0, 3.0, p1=1.0, p3=-1.5))
    items.append(located(4, M.MAV_CMD_NAV_WAYPOINT, 0.0, 3.0))
    return items


def test_mavsdk_mission_with_loiter_items_runs_to_completion_then_goto_and_hold(rig):
    """mission_raw with LOITER_TIME and LOITER_TURNS to completion; then
    action.goto_location (GUIDED via MAVSDK's "Offboard" mapping, DO_REPOSITION) arrives
    within WP_RADIUS, and action.hold keeps the boat there in HOLD."""
    async def body(system: System):
        tel, action, mission = (TelemetryAsync(system), ActionAsync(system),
                                MissionRawAsync(system))
        await mission.upload_mission(loiter_mission_items())
        await wait_armable(tel)
        await action.arm()
        await mission.start_mission()
        done = await first_match(mission.subscribe_mission_progress(),
                                 lambda p: p.total > 0 and p.current == p.total, 60.0,
                                 "mission progress current == total")
        finished = await finished_soon(mission)
        lat, lon, _ = pymap3d.enu2geodetic(6.0, 6.0, 0.0, *HOME)
        await action.goto_location(float(lat), float(lon), HOME[2], math.nan)
        mode = await first_match(tel.subscribe_flight_mode(),
                                 lambda m: m == FlightMode.OFFBOARD, 3.0, "GUIDED")
        there = await first_match(
            tel.subscribe_position(),
            lambda p: math.dist(enu_of(p.latitude_deg, p.longitude_deg), (6.0, 6.0)) < 0.5,
            40.0, "position within WP_RADIUS of the go-to target")  # wall s: slack for load
        await action.hold()
        held = await first_match(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD,
                                 3.0, "HOLD")
        await asyncio.sleep(2.0)  # about 20 s of the boat's clock in lockstep
        later = await first_match(tel.subscribe_position(), lambda p: True, 3.0, "position")
        await action.disarm()
        return done, finished, mode, there, held, later

    done, finished, mode, there, held, later = run_gcs(rig, body)
    assert (done.current, done.total, finished) == (5, 5, True)
    assert (mode, held) == (FlightMode.OFFBOARD, FlightMode.HOLD)
    hold_drift = math.dist(enu_of(there.latitude_deg, there.longitude_deg),
                           enu_of(later.latitude_deg, later.longitude_deg))
    assert hold_drift < 0.5, f"moved {hold_drift:.2f} m in HOLD"
