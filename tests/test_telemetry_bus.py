"""Telemetry over Zenoh and its Rerun recording (docs/telemetry.md): the key space is
published at its documented rates on simulation time, agrees with the MAVLink link,
never blocks the publisher, never changes a run, keeps boats apart; roboboat-rehearse
writes a valid rehearsal.rrd holding the documented entities over the mission's time.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from links import telemetry as keys
from rehearsal.metrics import without_wall_clock
from rehearsal.processes import ManagedProcess, free_port
from rehearsal.rehearse import rehearse
from sitl.frames import R_NB, quaternion_enu_flu, quaternion_of_rotation
from telemetry.options import TelemetryOptionError, options_from_args
from tests.mavlink_vehicle_stub import REPO
from viewer.entities import documented

SIM3 = REPO / "missions" / "thesis" / "sim3.toml"
SIM1 = REPO / "missions" / "thesis" / "sim1.toml"
DURATION_S = 8.0
RATE_TOL = 0.10  # the issue's +-10 % in simulated time


# ---- in-process --------------------------------------------------------------------
def test_every_field_name_carries_its_si_unit_and_every_sample_its_sim_time():
    units = ("_m", "_rad", "_mps", "_radps", "_n", "_nm", "_v", "_a", "_ah", "_us", "_s")
    unitless = {"q_enu_flu", "rpm", "soc", "thruster", "mode", "value", "kind", "detail",
                "data", "saturated", "armed", "mode_number", "mission_seq", "mission_count",
                "mission_active", "failed_thrusters", "severity", "text", "name", "sysid",
                "mode_reason", "sim_alive", "polygons", "circles",
                "thruster_directions"}
    for t in keys.TOPICS:
        if t.rate_hz is not None:
            assert "t_s" in t.fields, t.name
        bad = [f for f in t.fields if f not in unitless and not f.endswith(units)]
        assert bad == [], f"{t.program}/{t.name}: {bad}"


def test_keys_round_trip_and_instances_get_their_own_port():
    assert keys.key(3, "sitl", "truth") == "roboboat/3/sitl/truth"
    assert keys.parse_key("roboboat/3/sitl/truth") == (3, "sitl", "truth")
    assert keys.parse_key("other/3/sitl/truth") is None
    assert keys.endpoint_for(0) == "tcp/127.0.0.1:7447"
    assert keys.endpoint_for(2) == "tcp/127.0.0.1:7467"


def _ns(**kw):
    import argparse

    d = {"no_telemetry": False, "telemetry_listen": [], "telemetry_connect": [],
         "telemetry_config": None, "telemetry_rate": []} | kw
    return argparse.Namespace(**d)


@pytest.mark.parametrize(("kw", "message"), [
    ({"telemetry_rate": ["truth=0"]}, r"truth=0.*\(0, 1000\]"),
    ({"telemetry_rate": ["truth=2000"]}, r"\(0, 1000\]"),
    ({"telemetry_rate": ["nonsense=5"]}, r"TOPIC one of truth, environment, esc, battery"),
    ({"telemetry_rate": ["truth"]}, r"expected TOPIC=HZ"),
    ({"telemetry_listen": ["127.0.0.1:7447"]}, r"--telemetry-listen.*tcp/127.0.0.1:7447"),
    ({"telemetry_config": "/nonexistent.json5"}, r"--telemetry-config /nonexistent.json5"),
])
def test_bad_telemetry_options_are_refused_naming_the_option(kw, message):
    with pytest.raises(TelemetryOptionError, match=message):
        options_from_args(_ns(**kw), keys.SITL)


def test_rates_are_settable_per_topic():
    opt = options_from_args(_ns(telemetry_rate=["truth=10", "esc=5"]), keys.SITL)
    assert opt.rates_hz == {"truth": 10.0, "esc": 5.0}


def test_the_published_quaternion_is_the_attitude_rotation():
    rng = np.random.default_rng(3)
    for phi, theta, psi in rng.uniform(-3.0, 3.0, (500, 3)):
        q = np.array(quaternion_enu_flu(phi, theta, psi))
        q *= np.sign(q[0]) or 1.0
        assert np.allclose(q, quaternion_of_rotation(R_NB(phi, theta, psi)), atol=1e-12)


def test_sitl_samples_hold_exactly_the_documented_fields_on_the_rate_grid():
    """The sitl's edge, stepped as the runner steps it, into a real (local) session."""
    import zenoh

    from sitl.simulator import Simulator
    from sitl.telemetry_out import SitlTelemetry
    from telemetry.publisher import Publisher

    cfg = zenoh.Config()
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    session = zenoh.open(cfg)
    got: list[tuple[str, dict]] = []
    sub = session.declare_subscriber(
        "roboboat/**", lambda s: got.append((str(s.key_expr), json.loads(s.payload.to_bytes()))))
    try:
        pub = Publisher(session, 7, keys.SITL, {"esc": 25.0})
        sim = Simulator()
        tel = SitlTelemetry(pub, sim)
        pwm = np.full(4, 1600.0)
        for k in range(201):  # 2 s of 100 Hz frames
            if k:
                sim.step(pwm, 2)
            tel.frame(k * 10_000, pwm, np.zeros(6))
        tel.event(1.0, "cast_off", "test")
        deadline = time.monotonic() + 3.0
        want = 51 + 21 + 51 + 21 + 1  # truth, environment, esc (25 Hz), battery, event
        while len(got) < want and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        sub.undeclare()
        session.close()
    by: dict[str, list[dict]] = {}
    for k, s in got:
        by.setdefault(k, []).append(s)
    for name, n, period in (("truth", 51, 0.04), ("environment", 21, 0.1), ("esc", 51, 0.04),
                            ("battery", 21, 0.1)):
        samples = by[f"roboboat/7/sitl/{name}"]
        assert len(samples) == n, name
        assert set(samples[0]) == set(keys.topic("sitl", name).fields), name
        t = np.array([s["t_s"] for s in samples])
        assert np.allclose(t, np.arange(n) * period, atol=1e-9), name
    esc = by["roboboat/7/sitl/esc"][-1]
    assert esc["pwm_us"] == [1600.0] * 4
    # 1600 us at a full 4S pack: ~6 N forward each (T200 data), the simulator's own value
    assert esc["thrust_n"] == pytest.approx([6.0] * 4, abs=1.0)
    assert by["roboboat/7/sitl/events"][0]["kind"] == "cast_off"


# ---- processes: helpers ------------------------------------------------------------
def _subscriber(out: Path, log: Path, *args: str) -> ManagedProcess:
    p = ManagedProcess("subscriber", [sys.executable, "-m", "tests.telemetry_subscriber",
                                      str(out), *args], log, cwd=REPO)
    deadline = time.monotonic() + 20.0
    while "READY" not in log.read_text(errors="replace"):
        assert p.running() and time.monotonic() < deadline, p.tail()
        time.sleep(0.05)
    return p


def _samples(path: Path) -> dict[str, list[dict]]:
    by: dict[str, list[dict]] = {}
    for line in path.read_text().splitlines():
        row = json.loads(line)
        by.setdefault(row["key"], []).append(row["sample"])
    return by


def _series(by: dict, sysid: int, program: str, topic: str, *fields: str) -> np.ndarray:
    rows = by[keys.key(sysid, program, topic)]
    return np.array([[r["t_s"], *(r[f] for f in fields)] for r in rows], dtype=float)


class _Watch:
    """MAVLink messages of the rehearsal's link (rehearse(on_message=...))."""

    def __init__(self, kill_recorder_at_s: float | None = None) -> None:
        self.local: list[tuple[float, float, float]] = []
        self.attitude: list[tuple[float, float, float]] = []
        self.kill_at = kill_recorder_at_s
        self.killed: int | None = None

    def __call__(self, msg) -> None:
        if msg.get_type() == "ATTITUDE":
            self.attitude.append((msg.time_boot_ms * 1e-3, msg.roll, msg.yaw))
        if msg.get_type() == "LOCAL_POSITION_NED":
            self.local.append((msg.time_boot_ms * 1e-3, msg.x, msg.y))
            if self.kill_at is not None and self.killed is None and \
                    msg.time_boot_ms * 1e-3 >= self.kill_at:
                self.killed = _kill_own_recorder()


def _kill_own_recorder() -> int:
    """SIGKILL the roboboat-view child this test process started (found by its id)."""
    me = os.getpid()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            cmd = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == me and b"viewer.cli" in cmd:
            os.kill(int(d.name), signal.SIGKILL)
            return int(d.name)
    raise AssertionError("no roboboat-view child to kill")


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """One lockstep rehearsal of sim 3 (8 s) with telemetry, its recording, a separate
    subscriber process listening on its own port (the sitl connects to it as well) and
    the MAVLink LOCAL_POSITION_NED it saw."""
    tmp = tmp_path_factory.mktemp("telemetry")
    sub_port, bus_port = free_port("tcp"), free_port("tcp")
    sub = _subscriber(tmp / "samples.jsonl", tmp / "subscriber.out",
                      "--listen", f"tcp/127.0.0.1:{sub_port}")
    watch = _Watch()
    try:
        res = rehearse(SIM3, tmp / "run", duration_s=DURATION_S, figures=False,
                       telemetry_endpoint=f"tcp/127.0.0.1:{bus_port}",
                       extra_sitl_args=["--telemetry-connect", f"tcp/127.0.0.1:{sub_port}"],
                       record=True, on_message=watch)
    finally:
        assert sub.stop(10.0) == 0, sub.tail()
    return res, _samples(tmp / "samples.jsonl"), watch, tmp / "run"


# ---- processes ---------------------------------------------------------------------
@pytest.mark.process
def test_a_subscriber_receives_every_key_at_its_rate_with_increasing_sim_time(flown):
    _res, by, _watch, _out = flown
    for t in keys.TOPICS:
        if not t.periodic:
            continue
        k = keys.key(1, t.program, t.name)
        assert k in by, f"{k}: nothing received"
        ts = np.array([s["t_s"] for s in by[k]])
        assert np.all(np.diff(ts) > 0), f"{k}: t_s not increasing"
        rate = (len(ts) - 1) / (ts[-1] - ts[0])
        assert abs(rate - t.rate_hz) <= RATE_TOL * t.rate_hz, f"{k}: {rate:.2f} Hz"
        span = ts[-1] - ts[0]
        assert span >= DURATION_S * (1 - RATE_TOL), f"{k}: only {span:.2f} s of sim time"
        assert set(by[k][0]) == set(t.fields), k
    # the event topics that a flight always produces
    assert any("Arm" in s["text"] or "arm" in s["text"]
               for s in by[keys.key(1, "autopilot", "statustext")])
    plan = by[keys.key(1, "autopilot", "plan")][0]
    assert len(plan["x_m"]) == len(plan["y_m"]) > 100


@pytest.mark.process
def test_telemetry_agrees_with_mavlink_at_the_same_sim_time(flown):
    """LOCAL_POSITION_NED and ATTITUDE (time_boot_ms = sim time; streamed on the wall
    clock, a few per run) against the autopilot's estimate and the sitl's truth topics
    interpolated to that time; the sitl's truth against the estimate (sim 3 flies on
    truth) at the same t_s."""
    _res, by, watch, _out = flown
    est = _series(by, 1, "autopilot", "estimate", "x_m", "y_m")
    n = 0
    for t, north, east in watch.local:
        if not est[0, 0] < t < est[-1, 0]:
            continue
        assert np.interp(t, est[:, 0], est[:, 1]) == pytest.approx(east, abs=5e-3)
        assert np.interp(t, est[:, 0], est[:, 2]) == pytest.approx(north, abs=5e-3)
        n += 1
    att = _series(by, 1, "sitl", "truth", "phi_rad", "psi_rad")
    for t, roll, yaw in watch.attitude:
        if not att[0, 0] < t < att[-1, 0]:
            continue
        assert np.interp(t, att[:, 0], att[:, 1]) == pytest.approx(roll, abs=2e-3)
        psi = np.interp(t, att[:, 0], np.unwrap(att[:, 2]))
        assert math.remainder(math.pi / 2 - psi - yaw, 2 * math.pi) == pytest.approx(
            0.0, abs=2e-3)
        n += 1
    assert n >= 4, (len(watch.local), len(watch.attitude))
    truth = _series(by, 1, "sitl", "truth", "x_m", "y_m", "psi_rad")
    common, i, j = np.intersect1d(truth[:, 0].round(6), est[:, 0].round(6),
                                  return_indices=True)
    assert len(common) >= 0.9 * len(est)
    assert np.max(np.abs(truth[i, 1:3] - est[j, 1:3])) < 1e-3  # float32 over ODOMETRY
    assert np.ptp(truth[:, 1]) > 1.0  # the boat moved: the comparison means something


def _rrd_entities_and_times(path: Path) -> dict[str, list[float]]:
    """Entity path -> its sim_time values, from `rerun rrd print -vvv`."""
    text = subprocess.run([sys.executable, "-m", "rerun", "rrd", "print", "-vvv", str(path)],
                          capture_output=True, text=True, check=True).stdout
    out: dict[str, list[float]] = {}
    entity = None
    for line in text.splitlines():
        m = re.match(r"^Chunk\(\S+\) with \d+ rows .* - (/\S*) -", line)
        if m:
            entity = m.group(1)
            out.setdefault(entity, [])
            continue
        if entity and "row_" in line:
            for d in re.findall(r"\bP(?:T([\d.]+)S|0D)\b", line):
                out[entity].append(float(d) if d else 0.0)
    return out


@pytest.mark.process
def test_rehearsal_rrd_verifies_holds_the_entities_over_the_mission_time(flown):
    res, _by, _watch, out = flown
    rrd = out / "rehearsal.rrd"
    assert res.telemetry["recording"] == "rehearsal.rrd" and rrd.is_file()
    verify = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(rrd)],
                            capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr
    ents = _rrd_entities_and_times(rrd)
    missing = [p for p in documented(1) if "/" + p not in ents]
    assert missing == []
    heave = ents["/plots/boat1/heave_m"]
    assert min(heave) == 0.0
    assert max(heave) == pytest.approx(DURATION_S, abs=0.041)  # the last 25 Hz sample
    assert max(ents["/plots/boat1/e_xy_m"]) == pytest.approx(DURATION_S, abs=0.041)


@pytest.mark.process
def test_metrics_are_identical_with_telemetry_off_or_the_sink_killed(flown, tmp_path):
    res_on = flown[0]
    off = rehearse(SIM3, tmp_path / "off", duration_s=DURATION_S, figures=False,
                   telemetry=False)
    assert off.telemetry["endpoint"] is None and not (tmp_path / "off" / "rehearsal.rrd").exists()
    watch = _Watch(kill_recorder_at_s=3.0)
    killed = rehearse(SIM3, tmp_path / "killed", duration_s=DURATION_S, figures=False,
                      telemetry_endpoint=f"tcp/127.0.0.1:{free_port('tcp')}", record=True,
                      on_message=watch)
    assert watch.killed is not None and killed.telemetry["recording"] is None
    ref = without_wall_clock(res_on.metrics)
    assert without_wall_clock(off.metrics) == ref
    assert without_wall_clock(killed.metrics) == ref


@pytest.mark.process
def test_two_boats_publish_under_their_own_sysids_without_mixing(tmp_path):
    sub_port = free_port("tcp")
    sub = _subscriber(tmp_path / "samples.jsonl", tmp_path / "subscriber.out",
                      "--listen", f"tcp/127.0.0.1:{sub_port}")
    results: dict[int, object] = {}

    def fly(instance: int, mission: Path) -> None:
        results[instance] = rehearse(
            mission, tmp_path / f"boat{instance}", duration_s=5.0, figures=False,
            instance=instance, record=False,
            telemetry_endpoint=f"tcp/127.0.0.1:{free_port('tcp')}",
            extra_sitl_args=["--telemetry-connect", f"tcp/127.0.0.1:{sub_port}"])

    try:
        threads = [threading.Thread(target=fly, args=a) for a in ((1, SIM3), (2, SIM1))]
        for th in threads:
            th.start()
        for th in threads:
            th.join(120.0)
    finally:
        assert sub.stop(10.0) == 0, sub.tail()
    assert sorted(results) == [1, 2]
    by = _samples(tmp_path / "samples.jsonl")
    assert {keys.parse_key(k)[0] for k in by} == {2, 3}
    tracks = {}
    for sysid in (2, 3):
        truth = _series(by, sysid, "sitl", "truth", "x_m", "y_m")
        est = _series(by, sysid, "autopilot", "estimate", "x_m", "y_m")
        assert np.all(np.diff(truth[:, 0]) > 0) and np.all(np.diff(est[:, 0]) > 0)
        common, i, j = np.intersect1d(truth[:, 0].round(6), est[:, 0].round(6),
                                      return_indices=True)
        assert len(common) > 120  # 5 s at 25 Hz
        assert np.max(np.abs(truth[i, 1:] - est[j, 1:])) < 1e-3, sysid
        tracks[sysid] = truth
    a, b = tracks[2], tracks[3]
    n = min(len(a), len(b))
    assert np.max(np.hypot(*(a[:n, 1:] - b[:n, 1:]).T)) > 0.5  # two different boats


@pytest.mark.process
def test_a_slow_subscriber_never_blocks_the_publisher(tmp_path):
    """40 MB at full speed to a subscriber that takes 20 ms per sample: the puts stay
    fast (no back-pressure reaches the loop) and samples are dropped, not queued."""
    import zenoh

    from telemetry.options import TelemetryOptions
    from telemetry.publisher import Publisher
    from telemetry.session import open_session

    port = free_port("tcp")
    session = open_session(TelemetryOptions(listen=(f"tcp/127.0.0.1:{port}",)), "sitl", 0)
    sub = _subscriber(tmp_path / "slow.jsonl", tmp_path / "slow.out",
                      "--connect", f"tcp/127.0.0.1:{port}", "--slow-ms", "20")
    try:
        pub = Publisher(session, 9, keys.SITL)
        time.sleep(0.5)  # the subscriber's interest has reached us
        pad = "x" * 1000
        n = 40_000
        t0 = time.perf_counter()
        for k in range(n):
            pub.put("truth", {"t_s": k * 0.02, "pad": pad})
        per_put_us = (time.perf_counter() - t0) / n * 1e6
        assert isinstance(pub._pub["truth"], zenoh.Publisher)
    finally:
        assert sub.stop(15.0) == 0, sub.tail()
        pub.close()
    got = len((tmp_path / "slow.jsonl").read_text().splitlines())
    print(f"put {per_put_us:.1f} us per sample; subscriber got {got} of {n}")
    assert per_put_us < 200.0
    assert 0 < got < n // 2
    assert not math.isnan(per_put_us)


def test_the_docs_table_is_the_key_space():
    """docs/telemetry.md and README.md list every key as links/telemetry.py defines it."""
    sys.path.insert(0, str(REPO / "scripts"))
    try:
        from telemetry_table import table
    finally:
        sys.path.pop(0)
    assert table() in (REPO / "docs" / "telemetry.md").read_text()
    assert table() in (REPO / "README.md").read_text()


def test_the_fence_list_becomes_local_polygons_and_circles():
    """Consecutive vertex items make one polygon (param1 = its vertex count), a circle
    item its centre and radius; inclusion and exclusion are kept apart."""
    from autopilot.mavlink.mission_store import MissionItem
    from autopilot.telemetry_out import fence_shapes

    def item(seq: int, cmd: int, p1: float, lat: float, lon: float) -> MissionItem:
        return MissionItem(seq, 0, cmd, param1=p1, x=round(lat * 1e7), y=round(lon * 1e7))

    square = [item(k, 5001, 4, lat, lon) for k, (lat, lon) in
              enumerate([(0.0, 0.0), (0.0, 1.0), (1.0, 1.0), (1.0, 0.0)])]
    items = [*square, item(4, 5004, 2.5, 0.5, 0.5), item(5, 5000, 0, 0.2, 0.2)]
    shapes = fence_shapes(items, lambda lat, lon: (100.0 * lon, 100.0 * lat))  # E, N
    assert shapes["polygons"] == [{"inclusion": True, "xy_m": [[0.0, 0.0], [100.0, 0.0],
                                                               [100.0, 100.0], [0.0, 100.0]]}]
    assert shapes["circles"] == [{"inclusion": False, "x_m": 50.0, "y_m": 50.0,
                                  "radius_m": 2.5}]


def test_a_zenoh_config_file_is_used_and_a_bad_one_turns_telemetry_off(tmp_path, caplog):
    """--telemetry-config FILE: its settings are the session's (the command line's
    endpoints still win); a file Zenoh refuses is reported with its name, and the
    program runs on without telemetry."""
    from telemetry.options import TelemetryOptions
    from telemetry.session import build_config, open_session

    good = tmp_path / "zenoh.json5"
    good.write_text('{ mode: "peer", scouting: { multicast: { enabled: false } },\n'
                    '  listen: { endpoints: ["tcp/127.0.0.1:0"] } }')
    cfg = build_config(TelemetryOptions(config_file=str(good)), keys.SITL, 0)
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]
    cfg = build_config(TelemetryOptions(config_file=str(good), connect=("tcp/10.0.0.1:7447",)),
                       keys.AUTOPILOT, 0)
    assert json.loads(cfg.get_json("connect/endpoints")) == ["tcp/10.0.0.1:7447"]
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: 42 }")
    with caplog.at_level("WARNING", logger="roboboat.telemetry"):
        assert open_session(TelemetryOptions(config_file=str(bad)), keys.SITL, 0) is None
    assert str(bad) in caplog.text and "telemetry off" in caplog.text
