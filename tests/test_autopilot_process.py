"""roboboat-autopilot as a real process on real sockets, talked to by pymavlink clients,
against the real `python -m sitl.cli --lockstep` (docs/links.md).

Each test starts its own processes on random free loopback ports; the GCS client
connects over the TCP server, as QGroundControl/MAVProxy can.
"""

from __future__ import annotations

import math
import os
import select
import socket
import subprocess
import sys
import time
from pathlib import Path

import pymap3d
import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil

from rehearsal.processes import free_port

pytestmark = pytest.mark.process  # starts processes (tests/conftest.py)

M = mavutil.mavlink
REPO = Path(__file__).resolve().parents[1]
HOME = (46.45, 6.6, 372.0)  # contract default home (sitl --home)
NAN = float("nan")


class Stack:
    """roboboat-autopilot (+ optionally roboboat-sitl --lockstep) on free ports."""

    def __init__(self, tmp: Path, sitl_args: list[str] | None = None, with_sitl: bool = True,
                 udp_out: int | None = None):
        self.tmp = tmp
        self.udp_out = udp_out  # a UDP ground station's port (--out), else --no-udp-out
        self.sim_port = free_port()
        self.tcp_port = free_port("tcp")
        self.procs: list[subprocess.Popen] = []
        self.sitl_args = sitl_args or []
        self.with_sitl = with_sitl
        self.conn = None

    def start(self) -> Stack:
        if self.with_sitl:
            self.procs.append(subprocess.Popen(
                [sys.executable, "-m", "sitl.cli", "--lockstep", "--sim-port",
                 str(self.sim_port), "--status-interval", "0", "--no-noise",
                 "--log-dir", str(self.tmp / "sitl"), *self.sitl_args],
                cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        ap = subprocess.Popen(
            [sys.executable, "-m", "autopilot.cli", "--sim-port", str(self.sim_port),
             "--tcp-port", str(self.tcp_port),
             *(["--out", f"udp:127.0.0.1:{self.udp_out}"] if self.udp_out else ["--no-udp-out"]),
             "--params-file", str(self.tmp / "params.toml"), "--log-dir", str(self.tmp / "ap")],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        self.procs.append(ap)
        ready, _, _ = select.select([ap.stdout], [], [], 20.0)
        line = ap.stdout.readline() if ready else ""
        assert line.startswith("READY"), f"autopilot did not start: {line!r}"
        self.conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{self.tcp_port}",
                                               source_system=255, source_component=190)
        assert self.conn.wait_heartbeat(timeout=10) is not None
        return self

    def stop(self) -> None:
        if self.conn is not None:
            self.conn.close()
        for p in self.procs:
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            if p.stdout is not None:
                p.stdout.close()

    def __enter__(self) -> Stack:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # --- client helpers -------------------------------------------------------------
    def command(self, cmd: int, *params: float, confirmation: int = 0) -> None:
        p = [*params, 0, 0, 0, 0, 0, 0, 0][:7]
        self.conn.mav.command_long_send(1, 1, cmd, confirmation, *p)

    def collect(self, types: list[str], seconds: float) -> list:
        out, end = [], time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            m = self.conn.recv_match(type=types, blocking=True, timeout=left)
            if m is not None:
                out.append(m)
        return out

    def command_ack(self, cmd: int, *params: float, timeout: float = 3.0):
        self.command(cmd, *params)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
            if m is not None and m.command == cmd:
                return m
        raise AssertionError(f"no COMMAND_ACK for {cmd}")

    def wait(self, type_: str, cond=lambda m: True, timeout: float = 10.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.conn.recv_match(type=type_, blocking=True, timeout=0.5)
            if m is not None and cond(m):
                return m
        raise AssertionError(f"no {type_} matching within {timeout} s")

    def wait_prearm_ok(self, timeout: float = 10.0):
        return self.wait("SYS_STATUS", lambda m: m.onboard_control_sensors_health
                         & M.MAV_SYS_STATUS_PREARM_CHECK, timeout)

    def upload(self, items: list) -> int:
        self.conn.mav.mission_count_send(1, 1, len(items), M.MAV_MISSION_TYPE_MISSION)
        while True:
            m = self.conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST",
                                           "MISSION_ACK"], blocking=True, timeout=5)
            assert m is not None, "mission upload stalled"
            if m.get_type() == "MISSION_ACK":
                return m.type
            self.conn.mav.send(items[m.seq])

    def set_param(self, name: str, value: float):
        self.conn.mav.param_set_send(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
        return self.wait("PARAM_VALUE", lambda m: m.param_id == name, 5)


def wp(seq: int, x_m: float, y_m: float, radius_m: float = 0.5, yaw_deg: float = NAN):
    lat, lon, _ = pymap3d.enu2geodetic(x_m, y_m, 0.0, *HOME)
    return M.MAVLink_mission_item_int_message(
        1, 1, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
        0, radius_m, 0, yaw_deg, round(lat * 1e7), round(lon * 1e7), 0, 0)


def speed_item(seq: int, speed_mps: float):
    return M.MAVLink_mission_item_int_message(
        1, 1, seq, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, 0, 1,
        1, speed_mps, -1, 0, 0, 0, 0, 0)


# Home, speed 1 m/s, an 8 m x 6 m U: nav items are 2, 3, 4.
U_MISSION = [wp(0, 0, 0), speed_item(1, 1.0), wp(2, 8, 0), wp(3, 8, 6), wp(4, 0, 6)]


@pytest.fixture
def stack(tmp_path):
    with Stack(tmp_path) as s:
        yield s


def test_heartbeat_identifies_surface_boat_ardupilot_custom_mode_and_armed_bit(stack):
    hb = stack.wait("HEARTBEAT")
    assert (hb.type, hb.autopilot, hb.custom_mode) == (11, 3, 0)  # MANUAL
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    stack.wait_prearm_ok()
    assert stack.command_ack(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    hb = stack.wait("HEARTBEAT", timeout=3)  # the extra heartbeat right after arming
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def test_autopilot_version_on_request_message_148_and_on_520(stack):
    for cmd, params in ((M.MAV_CMD_REQUEST_MESSAGE, (148,)),
                        (M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, (1,))):
        stack.command(cmd, *params)
        v = stack.wait("AUTOPILOT_VERSION", timeout=3)
        assert (v.flight_sw_version >> 24, (v.flight_sw_version >> 16) & 0xFF) == (4, 5)
        for cap in (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2, M.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
                    M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                    M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST):
            assert v.capabilities & cap


def test_home_position_is_the_first_gps_fix_via_242_and_get_home_position(stack):
    stack.wait_prearm_ok()
    for cmd, params in ((M.MAV_CMD_REQUEST_MESSAGE, (242,)), (M.MAV_CMD_GET_HOME_POSITION, ())):
        stack.command(cmd, *params)
        h = stack.wait("HOME_POSITION", timeout=3)
        assert h.latitude == pytest.approx(HOME[0] * 1e7, abs=2)  # 1e-7 deg ~ 1 cm
        assert h.longitude == pytest.approx(HOME[1] * 1e7, abs=2)
        assert h.altitude == pytest.approx(HOME[2] * 1000, abs=100)


def test_every_command_gets_exactly_one_ack_and_unknown_is_unsupported(stack):
    stack.wait_prearm_ok()
    sent = {
        M.MAV_CMD_REQUEST_MESSAGE: (148,),
        M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: (1,),
        M.MAV_CMD_GET_HOME_POSITION: (),
        M.MAV_CMD_SET_MESSAGE_INTERVAL: (M.MAVLINK_MSG_ID_ATTITUDE, 200_000),
        M.MAV_CMD_DO_SET_MODE: (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0),
        M.MAV_CMD_COMPONENT_ARM_DISARM: (0,),  # already disarmed: accepted no-op
        M.MAV_CMD_MISSION_START: (),  # no plan: denied
        M.MAV_CMD_DO_SET_MISSION_CURRENT: (1,),  # no mission: denied
        M.MAV_CMD_NAV_LAND: (),  # not a boat command
    }
    for cmd, params in sent.items():
        stack.command(cmd, *params)
    acks = stack.collect(["COMMAND_ACK"], 1.0)
    counts = {cmd: sum(a.command == cmd for a in acks) for cmd in sent}
    assert counts == dict.fromkeys(sent, 1)
    result = {a.command: a.result for a in acks}
    assert result[M.MAV_CMD_NAV_LAND] == M.MAV_RESULT_UNSUPPORTED
    assert result[M.MAV_CMD_COMPONENT_ARM_DISARM] == M.MAV_RESULT_ACCEPTED
    assert result[M.MAV_CMD_MISSION_START] == M.MAV_RESULT_DENIED
    assert all(a.target_system == 255 and a.target_component == 190 for a in acks)


def test_mode_auto_refused_without_plan_with_statustext(stack):
    stack.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10)
    msgs = stack.collect(["COMMAND_ACK", "STATUSTEXT", "HEARTBEAT"], 1.0)
    acks = [m for m in msgs if m.get_type() == "COMMAND_ACK"]
    assert [a.result for a in acks] == [M.MAV_RESULT_DENIED]
    assert any("AUTO refused" in m.text for m in msgs if m.get_type() == "STATUSTEXT")
    assert all(m.custom_mode == 0 for m in msgs if m.get_type() == "HEARTBEAT")


def test_arming_refused_with_statustext_when_no_sim_link(tmp_path):
    with Stack(tmp_path, with_sitl=False) as s:
        s.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        msgs = s.collect(["COMMAND_ACK", "STATUSTEXT", "HEARTBEAT"], 1.0)
        acks = [m for m in msgs if m.get_type() == "COMMAND_ACK"]
        assert [a.result for a in acks] == [M.MAV_RESULT_FAILED]
        texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
        assert any(t.startswith("PreArm: no simulator link") for t in texts)
        assert not any(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
                       for m in msgs if m.get_type() == "HEARTBEAT")


def test_set_message_interval_changes_the_wall_clock_rate(tmp_path):
    with Stack(tmp_path, with_sitl=False) as s:  # SYS_STATUS needs no simulator
        assert s.command_ack(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_SYS_STATUS,
                             100_000).result == M.MAV_RESULT_ACCEPTED  # 10 Hz
        s.collect(["SYS_STATUS"], 0.3)
        n10 = len(s.collect(["SYS_STATUS"], 2.0))
        s.command_ack(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_SYS_STATUS, 500_000)
        s.collect(["SYS_STATUS"], 0.6)
        n2 = len(s.collect(["SYS_STATUS"], 2.0))
        assert n10 / 2.0 == pytest.approx(10.0, abs=1.5)
        assert n2 / 2.0 == pytest.approx(2.0, abs=0.6)


def test_malformed_packets_are_dropped_counted_and_the_link_keeps_working(tmp_path):
    with Stack(tmp_path, with_sitl=False) as s:
        good = M.MAVLink_param_request_read_message(1, 1, b"LOS_TLAT", -1).pack(
            M.MAVLink(None, srcSystem=255, srcComponent=190))
        corrupt = bytearray(good)
        corrupt[-1] ^= 0xFF  # bad CRC
        s.conn.write(bytes(corrupt) + b"\x00garbage\x00")
        time.sleep(0.1)
        s.conn.write(good)
        v = s.wait("PARAM_VALUE", lambda m: m.param_id == "LOS_TLAT", 3)
        assert v.param_value == pytest.approx(5.0)
        st = s.wait("SYS_STATUS", lambda m: m.errors_comm >= 1, 3)
        assert st.errors_comm >= 1


def start_u_mission(stack: Stack) -> None:
    assert stack.upload(U_MISSION) == M.MAV_MISSION_ACCEPTED
    stack.wait_prearm_ok()
    assert stack.command_ack(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                             10).result == M.MAV_RESULT_ACCEPTED
    assert stack.command_ack(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED


def run_to_completion(stack: Stack, timeout_s: float = 40.0) -> tuple[list[int], list[str], object]:
    reached, texts = [], []
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = stack.conn.recv_match(type=["MISSION_ITEM_REACHED", "MISSION_CURRENT", "STATUSTEXT"],
                                  blocking=True, timeout=1.0)
        if m is None:
            continue
        if m.get_type() == "MISSION_ITEM_REACHED":
            reached.append(m.seq)
        elif m.get_type() == "STATUSTEXT":
            texts.append(m.text)
        elif m.mission_state == M.MISSION_STATE_COMPLETE:
            return reached, texts, m
    raise AssertionError(f"mission did not complete; reached {reached}, texts {texts}")


def test_waypoint_mission_runs_in_auto_to_completion_in_lockstep(stack):
    start_u_mission(stack)
    t_wall0 = time.monotonic()
    reached, _texts, done = run_to_completion(stack)
    wall_s = time.monotonic() - t_wall0
    assert reached == [2, 3, 4]  # one MISSION_ITEM_REACHED per nav item, in order
    assert (done.seq, done.total, done.mission_state) == (4, 4, M.MISSION_STATE_COMPLETE)
    pos = stack.wait("LOCAL_POSITION_NED", timeout=3)
    assert math.hypot(pos.y - 0.0, pos.x - 6.0) < 0.5  # ENU (0, 6) = NED (6, 0)
    # 22 m at 1 m/s with 0.2 m/s^2 ramps: > 25 s simulated; lockstep runs faster than that
    assert pos.time_boot_ms / 1000.0 > 25.0
    assert wall_s < pos.time_boot_ms / 1000.0


def test_stream_rates_stay_on_the_wall_clock_during_a_fast_lockstep_run(stack):
    stack.conn.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA1, 4, 1)
    start_u_mission(stack)
    stack.wait("MISSION_ITEM_REACHED", timeout=20)
    att = stack.collect(["ATTITUDE"], 1.5)
    sim_span_s = (att[-1].time_boot_ms - att[0].time_boot_ms) / 1000.0
    wall_span_s = 1.5
    assert len(att) / wall_span_s == pytest.approx(4.0, abs=1.5)  # 4 Hz asked, wall clock
    # sim time runs faster than the wall (≈ 10× alone; ≥ 1.5× on a loaded 2-core machine)
    assert sim_span_s > 1.5 * wall_span_s * (len(att) - 1) / len(att)


PID_GAINS = ("PID_X_P", "PID_X_I", "PID_X_D", "PID_Y_P", "PID_Y_I", "PID_Y_D",
             "PID_PSI_P", "PID_PSI_I", "PID_PSI_D")


def servo_pwm(stack: Stack) -> list[int]:
    stack.collect(["SERVO_OUTPUT_RAW"], 0.3)  # drop samples from before the change
    servo = stack.wait("SERVO_OUTPUT_RAW", timeout=3)
    return [getattr(servo, f"servo{k}_raw") for k in range(1, 5)]


def test_param_set_changes_the_loop_and_out_of_range_is_refused(stack):
    refused = stack.set_param("PID_X_P", -5.0)
    assert refused.param_value == pytest.approx(4477.0)  # old value kept
    for name in (*PID_GAINS, "FF_ENABLE"):
        assert stack.set_param(name, 0.0).param_value == 0.0
    start_u_mission(stack)
    # zero gains, no feed-forward: zero wrench, the ESCs stay at neutral, the boat idles
    assert servo_pwm(stack) == [1500] * 4
    pos = stack.wait("LOCAL_POSITION_NED", timeout=3)
    assert pos.time_boot_ms > 2000 and math.hypot(pos.x, pos.y) < 0.05
    # a position gain set while the plan runs acts at once: the reference is ahead
    assert stack.set_param("PID_X_P", 4477.0).param_value == pytest.approx(4477.0)
    assert max(abs(p - 1500) for p in servo_pwm(stack)) > 20


def _param_values(conn, name: str) -> list[float]:
    """Every PARAM_VALUE for `name` already received on conn (drained, not waited for)."""
    out = []
    while (m := conn.recv_match(type="PARAM_VALUE", blocking=False)) is not None:
        if m.param_id == name:
            out.append(m.param_value)
    return out


def test_an_accepted_param_set_reaches_every_ground_station_once(tmp_path):
    """Ground stations on TCP, at the UDP --out address, and on UDP from another address:
    whoever sets a parameter gets one PARAM_VALUE, every other ground station gets the
    same value unasked (ArduPilot's notify goes to every active channel); a refused set
    is answered to the setter only, with the old value."""
    out_port = free_port()
    with Stack(tmp_path, with_sitl=False, udp_out=out_port) as st:
        other = mavutil.mavlink_connection(f"tcp:127.0.0.1:{st.tcp_port}", source_system=254)
        at_out = mavutil.mavlink_connection(f"udpin:127.0.0.1:{out_port}", source_system=253)
        try:
            assert other.wait_heartbeat(timeout=10) is not None
            assert at_out.wait_heartbeat(timeout=10) is not None  # learns the vehicle's port
            # a fourth, writing to the vehicle's --out socket from another address
            vehicle_port = next(iter(at_out.clients))[1]  # where its datagrams come from
            side = mavutil.mavlink_connection(f"udpout:127.0.0.1:{vehicle_port}",
                                              source_system=252)
            stations = (st.conn, other, at_out, side)

            def values(name: str) -> list[list[float]]:
                time.sleep(1.0)
                return [_param_values(c, name) for c in stations]

            values("WP_SPEED")  # drain
            st.conn.mav.param_set_send(1, 1, b"WP_SPEED", 1.5, M.MAV_PARAM_TYPE_REAL32)
            # the side station hears only answers to itself (it is not an --out)
            assert values("WP_SPEED") == [[pytest.approx(1.5)]] * 3 + [[]]
            at_out.mav.param_set_send(1, 1, b"WP_SPEED", 2.0, M.MAV_PARAM_TYPE_REAL32)
            assert values("WP_SPEED") == [[pytest.approx(2.0)]] * 3 + [[]]
            side.mav.param_set_send(1, 1, b"WP_SPEED", 2.5, M.MAV_PARAM_TYPE_REAL32)
            assert values("WP_SPEED") == [[pytest.approx(2.5)]] * 4  # --out still told
            st.conn.mav.param_set_send(1, 1, b"WP_SPEED", -3.0, M.MAV_PARAM_TYPE_REAL32)
            assert values("WP_SPEED") == [[pytest.approx(2.5)], [], [], []]  # refused
            side.close()
        finally:
            other.close()
            at_out.close()


def test_dead_thruster_detected_from_esc_telemetry_and_mission_still_completes(tmp_path):
    with Stack(tmp_path, sitl_args=["--fault", "1:dead@0"]) as s:
        start_u_mission(s)
        reached, texts, done = run_to_completion(s, timeout_s=60)
        assert any(t.startswith("thruster 1 failed") for t in texts)
        assert reached == [2, 3, 4]
        assert done.mission_state == M.MISSION_STATE_COMPLETE
        status = (tmp_path / "ap" / "statustext.csv").read_text()
        assert "thruster 1 failed" in status


def test_boat_started_off_the_frame_origin_reports_its_true_position_and_home(tmp_path):
    """Home is the first fix (where the boat starts); positions and waypoints use the
    local frame's own origin, so an offset start is not counted twice."""
    with Stack(tmp_path, sitl_args=["--start=4,-3,0,0,0,0"]) as s:
        s.wait_prearm_ok()
        s.command(M.MAV_CMD_GET_HOME_POSITION)  # not streamed, as on ArduPilot: asked for
        home = s.wait("HOME_POSITION", timeout=10)
        pos = s.wait("GLOBAL_POSITION_INT", timeout=10)
        he, hn, _ = pymap3d.geodetic2enu(home.latitude / 1e7, home.longitude / 1e7, HOME[2],
                                         *HOME)
        e, n, _ = pymap3d.geodetic2enu(pos.lat / 1e7, pos.lon / 1e7, HOME[2], *HOME)
        assert math.hypot(he - 4.0, hn + 3.0) < 0.05
        assert math.hypot(e - 4.0, n + 3.0) < 0.05


def _port_free(port: int, kind: int) -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def test_started_with_no_arguments_they_find_each_other_and_run_in_real_time(tmp_path):
    """`roboboat-sitl` and `roboboat-autopilot` with no arguments, as ArduPilot SITL:
    sim link on UDP 4560, GCS on TCP 5760 and UDP out to 127.0.0.1:14550, real time."""
    if not (_port_free(4560, socket.SOCK_DGRAM) and _port_free(5760, socket.SOCK_STREAM)
            and _port_free(14550, socket.SOCK_DGRAM)):
        pytest.skip("a default port (4560/udp, 5760/tcp, 14550/udp) is in use here")
    bindir = Path(sys.executable).parent
    cmds = [[str(bindir / name)] if (bindir / name).exists() else [sys.executable, "-m", mod]
            for name, mod in (("roboboat-sitl", "sitl.cli"),
                              ("roboboat-autopilot", "autopilot.cli"))]
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 14550))  # where QGroundControl / MAVProxy listen
    listener.settimeout(0.5)
    procs = [subprocess.Popen(c, cwd=tmp_path, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL) for c in cmds]
    try:
        parser = mavutil.mavlink.MAVLink(None)
        parser.robust_parsing = True
        udp_hb = None
        deadline = time.monotonic() + 20.0
        while udp_hb is None and time.monotonic() < deadline:
            try:
                data = listener.recv(65535)
            except TimeoutError:
                continue
            udp_hb = next((m for m in parser.parse_buffer(data) or []
                           if m.get_type() == "HEARTBEAT"), None)
        assert udp_hb is not None, "no HEARTBEAT on UDP 14550"
        assert udp_hb.type == M.MAV_TYPE_SURFACE_BOAT
        assert udp_hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
        conn = mavutil.mavlink_connection("tcp:127.0.0.1:5760", source_system=255,
                                          source_component=190)
        try:
            assert conn.wait_heartbeat(timeout=10) is not None
            conn.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_POSITION, 10, 1)
            # the autopilot's clock is the simulator's: it runs at the wall clock's pace
            first = conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=10)
            assert first is not None, "no position: the autopilot did not find the sitl"
            w0 = time.monotonic()
            time.sleep(3.0)
            last = None  # the newest position queued meanwhile (streams: several Hz)
            while (m := conn.recv_match(type="LOCAL_POSITION_NED", blocking=False)) is not None:
                last = m
            wall = time.monotonic() - w0
            assert last is not None
            rate = (last.time_boot_ms - first.time_boot_ms) / 1000.0 / wall
            assert 0.8 < rate < 1.2, f"{rate:.2f} sim s per wall s"
        finally:
            conn.close()
    finally:
        listener.close()
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                assert p.wait(10) == 0
            except subprocess.TimeoutExpired:
                p.kill()
                raise
