"""SIM_* parameters in process (docs/injection.md#parameters): the one table, the
direction convention, what each value does to the simulator and the sensors, refusals
with the range, the autopilot's relay, and determinism."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from autopilot.core.params import ParamRangeError, ParamStore
from autopilot.sim_params import SimParamRelay, sim_param_specs
from links.sim_params import (
    SIM_PARAMS,
    from_cw_north_deg,
    load_sim_params,
    toward_ccw_east_deg,
)
from sitl.environment import Environment, Flow
from sitl.sensors import Home, SensorNoise, SensorSuite, sample_truth
from sitl.sim_params import SimParams
from sitl.simulator import Simulator
from sitl.state_index import WIND
from sitl.vessel import load_vessel

FULL_AHEAD = np.full(4, 1800.0)  # [us]


def make(env: Environment | None = None, supply_v: float | None = 13.0, seed: int = 3):
    sim = Simulator(load_vessel(profile="thesis"), env or Environment(), seeds=seed,
                    fixed_voltage_v=supply_v)
    sensors = SensorSuite(SensorNoise(), Home(), seed)
    return sim, sensors, SimParams(sim, sensors, seed)


def run(sim: Simulator, pwm: np.ndarray, seconds: float) -> None:
    for _ in range(round(seconds / 0.01)):
        sim.step(pwm, 2)


# --- the table -------------------------------------------------------------------------
def test_the_table_has_ardupilots_names_and_ranges_and_the_autopilot_lists_the_same():
    names = set(SIM_PARAMS)
    assert {"SIM_WIND_SPD", "SIM_WIND_DIR", "SIM_WIND_TURB", "SIM_TIDE_SPEED", "SIM_TIDE_DIR",
            "SIM_ENGINE_FAIL", "SIM_ENGINE_MUL", "SIM_GPS1_ENABLE", "SIM_BATT_VOLTAGE",
            "SIM_BATT_CAP_AH"} <= names
    assert {"SIM_DIST_FORCE", "SIM_ENGINE_STUCK", "SIM_GPS_NOISE"} <= names  # ours
    assert all(len(n) <= 16 for n in names)
    # ArduPilot's defaults (docs/ardurover.md#sitl-parameters): wind from 180, MUL 0, GPS on
    assert SIM_PARAMS["SIM_WIND_DIR"].default == 180.0
    assert SIM_PARAMS["SIM_ENGINE_MUL"].default == 0.0
    assert SIM_PARAMS["SIM_GPS1_ENABLE"].default == 1.0
    specs = {s.name: s for s in sim_param_specs()}
    assert set(specs) == names
    for name, p in SIM_PARAMS.items():
        assert (specs[name].min, specs[name].max, specs[name].unit) == (p.min, p.max, p.unit)


def test_the_document_lists_every_parameter_with_its_unit():
    doc = (Path(__file__).resolve().parents[1] / "docs" / "injection.md").read_text()
    rows = {line.split("|")[1].strip(" `"): line for line in doc.splitlines()
            if line.startswith("| `SIM_")}
    assert set(rows) == set(SIM_PARAMS)
    for name, p in SIM_PARAMS.items():
        assert f"| {p.unit} |" in rows[name] or (not p.unit and "| – |" in rows[name]) or \
            "bitmask" in rows[name] or "0/1" in rows[name], name


def test_a_bad_table_names_the_file_and_field(tmp_path):
    bad = tmp_path / "sim.toml"
    bad.write_text('[SIM_X]\ntype = "float"\ndefault = 5.0\nmin = 0.0\nmax = 1.0\nunit = ""\n'
                   'description = "d"\nsource = "s"\nardupilot = "a"\n')
    with pytest.raises(Exception, match=r"sim.toml.*SIM_X.default.*5"):
        load_sim_params(bad)


def test_a_refused_gap_outside_the_range_is_named(tmp_path):
    bad = tmp_path / "sim.toml"
    bad.write_text('[SIM_X]\ntype = "float"\ndefault = 0.0\nmin = 0.0\nmax = 20.0\nunit = "V"\n'
                   'description = "d"\nsource = "s"\nardupilot = "a"\n'
                   'refused_between = [5.0, 30.0]\n')
    with pytest.raises(Exception, match=r"sim.toml.*SIM_X.refused_between"):
        load_sim_params(bad)


@pytest.mark.parametrize(("from_deg", "toward_deg"), [(0, 270), (90, 180), (180, 90),
                                                      (270, 0), (236.3, 33.7)])
def test_directions_where_the_flow_comes_from_become_where_it_goes(from_deg, toward_deg):
    assert toward_ccw_east_deg(from_deg) == pytest.approx(toward_deg % 360)
    assert from_cw_north_deg(toward_ccw_east_deg(from_deg)) == pytest.approx(from_deg % 360)


# --- what each value does --------------------------------------------------------------
def test_the_options_give_the_initial_values():
    _sim, _s, p = make(Environment(Flow(0.2, 45.0), Flow(3.0, 30.0), 15.0), supply_v=13.0)
    v = p.values
    assert (v["SIM_WIND_SPD"], v["SIM_WIND_DIR"]) == (3.0, pytest.approx(240.0))
    assert (v["SIM_TIDE_SPEED"], v["SIM_TIDE_DIR"]) == (0.2, pytest.approx(225.0))
    assert (v["SIM_DIST_FORCE"], v["SIM_BATT_VOLTAGE"]) == (15.0, 13.0)
    assert v["SIM_BATT_CAP_AH"] == pytest.approx(load_vessel().capacity_ah)


def test_wind_from_the_north_at_6_mps_blows_south_from_the_next_step():
    sim, _s, p = make()
    sim.step(FULL_AHEAD, 2)
    assert p.set("SIM_WIND_SPD", 6.0) is None and p.set("SIM_WIND_DIR", 0.0) is None
    sim.step(FULL_AHEAD, 2)
    assert sim.U[0, WIND] == pytest.approx([0.0, -6.0], abs=1e-12)


def test_a_new_mean_wind_or_tide_keeps_the_slow_variation_the_options_gave():
    varying = Flow(3.0, 0.0, speed_amplitude_mps=1.0, direction_amplitude_deg=20.0,
                   period_s=300.0)
    sim, _s, p = make(Environment(current=varying, wind=varying))
    p.set("SIM_WIND_SPD", 6.0)
    p.set("SIM_TIDE_SPEED", 0.5)  # below the amplitude: the swing is capped at the mean
    wind, tide = sim.environment.wind, sim.environment.current
    assert (wind.speed_mps, wind.speed_amplitude_mps, wind.direction_amplitude_deg,
            wind.period_s) == (6.0, 1.0, 20.0, 300.0)
    assert (tide.speed_mps, tide.speed_amplitude_mps, tide.period_s) == (0.5, 0.5, 300.0)
    p.set("SIM_TIDE_SPEED", 2.0)  # the swing the run started with comes back
    assert sim.environment.current.speed_amplitude_mps == 1.0
    # a quarter period in: the speed at its crest, the direction swung by its amplitude
    vx, vy = wind.velocity(75.0)
    assert math.hypot(vx, vy) == pytest.approx(7.0)
    assert math.degrees(math.atan2(vy, vx)) == pytest.approx(wind.direction_deg + 20.0)


def test_tide_sets_the_water_current_and_the_hull_drifts_with_it():
    sim, _s, p = make(supply_v=None)
    p.set("SIM_TIDE_SPEED", 0.5)
    p.set("SIM_TIDE_DIR", 90.0)  # from the east: toward the west
    run(sim, np.full(4, 1500.0), 60.0)
    vx, vy = sim.inertial_velocity()[0, :2]
    assert -0.5 <= vx < -0.42 and abs(vy) < 0.01  # drifting west, toward the water's speed


def test_engine_fail_and_mul_scale_the_masked_thrusters_as_ardupilot_does():
    sim, _s, p = make()
    run(sim, FULL_AHEAD, 1.0)
    healthy = sim.thrust_n[0].copy()
    assert p.set("SIM_ENGINE_FAIL", 1) is None  # MUL 0: thruster 1 lost
    run(sim, FULL_AHEAD, 1.0)
    assert sim.thrust_n[0, 0] == 0.0
    assert sim.thrust_n[0, 1:] == pytest.approx(healthy[1:], rel=0.02)
    p.set("SIM_ENGINE_MUL", 0.5)
    run(sim, FULL_AHEAD, 1.0)
    assert sim.thrust_n[0, 0] == pytest.approx(0.5 * healthy[0], rel=0.02)
    p.set("SIM_ENGINE_FAIL", 0)
    run(sim, FULL_AHEAD, 1.0)
    assert sim.thrust_n[0] == pytest.approx(healthy, rel=0.02)


def test_a_stuck_thruster_keeps_the_pulse_it_had():
    sim, _s, p = make()
    run(sim, FULL_AHEAD, 1.0)
    full = sim.thrust_n[0, 2]
    p.set("SIM_ENGINE_STUCK", 4)  # bit 2: thruster 3
    run(sim, np.full(4, 1500.0), 1.0)
    assert sim.thrust_n[0, 2] == pytest.approx(full, rel=0.01) and full > 10.0
    assert np.abs(sim.thrust_n[0, [0, 1, 3]]).max() < 0.01  # [N]: neutral


def test_supply_voltage_fixed_at_run_time_and_back_to_the_battery():
    sim, _s, p = make(supply_v=None)
    sim.step(FULL_AHEAD, 2)
    pack_v = float(sim.voltage_v[0])
    assert 14.0 < pack_v < 17.0
    assert p.set("SIM_BATT_VOLTAGE", 11.5) is None
    sim.step(FULL_AHEAD, 2)
    assert sim.voltage_v[0] == 11.5
    why = p.set("SIM_BATT_VOLTAGE", 5.0)
    assert "not between 0 and 10" in why and p.values["SIM_BATT_VOLTAGE"] == 11.5
    p.set("SIM_BATT_VOLTAGE", 0.0)
    sim.step(FULL_AHEAD, 2)
    assert sim.voltage_v[0] == pytest.approx(pack_v, abs=0.2)


def test_a_small_capacity_drains_the_pack():
    sim, _s, p = make(supply_v=None)
    run(sim, FULL_AHEAD, 5.0)
    soc = float(sim.soc[0])
    used = float(sim.consumed_ah[0])
    p.set("SIM_BATT_CAP_AH", 0.2)
    assert float(sim.soc[0]) == pytest.approx(soc - used / 0.2 + used / sim_capacity0(),
                                              abs=1e-6)
    v0 = float(sim.voltage_v[0])
    run(sim, FULL_AHEAD, 5.0)
    assert float(sim.soc[0]) < soc - 0.1 and float(sim.voltage_v[0]) < v0


def sim_capacity0() -> float:
    return load_vessel(profile="thesis").capacity_ah


def test_gps_off_reports_no_fix_and_gps_noise_scales_the_error():
    sim, sensors, p = make()
    truth = sample_truth(sim, 0)
    assert sensors.gps(truth).fix_type >= 3
    p.set("SIM_GPS1_ENABLE", 0)
    assert sensors.gps(truth).fix_type < 3
    p.set("SIM_GPS1_ENABLE", 1)
    p.set("SIM_GPS_NOISE", 4.0)
    assert sensors.noise.gps_pos_m == 4.0


def test_disturbance_bound_changes_but_keeps_its_seeded_profile():
    sim, _s, p = make(Environment(disturbance_magnitude_n=15.0))
    f15 = sim.disturbance.force(33.3).copy()
    p.set("SIM_DIST_FORCE", 30.0)
    assert sim.disturbance.force(33.3) == pytest.approx(2.0 * f15)
    forces = np.array([sim.disturbance.force(t)[0] for t in np.arange(0, 200, 0.5)])
    assert np.abs(forces).max() <= 30.0 + 1e-9 and np.abs(forces).max() > 20.0


def test_turbulence_is_bounded_and_seeded():
    def gusts(seed: int) -> np.ndarray:
        sim, _s, p = make(Environment(wind=Flow(5.0, 0.0)), seed=seed)
        p.set("SIM_WIND_TURB", 2.0)
        out = []
        for _ in range(3000):
            sim.step(FULL_AHEAD, 2)
            out.append(sim.U[0, WIND] - [5.0, 0.0])
        return np.array(out)

    a, b, c = gusts(1), gusts(1), gusts(2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.abs(a).max() <= 2.0 + 1e-9 and np.abs(a).max() > 1.0


@pytest.mark.parametrize(("name", "value"), [("SIM_WIND_SPD", -1.0), ("SIM_WIND_SPD", 31.0),
                                             ("SIM_ENGINE_FAIL", 16), ("SIM_ENGINE_FAIL", 1.5),
                                             ("SIM_ENGINE_MUL", 1.2), ("SIM_WIND_DIR", math.nan)])
def test_out_of_range_is_refused_with_the_range_and_not_applied(name, value):
    _sim, _s, p = make()
    before = dict(p.values)
    why = p.set(name, value)
    assert why is not None and name in why and SIM_PARAMS[name].range_text() in why
    assert p.values == before


def test_same_sets_at_the_same_frames_give_identical_runs():
    def flight() -> np.ndarray:
        sim, _s, p = make(Environment(Flow(0.2, 45.0), Flow(2.7, 33.7), 15.0))
        for k in range(1500):
            if k == 300:
                p.set("SIM_WIND_SPD", 8.0)
            if k == 700:
                p.set("SIM_ENGINE_FAIL", 2)
            sim.step(FULL_AHEAD if k % 200 < 100 else np.full(4, 1300.0), 2)
        return sim.X.copy()

    assert np.array_equal(flight(), flight())


# --- the autopilot's relay -------------------------------------------------------------
class FakeSim:
    def __init__(self) -> None:
        self.sent: list[tuple[str, float]] = []
        self.lists = 0
        self.param_values: list[tuple[str, float]] = []

    def send_param_set(self, name: str, value: float, is_int: bool) -> None:
        self.sent.append((name, value))

    def request_param_list(self) -> None:
        self.lists += 1


def test_the_relay_forwards_sets_and_keeps_what_the_simulator_applies():
    store = ParamStore.from_table(extra_specs=sim_param_specs())
    sim, said = FakeSim(), []
    relay = SimParamRelay(store, sim, lambda sev, text: said.append(text))
    relay.tick(0.0)
    assert sim.lists == 1  # asks until the simulator answers
    sim.param_values = [("SIM_WIND_SPD", 2.7), ("SIM_WIND_DIR", 236.3)]  # its announcement
    relay.tick(0.1)
    assert store["SIM_WIND_SPD"] == pytest.approx(2.7) and sim.sent == []  # not echoed
    relay.tick(2.0)
    assert sim.lists == 1  # synced: no more list requests
    store.set("SIM_WIND_SPD", 6.0)  # what the GCS's PARAM_SET does
    assert sim.sent == [("SIM_WIND_SPD", 6.0)]
    relay.tick(3.5)
    assert sim.sent[-1] == ("SIM_WIND_SPD", 6.0)  # unanswered: re-sent
    sim.param_values = [("SIM_WIND_SPD", 6.0)]
    relay.tick(3.6)
    with pytest.raises(ParamRangeError, match="not between 0 and 10"):  # the table's gap
        store.set("SIM_BATT_VOLTAGE", 5.0)
    store.set("SIM_TIDE_SPEED", 1.0)
    sim.param_values = [("SIM_TIDE_SPEED", 0.0)]  # a simulator that keeps its old value
    relay.tick(3.7)
    assert store["SIM_TIDE_SPEED"] == 0.0  # a read returns what the simulator applies
    assert said == ["SIM_TIDE_SPEED 1 refused by the sim, kept 0"]
    n = len(sim.sent)
    relay.tick(10.0)
    assert len(sim.sent) == n  # answered: nothing is pending any more
