"""Scenario files: one run of the thesis (or a user's rehearsal), validated at load.

A scenario names a track file and says everything else about a run: heading law,
environment (current, wind, disturbance and its seed, supply voltage), initial offset,
failed thrusters, the pole-placement design values, the thesis's gains (used with ideal
actuators) and gains for the real T200s, and the thesis's published results for the
report. It is split here into what the simulator gets (environment, faults, initial
state) and what the autopilot gets (trajectory, gains, limits), because the two
processes must not share objects.

Errors name the file and the field once (`ScenarioError`, read with datafile.Table);
nothing is half-loaded.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from autopilot.control.gains import AxisGains, Gains
from autopilot.core.trajectory import Trajectory
from autopilot.planning.tracks import TrackFileError, heading_law, load_track
from autopilot.vehicle.settings import AHRS_TRUTH
from datafile import DataFileError, Table
from gcs_scripts.track_files import SCENARIO_KEYS
from rehearsal.navigation import nav_params
from sitl.environment import Environment, Flow
from sitl.sensor_profiles import SensorProfile

THESIS_RESULT_KEYS = ("mean_e_xy_m", "max_e_xy_m", "min_e_xy_m", "rmse_e_xy_m",
                      "mean_abs_e_psi_deg")


#: The hull profiles of the packaged vessel file (sitl/data/roboboat.toml).
VESSEL_PROFILES = ("thesis", "realistic")


class ScenarioError(DataFileError):
    """A scenario file is invalid; the message names the file and the field once."""

    @property
    def path(self) -> str:
        return self.file or ""


@dataclass(frozen=True)
class Design:
    """Pole-placement design values per DOF (docs/scenarios.md, effective values)."""

    tp_s: float
    ts_s: float
    a: tuple[float, float, float]
    current_speed_mps: float


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    path: str
    trajectory: Trajectory
    environment: Environment
    seed: int
    supply_voltage_v: float | None  # None: the vessel's battery
    failed_thrusters: tuple[int, ...]  # 0-based (thesis thruster k is index k - 1)
    fail_at_s: float
    start_on_reference: bool
    design: Design | None
    gains_thesis: Gains
    gains_real: Gains
    feedforward_real: bool
    disturbance_observer_real: bool = False
    thesis: dict[str, float] = field(default_factory=dict)
    #: the simulated hull (sitl/data/roboboat.toml): `thesis` for the reproduction, or
    #: `realistic` (damped roll and pitch) for rehearsals built on a thesis track
    vessel_profile: str = "thesis"

    @property
    def duration_s(self) -> float:
        return self.trajectory.duration_s


def _gains(r: Table) -> Gains:
    r.check_keys(("x", "y", "psi", "feedforward", "disturbance_observer"))
    axes = []
    for dof in ("x", "y", "psi"):
        kp, ki, kd = r.numbers(dof, length=3)
        if kp < 0 or ki < 0:
            raise r.error(dof, "kp and ki must be >= 0")
        axes.append(AxisGains(kp, ki, kd))
    return Gains(*axes)


def _failed_thrusters(vessel: Table) -> tuple[int, ...]:
    raw = vessel.raw("failed_thrusters", [])
    if (not isinstance(raw, list)
            or not all(isinstance(k, int) and not isinstance(k, bool) and 1 <= k <= 4
                       for k in raw)):
        raise vessel.error("failed_thrusters", "expected a list of thruster numbers 1..4 "
                           f"(thesis numbering), got {raw!r}")
    return tuple(sorted({k - 1 for k in raw}))


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file."""
    p = Path(path)
    sp = str(p)
    r = Table.read(p, ScenarioError)
    r.check_keys(SCENARIO_KEYS)
    name = r.text("name", p.stem)
    track_file = (p.parent / r.text("track")).resolve()
    vessel = r.table("vessel", optional=True)
    vessel.check_keys(("initial_offset_m", "failed_thrusters", "fail_at_s",
                       "start_on_reference", "profile"))
    ox, oy = vessel.numbers("initial_offset_m", [0.0, 0.0], length=2)
    heading = heading_law(r.table("heading")) if "heading" in r else None
    try:
        trajectory = load_track(track_file, heading=heading, initial_offset_m=(ox, oy))
    except TrackFileError as exc:
        # the track file's own error (its file and field) under the scenario's name
        raise ScenarioError(sp, "track", str(exc), detail=f"track file {exc}") from None
    failed = _failed_thrusters(vessel)

    env = r.table("environment")
    env.check_keys(("current_speed_mps", "current_direction_deg", "wind_speed_mps",
                    "wind_direction_deg", "disturbance_n", "disturbance_hold_s", "seed",
                    "supply_voltage_v"))
    environment = Environment(
        Flow(env.number("current_speed_mps", 0.0, lo=0.0, hi=3.0, unit="m/s"),
             env.number("current_direction_deg", 0.0)),
        Flow(env.number("wind_speed_mps", 0.0, lo=0.0, hi=30.0, unit="m/s"),
             env.number("wind_direction_deg", 0.0)),
        env.number("disturbance_n", 0.0, lo=0.0, hi=200.0, unit="N"),
        env.number("disturbance_hold_s", 2.0, lo=0.01, hi=600.0, unit="s"))
    seed = int(env.number("seed", 0, lo=0, hi=2**31 - 1))
    supply = (env.number("supply_voltage_v", lo=10.0, hi=20.0, unit="V")
              if "supply_voltage_v" in env else None)

    design = None
    if "design" in r:
        d = r.table("design")
        d.check_keys(("tp_s", "ts_s", "a", "current_speed_mps"))
        a1, a2, a3 = d.numbers("a", length=3)
        design = Design(d.number("tp_s", lo=1e-3, unit="s"), d.number("ts_s", lo=1e-3, unit="s"),
                        (a1, a2, a3),
                        d.number("current_speed_mps", 0.0, lo=0.0, hi=3.0, unit="m/s"))
    g = r.table("gains")
    g.check_keys(("thesis", "real"))
    gains_thesis = _gains(g.table("thesis"))
    real = g.table("real")
    gains_real = _gains(real)
    thesis: dict[str, float] = {}
    if "thesis_results" in r:
        t = r.table("thesis_results")
        t.check_keys(THESIS_RESULT_KEYS)
        thesis = {k: t.number(k, lo=0.0) for k in THESIS_RESULT_KEYS}
    return Scenario(
        name=name, description=r.text("description", ""), path=sp, trajectory=trajectory,
        environment=environment, seed=seed, supply_voltage_v=supply, failed_thrusters=failed,
        fail_at_s=vessel.number("fail_at_s", 0.0, lo=0.0, unit="s"),
        start_on_reference=vessel.boolean("start_on_reference", True),
        design=design, gains_thesis=gains_thesis, gains_real=gains_real,
        feedforward_real=real.boolean("feedforward", True),
        disturbance_observer_real=real.boolean("disturbance_observer", False), thesis=thesis,
        vessel_profile=vessel.text("profile", "thesis", choices=VESSEL_PROFILES))


def autopilot_params(scn: Scenario, ideal: bool = False,
                     sensors: SensorProfile | None = None) -> dict[str, float]:
    """The autopilot parameters a scenario sets: its gains (the thesis's with ideal
    thrusters, the real-actuator ones otherwise), LOS look-ahead, feedforward, believed
    current, and the state source: truth feedback without a sensor profile (the thesis
    reproduction), else the EKF set up for the profile (rehearsal.navigation). The
    offline runner and the MAVLink rehearsal both use it."""
    g = scn.gains_thesis if ideal else scn.gains_real
    params: dict[str, float] = {}
    for dof, axis in (("X", g.x), ("Y", g.y), ("PSI", g.psi)):
        params |= {f"PID_{dof}_P": axis.kp, f"PID_{dof}_I": axis.ki, f"PID_{dof}_D": axis.kd}
    if scn.trajectory.t_lat_s is not None:
        params["LOS_TLAT"] = scn.trajectory.t_lat_s
    params["FF_ENABLE"] = 1.0 if scn.feedforward_real and not ideal else 0.0
    cvx, cvy = scn.environment.current.velocity(0.0)
    params["CUR_VX_MPS"], params["CUR_VY_MPS"] = cvx, cvy
    params["AHRS_EKF_TYPE"] = AHRS_TRUTH  # truth feedback, as the thesis reproduction requires
    params["DOB_ENABLE"] = 1.0 if scn.disturbance_observer_real and not ideal else 0.0
    if sensors is not None:
        params |= nav_params(sensors)
    return params
