"""roboboat-sitl as a real process on real UDP (127.0.0.1, free ports), driven by
tests/sim_peer.py acting as the autopilot (the sim link: links.sim, docs/links.md)."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

import links.sim as sim_contract
from sitl.battery import nominal_voltage_v
from sitl.environment import Environment, Flow
from sitl.frames import (
    R_ned_frd,
    enu_to_geodetic,
    enu_to_geodetic_quadratic,
    geodetic_quadratic_map,
    planar_truth,
    quaternion_ned_frd,
    quaternion_of_rotation,
)
from sitl.sensors import Home, SensorNoise, SensorSuite, sample_truth
from sitl.sim_link import EscSample, Frame, SimLink, controls_to_pwm
from sitl.simulator import Simulator
from sitl.state_index import DISTURBANCE, State, Supply
from sitl.thrust_curve import load_t200_table
from sitl.truth_log import COLUMNS, load_truth_csv
from sitl.vessel import load_vessel
from tests.sim_peer import SimPeer

REPO = Path(__file__).resolve().parents[1]
PWM_FWD = [1700.0, 1700.0, 1700.0, 1700.0]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class SitlProcess:
    """`python -m sitl.cli` with its stderr lines timestamped on arrival (wall clock)."""

    def __init__(self, *args: str, log_dir: Path | None = None,
                 env: dict[str, str] | None = None) -> None:
        self.port = free_udp_port()
        cmd = [sys.executable, "-m", "sitl.cli", "--sim-port", str(self.port), *args]
        if log_dir is not None:
            cmd += ["--log-dir", str(log_dir)]
        self.log_dir = log_dir
        self.proc = subprocess.Popen(cmd, cwd=REPO, stderr=subprocess.PIPE, text=True,
                                     env=os.environ | {"PYTHONUNBUFFERED": "1"} | (env or {}))
        self.lines: list[tuple[float, str]] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.wait_line("roboboat-sitl:", 30.0)

    def _read(self) -> None:
        for line in self.proc.stderr:
            self.lines.append((time.perf_counter(), line.rstrip()))

    def wait_line(self, text: str, timeout_s: float) -> tuple[float, str]:
        end = time.perf_counter() + timeout_s
        while time.perf_counter() < end:
            for t, line in list(self.lines):
                if text in line:
                    return t, line
            if self.proc.poll() is not None and not self._reader.is_alive():
                break
            time.sleep(0.01)
        raise AssertionError(f"no stderr line with {text!r}; got:\n" +
                             "\n".join(line for _, line in self.lines))

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        rc = self.proc.wait(15)
        self._reader.join(5)
        return rc

    def summary(self) -> dict:
        return json.loads((self.log_dir / "sitl_summary.json").read_text())


def connect(sitl: SitlProcess) -> tuple[SimPeer, object]:
    """A peer that has said hello and received the (repeated) t = 0 frame."""
    peer = SimPeer(sitl.port)
    peer.heartbeat()
    f = peer.next_frame(3.0)
    assert f is not None, "no frame from the sitl after a heartbeat"
    return peer, f


def drive(peer: SimPeer, first, n: int, pwm_of=lambda k: PWM_FWD) -> list:
    """Answer n frames in lockstep, starting with `first`; return the frames received."""
    frames, f = [first], first
    for k in range(n):
        peer.answer(f.time_usec, pwm_of(k))
        f = peer.next_frame(3.0)
        assert f is not None, f"lockstep stalled after {k} answers"
        frames.append(f)
    return frames


# ---- lockstep ---------------------------------------------------------------------------
@pytest.mark.process
def test_lockstep_t0_frame_repeats_at_10hz_then_one_10ms_frame_per_actuator_message(tmp_path):
    sitl = SitlProcess("--lockstep", "--no-noise", log_dir=tmp_path)
    try:
        peer, _ = connect(sitl)
        waiting = peer.frames_for(1.0)
        assert all(f.time_usec == 0 for f in waiting)
        assert 7 <= len(waiting) <= 13, f"t=0 frame re-sent {len(waiting)}x in 1 s, want ~10"
        frames = drive(peer, waiting[-1], 50)
        times = [f.time_usec for f in frames]
        assert times == [10_000 * k for k in range(51)]  # exactly one 10 ms frame per answer
        # without actuator messages time stands still: no frame at all (0.5 s < timeout 1 s)
        assert peer.frames_for(0.5) == []
        f = drive(peer, frames[-1], 1)[-1]
        assert f.time_usec == 510_000
    finally:
        assert sitl.stop() == 0
    # started without --profile the simulator runs the damped `realistic` hull
    assert sitl.summary()["vessel_profile"] == "realistic"


def _pwm_sequence(k: int) -> list[float]:
    """A PWM programme that moves and turns the boat (differential thrust)."""
    a = 250.0 * math.sin(k / 25.0)
    return [1500.0 + a, 1650.0, 1650.0 - a, 1500.0]


@pytest.fixture(scope="module")
def lockstep_runs(tmp_path_factory):
    """Three 3 s lockstep runs with a 15 N disturbance: seed 7 twice, seed 8 once."""
    out = {}
    for name, seed in (("a", 7), ("b", 7), ("c", 8)):
        d = tmp_path_factory.mktemp(f"run_{name}")
        sitl = SitlProcess("--lockstep", "--seed", str(seed), "--disturbance", "15,0.5",
                           "--duration", "3", "--start", "0,0,30,0.3,0,0", log_dir=d)
        peer, f0 = connect(sitl)
        frames = drive(peer, f0, 299, _pwm_sequence)
        peer.answer(frames[-1].time_usec, _pwm_sequence(299))  # the last one: t = 2.99 s
        assert sitl.proc.wait(15) == 0  # --duration: exits by itself after 300 frames
        sitl.stop()
        out[name] = (d, frames)
    return out


@pytest.mark.process
def test_a_cold_numba_cache_compiles_before_the_first_frame_not_after_it(tmp_path):
    """A fresh install has no compiled kernels: the sitl steps a scratch boat before any
    frame goes out, so the run itself never stalls (a ~3.5 s first step looked like a dead
    simulator to the autopilot's sim link failsafe)."""
    sitl = SitlProcess("--lockstep", "--status-interval", "0",
                       env={"NUMBA_CACHE_DIR": str(tmp_path / "numba")})
    try:
        peer, first = connect(sitl)
        t0 = time.perf_counter()
        frames = drive(peer, first, 5)
        assert time.perf_counter() - t0 < 1.0  # five lockstep frames, nothing to compile
        assert [f.time_usec for f in frames] == [k * 10_000 for k in range(6)]
        assert any((tmp_path / "numba").rglob("*.nbi"))  # it did compile, into the cache
    finally:
        sitl.stop()


@pytest.mark.process
def test_two_lockstep_runs_same_seed_identical_truth_logs_other_seed_differs(lockstep_runs):
    (da, _), (db, _), (dc, _) = lockstep_runs["a"], lockstep_runs["b"], lockstep_runs["c"]
    ta, tc = load_truth_csv(da / "truth.csv"), load_truth_csv(dc / "truth.csv")
    assert len(ta["t_s"]) == 300
    np.testing.assert_array_equal(np.rint(ta["t_s"] * 1e6), np.arange(300) * 10_000)
    assert (da / "truth.csv").read_bytes() == (db / "truth.csv").read_bytes()
    fd_diff = np.hypot(ta["fdx_n"] - tc["fdx_n"], ta["fdy_n"] - tc["fdy_n"])
    assert fd_diff.max() > 1.0  # another seed, another disturbance (bound 15 N)
    pos_diff = np.hypot(ta["x_m"] - tc["x_m"], ta["y_m"] - tc["y_m"])
    assert pos_diff[-1] > 1e-4
    # the PWM column is what the peer sent for that frame
    np.testing.assert_allclose(ta["pwm1_us"], [_pwm_sequence(k)[0] for k in range(300)],
                               atol=1e-3)


@pytest.mark.process
def test_odometry_matches_truth_log_within_float32(lockstep_runs):
    d, frames = lockstep_runs["a"]
    tr = load_truth_csv(d / "truth.csv")
    odo = [f.msgs["ODOMETRY"] for f in frames[:300]]
    assert all(o.time_usec == f.time_usec for o, f in zip(odo, frames, strict=False))
    assert all(o.frame_id == o.child_frame_id == mavlink.MAV_FRAME_LOCAL_NED for o in odo)
    n = np.array([o.x for o in odo])
    e = np.array([o.y for o in odo])
    vn = np.array([o.vx for o in odo])
    ve = np.array([o.vy for o in odo])
    # 3-1-2 psi is the heading of the hull's transverse axis (R_NB e_y is horizontal):
    # the starboard axis (FRD y, column 1 of R from q) points at 180 deg - psi in NED
    w, x, y, z = np.array([o.q for o in odo]).T
    starboard_heading = np.arctan2(1 - 2 * (x * x + z * z), 2 * (x * y - w * z))

    def f32(x):  # float32 precision of the value (plus the truth log's 9 digits)
        return 1.2e-7 * np.maximum(np.abs(x), 1e-3) + 1e-9

    for got, want in ((e, tr["x_m"]), (n, tr["y_m"]), (ve, tr["vx_mps"]), (vn, tr["vy_mps"])):
        assert np.all(np.abs(got - want) <= f32(want)), np.abs(got - want).max()
    d_heading = np.angle(np.exp(1j * (starboard_heading - (math.pi - tr["psi_rad"]))))
    assert np.abs(d_heading).max() < 1e-6  # float32 quaternion
    assert tr["psi_rad"][-1] - tr["psi_rad"][0] != 0.0 and np.abs(n).max() > 0.1  # it moved


# ---- frame content (in process: the encoder and the sensors, decoded by pymavlink) --------
def _decode(link: SimLink, frame: Frame) -> dict:
    rx = mavlink.MAVLink(None)
    out = {}
    for m in link.encode_frame(frame):
        for d in rx.parse_buffer(m.pack(link._mav)) or []:
            out[d.get_type()] = d
    return out


def test_known_orientation_heading_north_east_bow_down_converts_to_ned_frd():
    """psi = 45 deg (CCW from east) is north-east: MAVLink yaw +45 deg; thesis theta = +5 deg
    is bow down: MAVLink pitch -5 deg; 1 m/s ahead is (0.704, 0.704, +0.087) m/s NED."""
    sim = Simulator(dt_s=0.005)
    X = sim.X
    X[0, State.X], X[0, State.Y] = 30.0, 40.0  # 30 m east, 40 m north of home
    X[0, State.THETA], X[0, State.PSI], X[0, State.U] = math.radians(5.0), math.radians(45.0), 1.0
    home = Home()
    sensors = SensorSuite(SensorNoise.none(), home, seed=0)
    truth = sample_truth(sim, 1_230_000)
    frame = Frame(truth, sensors.imu(truth), sensors.gps(truth), True,
                  sensors.geodetic(truth.pos_ned_m))
    link = SimLink("127.0.0.1", 0)
    try:
        m = _decode(link, frame)
    finally:
        link.close()
    assert list(m)[-1] == "HIL_SENSOR"  # HIL_SENSOR closes the frame
    o = m["ODOMETRY"]
    w, x, y, z = o.q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(2 * (w * y - z * x))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    assert math.degrees(yaw) == pytest.approx(45.0, abs=1e-4)
    assert math.degrees(pitch) == pytest.approx(-5.0, abs=1e-4)
    assert math.degrees(roll) == pytest.approx(0.0, abs=1e-4)
    c5 = math.cos(math.radians(5.0))
    assert (o.vx, o.vy, o.vz) == pytest.approx(
        (c5 * math.sqrt(0.5), c5 * math.sqrt(0.5), math.sin(math.radians(5.0))), abs=1e-6)
    assert (o.x, o.y) == pytest.approx((40.0, 30.0), abs=1e-5)
    # compass: the home field rotated into the hull
    mag_ned = np.array([0.2154, 0.0094, 0.4232])
    want = R_ned_frd(0.0, math.radians(5.0), math.radians(45.0)).T @ mag_ned
    s = m["HIL_SENSOR"]
    assert (s.xmag, s.ymag, s.zmag) == pytest.approx(tuple(want), abs=1e-6)
    # geodetic position: pymap3d exact, within the 1e-7 deg quantisation
    lat, lon, _ = enu_to_geodetic(30.0, 40.0, float(sim.X[0, State.Z]), home.as_tuple())
    for msg in (m["HIL_GPS"], m["HIL_STATE_QUATERNION"]):
        assert abs(msg.lat * 1e-7 - lat) <= 1.01e-7 and abs(msg.lon * 1e-7 - lon) <= 1.01e-7
    assert m["HIL_GPS"].time_usec == 1_230_000 and m["HIL_GPS"].fix_type == 3


def test_sim_link_speaks_the_links_sim_contract():
    """The sitl end of the link is links.sim: its flag agrees with pymavlink's enum, a full
    frame goes out in FRAME_MESSAGES order from SITL_SYSID/SITL_COMPID, and controls map
    to PWM through control_to_pwm, saturated at the ends, neutral when not finite or
    disarmed."""
    assert sim_contract.ARMED_FLAG == mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    sim = Simulator(dt_s=0.005)
    sensors = SensorSuite(SensorNoise.none(), Home(), seed=0)
    truth = sample_truth(sim, 0)
    n = sim_contract.N_THRUSTERS
    esc = EscSample(np.full(n, 14.0), np.ones(n), np.zeros(n), np.zeros(n), 1)
    frame = Frame(truth, sensors.imu(truth), sensors.gps(truth), True,
                  sensors.geodetic(truth.pos_ned_m), esc)
    link = SimLink("127.0.0.1", 0)
    try:
        rx = mavlink.MAVLink(None)
        msgs = [d for m in link.encode_frame(frame) for d in rx.parse_buffer(m.pack(link._mav))]
    finally:
        link.close()
    assert tuple(m.get_type() for m in msgs) == sim_contract.FRAME_MESSAGES
    assert msgs[-1].get_type() == sim_contract.FRAME_CLOSER
    assert {(m.get_srcSystem(), m.get_srcComponent()) for m in msgs} == {
        (sim_contract.SITL_SYSID, sim_contract.SITL_COMPID)}
    pwm = controls_to_pwm([-1.5, 0.25, math.nan, 1.0] + [0.0] * 12, armed=True)
    assert pwm.tolist() == [sim_contract.PWM_MIN_US, sim_contract.control_to_pwm(0.25),
                            sim_contract.NEUTRAL_PWM_US, sim_contract.PWM_MAX_US]
    assert controls_to_pwm([0.5] * 16, armed=False).tolist() == [
        sim_contract.NEUTRAL_PWM_US] * n


def test_geodetic_map_within_1e9_deg_of_pymap3d_and_fast_quaternion_equals_scipy():
    home = (46.45, 6.6, 372.0)
    coef = geodetic_quadratic_map(home)
    rng = np.random.default_rng(3)
    for e, n in rng.uniform(-1000.0, 1000.0, (50, 2)):
        exact = enu_to_geodetic(e, n, 0.5, home)
        fast = enu_to_geodetic_quadratic(coef, e, n, 0.5)
        assert abs(exact[0] - fast[0]) < 1e-9 and abs(exact[1] - fast[1]) < 1e-9
        assert abs(exact[2] - fast[2]) < 1e-4
    for phi, theta, psi in rng.uniform(-3.1, 3.1, (200, 3)):
        np.testing.assert_allclose(quaternion_of_rotation(R_ned_frd(phi, theta, psi)),
                                   quaternion_ned_frd(phi, theta, psi), atol=1e-12)


@pytest.mark.process
def test_esc_telemetry_dead_thruster_draws_0a_while_commanded_others_draw_current():
    volts = nominal_voltage_v(int(load_vessel().n_cells))  # the 4S pack's rating
    sitl = SitlProcess("--lockstep", "--fault", "1:dead@0", "--supply", repr(volts))
    try:
        peer, f0 = connect(sitl)
        # default GPS noise, yet the first fix (the autopilot's HOME) is the sitl's home
        assert (f0.msgs["HIL_GPS"].lat, f0.msgs["HIL_GPS"].lon) == (464_500_000, 66_000_000)
        frames = drive(peer, f0, 100)
        esc = [f.msgs["ESC_TELEMETRY_1_TO_4"] for f in frames if "ESC_TELEMETRY_1_TO_4" in f.msgs]
        assert len(esc) == 21  # 20 Hz over 1 s of sim time, t = 0 included
        last = esc[-1]
        assert last.current[0] == 0 and last.rpm[0] == 0  # dead, though commanded 1700 us
        assert all(c > 100 for c in last.current[1:])  # > 1 A each (cA)
        assert all(r > 1000 for r in last.rpm[1:])
        assert list(last.voltage) == [round(volts * 100)] * 4  # cV
    finally:
        assert sitl.stop() == 0


# ---- failsafes ----------------------------------------------------------------------
@pytest.mark.process
def test_peer_killed_sitl_notices_within_1s_timeout_pwm_neutral_then_resumes_lockstep(tmp_path):
    sitl = SitlProcess("--lockstep", "--peer-timeout", "1.0", "--status-interval", "0.2",
                       log_dir=tmp_path)
    try:
        peer_proc = subprocess.Popen(
            [sys.executable, "-m", "tests.sim_peer", "--sitl-port", str(sitl.port),
             "--pwm", "1700,1700,1700,1700"], cwd=REPO, stdout=subprocess.PIPE, text=True)
        sitl.wait_line("mode=lockstep", 10.0)
        time.sleep(0.5)
        t_kill = time.perf_counter()
        peer_proc.kill()
        peer_proc.wait(5)
        t_gone, _ = sitl.wait_line("peer gone", 3.0)
        assert 0.9 <= t_gone - t_kill <= 1.3, f"noticed after {t_gone - t_kill:.2f} s"
        time.sleep(1.0)  # free-running in real time with neutral PWM
        status_after = [ln for t, ln in sitl.lines if t > t_gone + 0.5 and "STATUS t=" in ln]
        assert status_after and all("pwm=1500/1500/1500/1500" in ln for ln in status_after)
        # a new autopilot appears: lockstep resumes, one 10 ms frame per answer
        peer, f = connect(sitl)
        frames = drive(peer, f, 20)
        sitl.wait_line("peer back", 2.0)
        dts = np.diff([fr.time_usec for fr in frames[-10:]])
        assert np.all(dts == 10_000)
    finally:
        assert sitl.stop() == 0
    ev = json.loads((tmp_path / "events.json").read_text())
    gone = next(e for e in ev if e["kind"] == "peer_gone")
    tr = load_truth_csv(tmp_path / "truth.csv")
    before = tr["t_s"] < gone["t_s"] - 1e-9
    free = (tr["t_s"] >= gone["t_s"] - 1e-9) & (tr["t_s"] < gone["t_s"] + 0.9)
    assert np.all(tr["pwm1_us"][before][-50:] == 1700.0)
    assert all(np.all(tr[f"pwm{k}_us"][free] == 1500.0) for k in range(1, 5))
    assert free.sum() >= 80  # ~1 s free run in real time: ~100 frames


@pytest.mark.process
def test_realtime_2s_wall_is_2s_sim_and_unrefreshed_pwm_goes_neutral_after_05s(tmp_path):
    sitl = SitlProcess("--speed", "1", log_dir=tmp_path)
    try:
        peer, f = connect(sitl)
        w0, t0 = time.perf_counter(), f.time_usec
        while time.perf_counter() - w0 < 2.0:
            peer.answer(f.time_usec, PWM_FWD)
            f = peer.next_frame(1.0, latest=True)
        w1, t1 = time.perf_counter(), f.time_usec
        t_last_answer = f.time_usec * 1e-6
        peer.answer(f.time_usec, PWM_FWD)
        peer.frames_for(1.0)  # listen without answering
    finally:
        assert sitl.stop() == 0
    rate = (t1 - t0) * 1e-6 / (w1 - w0)
    assert 0.9 <= rate <= 1.1, f"{rate:.3f} sim s per wall s at --speed 1"
    tr = load_truth_csv(tmp_path / "truth.csv")
    after = tr["t_s"] > t_last_answer
    t_neutral = tr["t_s"][after & (tr["pwm1_us"] == 1500.0)][0]
    held = after & (tr["t_s"] < t_neutral)
    assert np.all(tr["pwm1_us"][held] == 1700.0)
    assert 0.45 <= t_neutral - t_last_answer <= 0.6, t_neutral - t_last_answer
    assert np.all(tr["pwm1_us"][tr["t_s"] >= t_neutral] == 1500.0)
    assert sitl.summary()["step_lateness"]["count"] > 500


@pytest.mark.process
def test_moored_hull_holds_its_start_pose_in_a_current_until_armed(tmp_path):
    """--moored (real time): with a 0.3 m/s current and the ESCs commanded while
    disarmed, the hull stays at the --start pose, at rest; the first armed actuator
    message casts it off, and then the current and thrust move it."""
    sitl = SitlProcess("--speed", "4", "--moored", "--current", "0.3,0",
                       "--start", "2,3,30,0,0,0", log_dir=tmp_path)
    try:
        peer, f = connect(sitl)
        w0 = time.perf_counter()
        while time.perf_counter() - w0 < 1.0:  # 4 s of sim time, disarmed
            peer.answer(f.time_usec, PWM_FWD, armed=False)
            f = peer.next_frame(1.0, latest=True)
        t_armed = f.time_usec * 1e-6
        while time.perf_counter() - w0 < 2.0:  # 4 s more, armed
            peer.answer(f.time_usec, PWM_FWD, armed=True)
            f = peer.next_frame(1.0, latest=True)
    finally:
        assert sitl.stop() == 0
    tr = load_truth_csv(tmp_path / "truth.csv")
    moored = tr["t_s"] < t_armed - 0.05
    assert moored.sum() > 300
    for col, want in (("x_m", 2.0), ("y_m", 3.0), ("psi_rad", math.radians(30.0)),
                      ("vx_mps", 0.0), ("vy_mps", 0.0), ("r_radps", 0.0)):
        np.testing.assert_allclose(tr[col][moored], want, atol=1e-9, err_msg=col)
    events = json.loads((tmp_path / "events.json").read_text())
    cast = [e for e in events if e["kind"] == "cast_off"]
    assert len(cast) == 1 and abs(cast[0]["t_s"] - t_armed) < 0.3
    free = tr["t_s"] > cast[0]["t_s"] + 2.0  # equal thrust on all four: the current alone
    drift = np.hypot(tr["x_m"][free] - 2.0, tr["y_m"][free] - 3.0)
    assert drift[0] > 0.1 and drift[-1] > drift[0] + 0.2


@pytest.mark.process
def test_realtime_speed_2_advances_4s_sim_in_2s_wall():
    sitl = SitlProcess("--speed", "2")
    try:
        peer, f = connect(sitl)
        w0, t0 = time.perf_counter(), f.time_usec
        while time.perf_counter() - w0 < 2.0:
            peer.answer(f.time_usec, PWM_FWD)
            f = peer.next_frame(1.0, latest=True)
        rate = (f.time_usec - t0) * 1e-6 / (time.perf_counter() - w0)
    finally:
        assert sitl.stop() == 0
    assert 1.8 <= rate <= 2.2, f"{rate:.3f} sim s per wall s at --speed 2"


# ---- hostile input --------------------------------------------------------------------
@pytest.mark.process
def test_malformed_datagrams_dropped_and_counted_not_a_crash(tmp_path):
    sitl = SitlProcess("--lockstep", log_dir=tmp_path)
    try:
        peer, f = connect(sitl)
        frames = drive(peer, f, 10)
        good = peer.mav.hil_actuator_controls_encode(123, [0.0] * 16, 129, 1).pack(peer.mav)
        bad_crc = good[:-1] + bytes([good[-1] ^ 0xFF])
        other = mavlink.MAVLink(None, 1, 190)
        unexpected = other.command_long_encode(1, 51, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(other)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for data in (b"\x00\x01garbage", good[:15], bad_crc, unexpected):
                s.sendto(data, ("127.0.0.1", sitl.port))
        time.sleep(0.2)
        frames = drive(peer, frames[-1], 10)  # still in lockstep with the real peer
        assert frames[-1].time_usec == 200_000
    finally:
        assert sitl.stop() == 0
    link = sitl.summary()["link"]
    assert (link["malformed"], link["unexpected"]) == (3, 1)
    assert link["unexpected_types"] == {"COMMAND_LONG": 1}
    _, line = sitl.wait_line("SUMMARY", 1.0)
    assert re.search(r"malformed=3 unexpected=1", line)
    with open(tmp_path / "truth.csv") as fh:
        assert tuple(fh.readline().strip().split(",")) == COLUMNS


@pytest.mark.process
def test_lockstep_truth_equals_offline_style_stepping_with_start_prespin_and_fault(tmp_path):
    """The MAVLink path steps exactly as rehearsal/offline.py: initial pose from --start,
    ESC lag states pre-spun to the steady thrust of the first command, the fault applied
    at the first frame with t >= T, PWM held 2 x 5 ms per frame. Replayed in process from
    the logged PWM, every truth column agrees to the log's 9 digits."""
    sitl = SitlProcess("--lockstep", "--seed", "3", "--disturbance", "15", "--current",
                       "0.2,45", "--wind", "2.7,33.7", "--supply", "13", "--start",
                       "1,-2,60,0.4,0.05,0.1", "--prespin", "--fault", "2:dead@0.5",
                       "--duration", "1", "--profile", "thesis", log_dir=tmp_path)
    peer, f = connect(sitl)
    frames = drive(peer, f, 99, _pwm_sequence)
    peer.answer(frames[-1].time_usec, _pwm_sequence(99))
    assert sitl.proc.wait(15) == 0
    sitl.stop()
    assert sitl.summary()["vessel_profile"] == "thesis"  # the hull actually run
    tr = load_truth_csv(tmp_path / "truth.csv")
    pwm = np.column_stack([tr[f"pwm{k}_us"] for k in range(1, 5)])

    env = Environment(Flow(0.2, 45.0), Flow(2.7, 33.7), 15.0)
    sim = Simulator(load_vessel(profile="thesis"), env, seeds=3, dt_s=0.005,
                    fixed_voltage_v=13.0)
    X = sim.X
    X[0, State.X], X[0, State.Y], X[0, State.PSI] = 1.0, -2.0, math.radians(60.0)
    X[0, State.U], X[0, State.V], X[0, State.R] = 0.4, 0.05, 0.1
    rows = []
    for k in range(100):
        if k * 0.01 >= 0.5:
            sim.set_fault(1, "dead")
        truth = planar_truth(sim.X)[0]
        if k == 0:
            sim.thrust_n[0] = [load_t200_table().thrust_at(p, 13.0) for p in pwm[0]]
        sim.step(pwm[k], 2)
        rows.append([*truth, *sim.thrust_n[0], *sim.U[0, DISTURBANCE], sim.voltage_v[0],
                     sim.supply[0, Supply.CURRENT_A]])
    want = np.array(rows)
    cols = ["x_m", "y_m", "psi_rad", "vx_mps", "vy_mps", "r_radps", "f1_n", "f2_n", "f3_n",
            "f4_n", "fdx_n", "fdy_n", "voltage_v", "current_a"]
    got = np.column_stack([tr[c] for c in cols])
    np.testing.assert_allclose(got, want, rtol=2e-8, atol=1e-7)
    assert np.all(tr["f2_n"][tr["t_s"] >= 0.5] == 0.0) and tr["f2_n"][0] != 0.0


def test_gps_error_starts_at_0_and_wanders_with_the_configured_sigma():
    """Gauss-Markov GPS error: 0 at the first fix, stationary 1-sigma gps_pos_m."""
    sim = Simulator(dt_s=0.005)
    sensors = SensorSuite(SensorNoise(gps_pos_m=0.5, gps_tau_s=1.0), Home(), seed=4)
    err_n = []
    for k in range(3000):  # 10 minutes of 5 Hz fixes, boat at rest at home
        g = sensors.gps(sample_truth(sim, k * 200_000))
        err_n.append((g.lat_deg - 46.45) * 111_150.0)  # m per deg of latitude here
    assert abs(err_n[0]) < 1e-6
    assert 0.4 <= np.std(err_n[100:]) <= 0.6


@pytest.mark.process
def test_sensor_streams_run_at_their_rates_in_sim_time(lockstep_runs):
    """One HIL_SENSOR and ODOMETRY per 10 ms frame; HIL_GPS 5 Hz, HIL_STATE_QUATERNION
    25 Hz, ESC telemetry 20 Hz, all counted on simulator time (3 s lockstep run)."""
    _, frames = lockstep_runs["a"]
    span_s = (frames[-1].time_usec - frames[0].time_usec) * 1e-6
    assert span_s == pytest.approx(2.99, abs=1e-9)
    for kind, hz in (("HIL_SENSOR", 100), ("ODOMETRY", 100), ("HIL_GPS", 5),
                     ("HIL_STATE_QUATERNION", 25), ("ESC_TELEMETRY_1_TO_4", 20)):
        n = sum(kind in f.msgs for f in frames)
        assert abs(n - hz * span_s) <= 1.0, (kind, n)


def test_imu_and_compass_noise_have_the_configured_sigma():
    """At rest the IMU reads gravity's specific force, zero rates and the home field, plus
    white noise of exactly the configured 1-sigma (assumed MPU-class values)."""
    sim = Simulator(dt_s=0.005)
    noise = SensorNoise(accel_mps2=0.05, gyro_radps=0.004, mag_gauss=0.002)
    sensors = SensorSuite(noise, Home(), seed=9)
    truth = sample_truth(sim, 0)
    samples = [sensors.imu(truth) for _ in range(4000)]
    for name, sigma in (("accel_frd_mps2", 0.05), ("gyro_frd_radps", 0.004),
                        ("mag_frd_gauss", 0.002)):
        x = np.array([getattr(s, name) for s in samples])
        clean = getattr(SensorSuite(SensorNoise.none(), Home(), seed=0).imu(truth), name)
        np.testing.assert_allclose(np.std(x, axis=0), sigma, rtol=0.06, err_msg=name)
        np.testing.assert_allclose(np.mean(x, axis=0), clean, atol=4 * sigma / 60, err_msg=name)
    assert samples[0].accel_frd_mps2[2] == pytest.approx(-9.81, abs=0.3)  # FRD: up is -z
