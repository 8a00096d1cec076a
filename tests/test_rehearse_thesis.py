"""The thesis's scenarios at full length through MAVLink (both programs, lockstep)
against the offline runner: the README's nine-run comparison."""

from __future__ import annotations

import numpy as np
import pytest

from rehearsal.offline import run_offline
from rehearsal.rehearse import rehearse
from rehearsal.scenario import load_scenario
from tests.rehearse_checks import THESIS, assert_figures, assert_matches_offline

pytestmark = pytest.mark.process  # starts processes (tests/conftest.py)


@pytest.mark.parametrize("sim", [f"sim{k}" for k in (1, 2, 3, 4, 6, 7, 8, 9)])
def test_thesis_scenario_full_length_through_mavlink_matches_offline(sim, tmp_path):
    """Each thesis scenario, whole track, real T200 emulation, truth feedback:
    the rehearsal's mean/max e_xy within 5 % (or 5 mm) and mean |e_psi| within 5 % (or
    0.05 deg) of the offline runner's (sim 5 has its own test below). Rows 1, 2, 3, 8
    and 9 saturate the thrusters, so saturated stretches are compared too."""
    path = THESIS / f"{sim}.toml"
    figures = sim == "sim4"  # one run writes the offline runner's figures, checked below
    res = rehearse(path, tmp_path / sim, figures=figures)
    ref = run_offline(load_scenario(path)).metrics
    assert res.metrics["sim_time_s"] == pytest.approx(ref["sim_time_s"], abs=1e-9)
    assert res.metrics["sim_time_s"] == pytest.approx(res.mission.duration_s, abs=0.011)
    assert_matches_offline(res.metrics, ref)
    assert res.metrics["thrust_saturated_fraction"] == pytest.approx(
        ref["thrust_saturated_fraction"], abs=0.01)
    assert res.exit_codes == {"roboboat-sitl": 0, "roboboat-autopilot": 0}
    if figures:
        assert_figures(tmp_path / sim)



def test_sim5_thruster_1_dies_and_the_autopilot_finds_out_from_esc_telemetry(tmp_path):
    """The whole 300 s ellipse: thruster 1 dies in the simulator at t = 0.5 s, the
    autopilot learns it from ESC telemetry alone, and three thrusters finish the track
    as the offline reference does."""
    res = rehearse(THESIS / "sim5.toml", tmp_path / "sim5", figures=False)
    m = res.metrics
    assert m["failed_thrusters_detected"] == [1]
    t_fail = [t for t, text in res.statustext if text.startswith("thruster 1 failed")]
    assert t_fail and t_fail[0] <= 1.0, "declared failed within 1 s of sim time"
    assert np.max(np.abs(res.log.col("f1_n"))) < 0.01, "the dead thruster gives no thrust"
    assert m["sim_time_s"] == pytest.approx(300.0, abs=0.011), "the ellipse is finished"
    assert m["e_xy_m"]["max"] < 0.15, "three thrusters keep the boat on the ellipse"
    ref = run_offline(load_scenario(THESIS / "sim5.toml")).metrics
    assert_matches_offline(m, ref)
