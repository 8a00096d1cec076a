"""The offline closed loop (issue: autopilot core): the nine thesis runs, their report."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from autopilot.core.vehicle_model import load_vehicle_model
from rehearsal.metrics import tracking_errors, without_wall_clock
from rehearsal.offline import CONTROL_HZ, feasibility_of, main, run_offline
from rehearsal.scenario import ScenarioError, load_scenario
from rehearsal.thesis_table import format_table
from sitl.environment import Environment
from sitl.vessel import load_vessel

THESIS_DIR = Path(__file__).resolve().parents[1] / "missions" / "thesis"


def scenario(n: int):
    return load_scenario(THESIS_DIR / f"sim{n}.toml")


@pytest.mark.parametrize("value", ["-1", "nan", "soon"])
def test_offline_cli_refuses_a_bad_hold_naming_the_option(value, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(THESIS_DIR / "sim8.toml"), "--out", str(tmp_path), "--hold", value])
    assert exc.value.code == 2
    assert f"--hold: '{value}'" in capsys.readouterr().err
    with pytest.raises(ValueError, match=r"hold_s -1\.0"):
        run_offline(scenario(8), hold_s=-1.0)
    assert not (tmp_path / "metrics.json").exists()


@pytest.mark.slow
def test_offline_cli_writes_metrics_figures_and_the_thesis_row(tmp_path):
    out = tmp_path / "sim8"
    assert main([str(THESIS_DIR / "sim8.toml"), "--out", str(out), "--duration", "8"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    for key in ("scenario", "seed", "sim_time_s", "wall_time_s", "realtime_factor",
                "e_xy_m", "e_psi_deg", "thrust_saturated_fraction", "track_speed_mps",
                "energy_wh"):
        assert key in m
    assert set(m["e_xy_m"]) == {"mean", "max", "min", "rmse"}
    assert set(m["e_psi_deg"]) == {"mean", "max"}
    assert m["sim_time_s"] == pytest.approx(8.0)
    assert m["energy_wh"] > 0.0  # real T200s draw current from the 13 V supply
    for name in ("path.png", "e_xy.png", "heading.png", "e_psi.png", "thrusts.png",
                 "disturbance.png"):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    report = (out / "report.md").read_text()
    assert "| thesis sim8 | 0.079 | 0.184 |" in report


def test_bad_scenario_files_are_refused_naming_the_field(tmp_path):
    good = (THESIS_DIR / "sim6.toml").read_text()
    cases = {
        "disturbance_n = 15.0": ("disturbance_n = -3.0", "environment.disturbance_n"),
        "failed_thrusters = []": ("failed_thrusters = [5]", "vessel.failed_thrusters"),
        "x = [553, 683, 186]": ("x = [553, 683]", "gains.thesis.x"),
        "t_lat_s = 4.0": ("t_lat_s = \"four\"", "heading"),
        'track = "../tracks/track4_circle.toml"': ('track = "../tracks/nope.toml"', "track"),
    }
    (tmp_path / "tracks").mkdir()
    for name in ("track4_circle.toml",):
        (tmp_path / "tracks" / name).write_text(
            (THESIS_DIR.parent / "tracks" / name).read_text())
    (tmp_path / "thesis").mkdir()
    for old, (new, field) in cases.items():
        assert old in good, old
        p = tmp_path / "thesis" / "bad.toml"
        p.write_text(good.replace(old, new))
        with pytest.raises(ScenarioError) as exc:
            load_scenario(p)
        assert field in str(exc.value) and str(p) in str(exc.value)
    p = tmp_path / "thesis" / "unknown.toml"
    p.write_text(good + "\n[extra]\nfoo = 1\n")
    with pytest.raises(ScenarioError, match="extra"):
        load_scenario(p)


@pytest.mark.parametrize("sim", range(1, 10))
def test_scenario_tracks_have_exact_durations_and_thesis_speed_statistics(sim):
    table = {1: (70, 0.708, 1.273, 0.358), 2: (70, 0.708, 1.273, 0.358),
             3: (135, 1.144, 1.642, 0.808), 4: (300, 0.800, 0.984, 0.547),
             5: (300, 0.800, 0.984, 0.547), 6: (200, 0.728, 0.779, 0.671),
             7: (200, 0.728, 0.779, 0.671), 8: (60, 0.692, 1.06, 0.300),
             9: (60, 0.692, 1.06, 0.300)}
    duration, mean, vmax, vmin = table[sim]
    s = scenario(sim)
    assert s.duration_s == duration
    got = s.trajectory.speed_statistics(4001)
    for g, want in zip(got, (mean, vmax, vmin), strict=True):
        assert g == pytest.approx(want, rel=0.05)


def test_reference_feasibility_verifies_the_estimate_of_scenarios_md():
    """docs/scenarios.md: sims 4 and 6 need ~26 N and ~17 N, sim 8 ~87 N inside the X envelope,
    sim 9 ~150 N at its end; sims 1, 2 and 9 exceed four T200s at moments. Our sim 3
    (lemniscate fit 1 % faster at its peak) exceeds the envelope by 6 % for ~6 s."""
    model = load_vehicle_model()
    f = {n: feasibility_of(scenario(n), model, 13.0) for n in range(1, 10)}
    assert f[4].peak_planar_force_n == pytest.approx(26.0, abs=1.0)
    assert f[6].peak_planar_force_n == pytest.approx(17.0, abs=1.0)
    assert f[8].peak_planar_force_n == pytest.approx(87.0, abs=2.0)
    assert f[9].peak_planar_force_n == pytest.approx(150.0, rel=0.05)
    for n in (4, 5, 6, 7, 8):
        assert f[n].peak_fraction < 1.0 and not f[n].over_spans_s
    for n in (1, 2, 9):
        assert f[n].peak_fraction > 1.1 and f[n].over_spans_s
    assert 1.0 < f[3].peak_fraction < 1.1
    assert f[2].peak_fraction > 2.5  # spinning while moving fast: sway drag


@pytest.mark.slow
def test_los_heading_crosses_180_deg_on_the_circle_without_jump_or_torque_spike():
    res = run_offline(scenario(6), ideal=True)
    log = res.log
    psi_d = log.col("psid_rad")
    assert np.max(np.abs(np.diff(psi_d))) < 0.01  # continuous: no 2*pi jump
    wrapped = (psi_d + np.pi) % (2 * np.pi) - np.pi
    crossings = np.nonzero(np.abs(np.diff(wrapped)) > np.pi)[0]
    assert len(crossings) >= 1
    dn = np.abs(np.diff(log.col("tau_n_nm")))
    typical = np.percentile(dn, 99)
    for k in crossings:
        assert np.max(dn[max(k - 5, 0):k + 5]) <= 2.0 * typical


def _thesis(n: int) -> dict:
    return scenario(n).thesis


@pytest.mark.slow
@pytest.mark.parametrize("sim", [3, 4, 5, 6, 7, 8])
def test_real_t200_runs_beat_the_thesis_on_every_feasible_row(sim):
    """The product's claim: with saturation, lag, deadband and a 13 V supply, mean e_xy at
    or below the thesis's (which assumed ideal thrusters) on the rows whose reference
    fits the envelope (3 is over by 6 % for 6 s and is included anyway)."""
    res = run_offline(scenario(sim), ideal=False)
    m = res.metrics
    assert not m["capsized"]
    assert m["e_xy_m"]["mean"] <= _thesis(sim)["mean_e_xy_m"]
    if sim == 7:
        # starts off the track by (-0.25, +0.10) m: |e| = 0.269 m at t = 0, more than the
        # thesis's printed max of 0.223 m; it never grows beyond the initial offset
        assert m["e_xy_m"]["max"] == pytest.approx(math.hypot(0.25, 0.10), abs=1e-6)
    else:
        assert m["e_xy_m"]["max"] <= _thesis(sim)["max_e_xy_m"]
    if sim == 5:
        assert m["failed_thrusters_detected"] == [1]  # found from ESC current alone


HOLD_S = 30.0  # station-keeping at the end point after the track: where saturation ends


@pytest.mark.slow
@pytest.mark.parametrize("sim", [1, 2, 9])
def test_infeasible_rows_stay_controlled_after_saturation_ends(sim):
    """Rows 1, 2 and 9 saturate the T200s (sims 2 and 9 until the track's last second),
    so each run goes on for 30 s past the end, holding the end point: saturation must
    stop within 5 s, then no windup (the error settles to the centimetres that the 15 N
    disturbance explains) and no limit cycle (in calm water the thrusts go flat)."""
    base = scenario(sim)
    end_s = base.duration_s
    for calm in (False, True):
        scn = replace(base, environment=Environment()) if calm else base
        res = run_offline(scn, ideal=False, hold_s=HOLD_S)
        log = res.log
        t = log.col("t_s")
        sat = log.col("saturated") > 0.5
        e_xy, e_psi = tracking_errors(log)
        forces = log.cols("f1_n", "f2_n", "f3_n", "f4_n")
        assert not res.metrics["capsized"]
        assert res.metrics["sim_time_s"] == pytest.approx(end_s + HOLD_S, abs=0.011)
        assert np.all(forces <= 40.5) and np.all(forces >= -32.0)  # limits held at 13 V
        if not calm:
            assert sat[t < end_s].mean() > 0.03, "the row really saturates on the track"
        assert not np.any(sat[t > end_s + 5.0]), "saturation ends after the reference"
        late = t > end_s + HOLD_S - 20.0
        assert np.max(e_xy[late]) < (0.01 if calm else 0.03)
        if calm:  # nothing left to fight: a limit cycle would show as ringing thrust
            assert np.max(np.std(forces[late], axis=0)) < 1.0
            # with (almost) no thrust demanded the T200 deadband quantises the yaw moment
            # (the smallest thrust is ~0.4 N at the deadband edge): the heading hunts by
            # a few degrees (sim 2: up to ~5 deg); README "Known gaps"
            assert np.max(np.abs(e_psi[late])) < math.radians(6.0)
        else:
            assert np.max(np.abs(e_psi[late])) < math.radians(0.5)


@pytest.mark.slow
@pytest.mark.parametrize("sim", [4, 5])
def test_station_keeping_after_the_ellipse_does_not_limit_cycle(sim):
    """Regression: the ellipse ends with the bow pointing north, so the inertial y loop
    pushes through surge, whose drag is 20x smaller than the sway drag its gains were once
    designed with; behind the 0.1 s lag that loop was unstable (+0.12 1/s) and held the end
    point in a +-0.3 m, +-28 N saturating limit cycle. Heading-robust gains (designed
    against the smaller drag) hold it still."""
    base = scenario(sim)
    res = run_offline(replace(base, environment=Environment()), ideal=False, hold_s=HOLD_S)
    t = res.log.col("t_s")
    e_xy, _ = tracking_errors(res.log)
    late = t > base.duration_s + HOLD_S - 20.0
    forces = res.log.cols("f1_n", "f2_n", "f3_n", "f4_n")[late]
    assert np.max(e_xy[late]) < 0.01
    assert np.max(np.std(forces, axis=0)) < 1.0


@pytest.mark.slow
def test_ideal_runs_reproduce_or_explain_the_thesis_rows():
    """With ideal actuators and the thesis's gains: within 2x of the thesis's mean e_xy and
    mean |e_psi|, or evidence why not. An error e held against a PID of gain Kp needs an
    unbalanced force of about Kp * e; our runs show the model (drag, current, wind, the
    15 N disturbance, the reference's inertia) asks for several times less, so the
    thesis's printed errors are inconsistent with its printed gains. Sim 2 capsizes:
    unlimited thrusters push over 1 kN through a thrust line 0.40 m below G (a heeling
    moment far past the 252 N*m/rad roll stiffness). README 'Thesis scenarios' tabulates it.
    """
    explained_xy, explained_psi, unexplained_psi = [], [], []
    for n in range(1, 10):
        s = scenario(n)
        m = run_offline(s, ideal=True).metrics
        if m["capsized"]:
            assert n == 2
            assert m["tau_xy_n"]["max"] * 0.40 > 252.0 * 1.0
            # the cause, shown by the counterfactual: thrust applied at G's height (the
            # thesis's model apparently has no thrust-line offset) does not capsize
            at_g = load_vessel(profile="thesis").with_values(Lzt_m=0.0)
            m_g = run_offline(s, ideal=True, vessel=at_g).metrics
            assert not m_g["capsized"] and m_g["sim_time_s"] == pytest.approx(70.0)
            assert m_g["e_xy_m"]["mean"] < s.thesis["mean_e_xy_m"]
            continue
        mean, thesis = m["e_xy_m"]["mean"], s.thesis["mean_e_xy_m"]
        if not 0.5 * thesis <= mean <= 2.0 * thesis:
            assert mean < thesis  # never worse than the thesis
            kp = max(s.gains_thesis.x.kp, s.gains_thesis.y.kp)
            assert kp * thesis > 3.0 * m["tau_xy_n"]["mean"], n
            explained_xy.append(n)
        mean, thesis = m["e_psi_deg"]["mean"], s.thesis["mean_abs_e_psi_deg"]
        if not 0.5 * thesis <= mean <= 2.0 * thesis:
            assert mean < thesis
            if s.gains_thesis.psi.kp * math.radians(thesis) > 3.0 * m["tau_n_nm"]["mean"]:
                explained_psi.append(n)
            else:
                unexplained_psi.append(n)
    print("rows explained by the implied-force argument: e_xy", explained_xy,
          "e_psi", explained_psi, "; e_psi better than the thesis, unexplained:",
          unexplained_psi)
    assert explained_xy == [1, 3, 4, 5, 7, 8, 9]
    assert unexplained_psi == [1]  # README: LOS at the corner; the thesis's e_psi definition


@pytest.mark.slow
def test_same_seed_same_metrics_and_other_seed_differs():
    s = scenario(4)
    a = run_offline(s, duration_s=20.0).metrics
    b = run_offline(s, duration_s=20.0).metrics
    c = run_offline(s, seed=99, duration_s=20.0).metrics
    assert without_wall_clock(a) == without_wall_clock(b)
    assert without_wall_clock(a) != without_wall_clock(c)


@pytest.mark.slow
def test_summary_table_marks_rows_better_or_infeasible():
    rows = []
    for n, ideal in ((6, False), (9, False)):
        s = replace(scenario(n))
        r = run_offline(s, ideal=ideal, duration_s=60.0)
        rows.append({"sim": s.name, "ideal": ideal, "metrics": r.metrics, "thesis": s.thesis})
    table = format_table(rows)
    assert "| 6 |" in table and "better" in table.splitlines()[2]
    assert "infeasible ref." in table.splitlines()[3]
    assert not math.isnan(rows[0]["metrics"]["e_xy_m"]["mean"])


@pytest.mark.slow
@pytest.mark.parametrize("sim", [2, 9])
def test_retimed_infeasible_references_fit_the_envelope_and_are_tracked(sim):
    """Slowing sims 2 and 9 down along their own paths (autopilot.planning.retiming) makes them
    feasible; the T200s then follow them with far less error and no long saturation."""
    plain = run_offline(scenario(sim)).metrics
    res = run_offline(scenario(sim), retime_reference=True).metrics
    r = res["retimed"]
    assert r["peak_envelope_fraction"] <= 0.91 and r["converged"]
    assert r["duration_s"] > r["original_duration_s"]
    assert res["feasibility"]["spans_over_100pct_s"] == []
    assert res["e_xy_m"]["mean"] < 0.5 * plain["e_xy_m"]["mean"]
    assert res["thrust_saturated_fraction"] < 0.5 * plain["thrust_saturated_fraction"]


def test_the_offline_battery_drains_as_the_sitls_does():
    """The ESC samples carry each ESC's charge counter (sitl.esc.charge_mah, as the sitl
    counts it), so the autopilot's ESC battery monitor drains offline too."""
    seen = {}
    res = run_offline(scenario(3), duration_s=20.0,
                      on_step=lambda vehicle, _t: seen.setdefault("vehicle", vehicle))
    bat = seen["vehicle"].battery.state()
    pack_mah = float(np.sum(res.log.col("current_a"))) / CONTROL_HZ / 3.6
    assert pack_mah > 5.0  # 20 s at tens of amps
    assert bat.consumed_mah == pytest.approx(pack_mah, rel=1e-9)
    assert bat.remaining_pct < 100


def test_the_thesis_table_says_when_a_run_capsized():
    """A capsized run's errors cover only the time before it: the table says so."""
    def metrics(capsized: bool) -> dict:
        return {"e_xy_m": {"mean": 0.007, "max": 0.058}, "e_psi_deg": {"mean": 8.35},
                "feasibility": {"peak_envelope_fraction": 3.03},
                "thrust_saturated_fraction": 0.249, "capsized": capsized,
                "sim_time_s": 62.1 if capsized else 70.0}
    thesis = {"mean_e_xy_m": 0.030, "max_e_xy_m": 0.054, "mean_abs_e_psi_deg": 1.21}
    rows = [{"sim": "sim2", "ideal": True, "metrics": metrics(True), "thesis": thesis},
            {"sim": "sim2", "ideal": False, "metrics": metrics(False), "thesis": thesis}]
    row = format_table(rows).splitlines()[2].split(" | ")
    assert row[3] == "0.007 / 0.058 (capsized at 62.1 s)"  # the ideal run
    assert row[5] == "0.007 / 0.058"  # the T200 run, upright
