"""SIM_* parameters through the real processes in real time (docs/injection.md#parameters):
the autopilot lists the values the sitl's command line set, forwards a set that the sitl
applies at a frame boundary, and refuses an out-of-range one with its range."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from gcs_scripts.connection import connect
from gcs_scripts.param import ParamRefusedError, read_all, set_param
from links.sim_params import SIM_PARAMS
from rehearsal.processes import ProcessGroup
from rehearsal.stack import start_stack, wait_ready

pytestmark = pytest.mark.process  # starts processes (tests/conftest.py)


def wait_value(link, name: str, want: float, timeout_s: float = 5.0) -> float:
    deadline = time.monotonic() + timeout_s
    got = None
    while time.monotonic() < deadline:
        got = read_all(link)[name][0]
        if got == pytest.approx(want, abs=1e-4):
            return got
        time.sleep(0.2)
    raise AssertionError(f"{name} reads {got}, expected {want}")


def test_sim_params_in_real_time_reach_the_sitl_and_read_back_what_it_applies(tmp_path):
    logs = tmp_path / "logs"
    with ProcessGroup() as group:
        stack = start_stack(group, logs, ["--wind", "3,30", "--disturbance", "15",
                                          "--duration", "12"], realtime=True, speed=2.0)
        port = wait_ready(stack)
        link = connect(f"tcp:127.0.0.1:{port}", 20.0, source_system=246)
        try:
            # the sitl's command line, announced at connect
            wait_value(link, "SIM_WIND_SPD", 3.0)
            values = read_all(link)
            assert values["SIM_WIND_DIR"][0] == pytest.approx(240.0, abs=1e-4)
            assert values["SIM_DIST_FORCE"][0] == 15.0
            assert all(name in values for name in SIM_PARAMS)
            # set: the autopilot answers at once, the sitl applies it at a frame boundary
            assert set_param(link, "SIM_TIDE_SPEED", 0.4) == pytest.approx(0.4)
            assert set_param(link, "SIM_TIDE_DIR", 90.0) == 90.0
            # out of the table's range: refused by the autopilot with the range
            with pytest.raises(ParamRefusedError, match=r"0\.\.30 m/s"):
                set_param(link, "SIM_WIND_SPD", 31.0)
            # the table's gap (0 < V < 10: outside the T200 data), refused the same way
            with pytest.raises(ParamRefusedError, match=r"BATT_VOLTAGE 5 refused: range 0\.\.20"):
                set_param(link, "SIM_BATT_VOLTAGE", 5.0)
            assert read_all(link)["SIM_BATT_VOLTAGE"][0] == 0.0
            deadline = time.monotonic() + 30.0
            while stack.sitl.running() and time.monotonic() < deadline:
                time.sleep(0.2)
        finally:
            link.close()
    events = json.loads((logs / "sitl" / "events.json").read_text())
    applied = {e["name"]: e for e in events if e["kind"] == "sim_param"}
    assert set(applied) == {"SIM_TIDE_SPEED", "SIM_TIDE_DIR"}
    assert not [e for e in events if e["kind"] == "sim_param_refused"]  # never forwarded
    truth = np.genfromtxt(logs / "sitl" / "truth.csv", delimiter=",", names=True)
    t = truth["t_s"]
    t_dir = applied["SIM_TIDE_DIR"]["t_s"]
    assert round(t_dir * 100) == pytest.approx(t_dir * 100, abs=1e-6)  # a frame boundary
    after = t >= t_dir - 1e-9
    # from the east at 0.4 m/s: flowing west, from the first frame after
    assert np.allclose(truth["current_vx_mps"][after], -0.4, atol=1e-9)
    assert np.allclose(truth["current_vy_mps"][after], 0.0, atol=1e-9)
    assert np.allclose(truth["current_vx_mps"][t < applied["SIM_TIDE_SPEED"]["t_s"] - 1e-9],
                       0.0)
