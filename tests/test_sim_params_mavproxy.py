"""SIM_* parameters set from MAVProxy while a rehearsal flies (docs/injection.md#parameters):
real sitl + autopilot in lockstep, MAVProxy headless as a second ground station on the
autopilot's TCP server, `param set` typed into it mid-mission.

One flight of thesis sim 4's ellipse (four thrusters, current, wind, 15 N disturbance):
- t ≈ 20 s `param set SIM_WIND_SPD 6`: the sitl's truth shows the new wind from the first
  frame after it applied the value, and the loop answers: the observer's estimate and the
  thrust move, and the position error rises above what it was before;
- t ≈ 60 s `param set SIM_ENGINE_FAIL 1` (SIM_ENGINE_MUL is 0, ArduPilot's default):
  thruster 1 delivers nothing from then on, the autopilot reports it dead, and the
  mission completes on three thrusters with errors within 2x of the thesis's sim 5 row
  (the same ellipse with thruster 1 dead, docs/scenarios.md).
"""

from __future__ import annotations

import json
import math
import threading
from pathlib import Path

import numpy as np
import pytest

from gcs_scripts.connection import connect
from rehearsal.offline import run_offline
from rehearsal.rehearse import rehearse
from rehearsal.runlog import RunLog
from rehearsal.scenario import load_scenario
from tests.test_mavproxy import MavProxy

pytestmark = pytest.mark.process  # starts processes (tests/conftest.py)
pytest.importorskip("MAVProxy", reason="pip install --no-deps MAVProxy pyserial pillow")

REPO = Path(__file__).resolve().parents[1]
SIM4 = REPO / "missions" / "thesis" / "sim4.toml"
SIM5 = REPO / "missions" / "thesis" / "sim5.toml"
WIND_AT_S, FAIL_AT_S = 20.0, 60.0


def _type_at_times(port: int, proxy_dir: Path, script: list[tuple[float, str]],
                   done: dict) -> None:
    """MAVProxy joins; each command is typed when the vehicle clock passes its time."""
    proxy = MavProxy(port, proxy_dir)
    watcher = connect(f"tcp:127.0.0.1:{port}", 20.0, source_system=247)
    done["proxy"] = proxy
    try:
        proxy.out.wait_for("online system 1", 30)
        for t_s, command in script:
            msg = watcher.recv("ATTITUDE", 120.0, lambda m, t=t_s: m.time_boot_ms >= t * 1e3)
            if msg is None:
                done["error"] = f"vehicle clock never reached {t_s} s"
                return
            proxy.cmd(command)
            done.setdefault("typed", []).append((msg.time_boot_ms / 1e3, command))
        done["ok"] = True
    except Exception as exc:  # reported by the test, not lost in the thread
        done["error"] = repr(exc)
    finally:
        watcher.close()


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sim_params_mavproxy")
    done: dict = {}
    threads: list[threading.Thread] = []

    def join(stack) -> None:
        th = threading.Thread(target=_type_at_times, args=(
            stack.tcp_port, tmp, [(WIND_AT_S, "param set SIM_WIND_SPD 6"),
                                  (FAIL_AT_S, "param set SIM_ENGINE_FAIL 1")], done),
            daemon=True)
        th.start()
        threads.append(th)

    try:
        res = rehearse(SIM4, tmp / "out", figures=False, on_stack=join)
    finally:
        for th in threads:
            th.join(timeout=10)
        if "proxy" in done:
            done["proxy"].close()
    assert done.get("ok"), done
    events = json.loads((tmp / "out" / "logs" / "sitl" / "events.json").read_text())
    truth = np.genfromtxt(tmp / "out" / "logs" / "sitl" / "truth.csv", delimiter=",",
                          names=True)
    typed = {cmd.split()[2]: t for t, cmd in done["typed"]}
    return res, events, truth, RunLog.load_csv(str(tmp / "out" / "log.csv")), typed


def _applied(events: list[dict], name: str) -> dict:
    hits = [e for e in events if e["kind"] == "sim_param" and e.get("name") == name]
    assert len(hits) == 1, events
    return hits[0]


def test_the_new_wind_is_in_the_truth_from_the_first_frame_after_it_is_applied(flown):
    _res, events, truth, _log, typed = flown
    ev = _applied(events, "SIM_WIND_SPD")
    assert ev["value"] == 6.0 and ev["old"] == pytest.approx(2.7042)
    # applied at the first frame boundary after it arrived: after it was typed (MAVProxy's
    # own latency, ≈ 1 s wall, is many frames of a ≈ 20x lockstep run)
    assert typed["SIM_WIND_SPD"] <= ev["t_s"] <= typed["SIM_WIND_SPD"] + 40.0
    t = truth["t_s"]
    speed = np.hypot(truth["wind_vx_mps"], truth["wind_vy_mps"])
    k = int(np.searchsorted(t, ev["t_s"] - 1e-9))  # the first frame stepped with it
    assert speed[k - 1] == pytest.approx(2.7042, abs=1e-6)
    assert np.allclose(speed[k:k + 500], 6.0, atol=1e-6)
    # the direction is unchanged: from 236.3 deg (SIM_WIND_DIR), i.e. toward 33.7 deg ENU
    toward = math.degrees(math.atan2(truth["wind_vy_mps"][k], truth["wind_vx_mps"][k]))
    assert toward == pytest.approx(33.7, abs=1e-3)


def test_the_tracking_error_and_the_thrust_respond_to_the_wind(flown):
    """Against the same run without the change (the offline runner, same seed: the MAVLink
    path reproduces it exactly, docs/rehearsal.md): identical until the wind changes, then
    the loop pushes against the stronger wind and the hull moves off the calm-air path."""
    _res, events, _truth, log, _typed = flown
    t_a = _applied(events, "SIM_WIND_SPD")["t_s"]
    calm = run_offline(load_scenario(SIM4), duration_s=t_a + 12.0).log
    n = min(log.n, calm.n)
    t = log.col("t_s")[:n]
    assert np.allclose(t, calm.col("t_s")[:n], atol=1e-6)
    moved = np.hypot(log.col("x_m")[:n] - calm.col("x_m")[:n],
                     log.col("y_m")[:n] - calm.col("y_m")[:n])
    dtau = np.hypot(log.col("tau_x_n")[:n] - calm.col("tau_x_n")[:n],
                    log.col("tau_y_n")[:n] - calm.col("tau_y_n")[:n])
    before, after = t < t_a, (t >= t_a + 2.0) & (t < t_a + 10.0)
    assert moved[before].max() < 1e-5 and dtau[before].max() < 1e-2
    assert dtau[after].mean() > 1.0  # [N]: the wind force the loop now holds against
    assert moved[(t >= t_a) & (t < t_a + 10.0)].max() > 5e-4  # [m]
    e = np.hypot(log.col("x_m") - log.col("xd_m"), log.col("y_m") - log.col("yd_m"))[:n]
    assert e[after].max() < 0.05  # and the track is kept


def test_engine_fail_from_mavproxy_leaves_three_thrusters_and_the_mission_completes(flown):
    res, events, truth, _log, typed = flown
    ev = _applied(events, "SIM_ENGINE_FAIL")
    assert ev["value"] == 1.0
    assert typed["SIM_ENGINE_FAIL"] <= ev["t_s"] <= typed["SIM_ENGINE_FAIL"] + 40.0
    t = truth["t_s"]
    dead = t >= ev["t_s"] + 0.5  # past the 0.1 s spin-down
    assert np.abs(truth["f1_n"][dead]).max() < 1e-3
    assert np.abs(truth["f2_n"][dead]).max() > 5.0  # the other three work on
    m = res.metrics
    assert m["rehearsal"]["mission_complete"] or res.monitor.completed or \
        m["sim_time_s"] >= 300.0 - 0.02
    assert m["failed_thrusters_detected"] and m["failed_thrusters_detected"][0] in (0, 1)
    thesis = load_scenario(SIM5).thesis
    assert m["e_xy_m"]["mean"] <= 2.0 * thesis["mean_e_xy_m"]
    assert m["e_xy_m"]["max"] <= 2.0 * thesis["max_e_xy_m"]
