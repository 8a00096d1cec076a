"""`roboboat-offline`: close the loop in one process, no MAVLink.

The simulator (200 Hz RK4, T200 ESCs or ideal thrusters) and the autopilot's tracking
loop (100 Hz) run in lockstep in this process. By default the controller is fed the
simulator's true state (truth feedback, as the thesis reproduction requires); with
`--sensors PROFILE` it flies on its EKF fed with the sitl's sensor models
(rehearsal.sensor_frames), as `roboboat-rehearse --sensors` does. Every metric is
computed from the truth. This is the reference the MAVLink rehearsal is compared
against, and the fastest way to try gains.

    roboboat-offline missions/thesis/sim3.toml --out runs/sim3 [--ideal-actuators] [--seed S]
                     [--sensors gnss|rtk|ideal]
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from autopilot.control.allocation import AllocationConfig
from autopilot.control.thrust_curve import max_thrust_n, min_thrust_n
from autopilot.core.messages import EscSample, GpsFix, SensorFrame
from autopilot.core.params import ParamStore
from autopilot.core.vehicle_model import VehicleModel, load_vehicle_model
from autopilot.planning.feasibility import Feasibility, check_reference
from autopilot.planning.retiming import RetimedResult, retime
from autopilot.vehicle.events import StatusText
from autopilot.vehicle.vehicle import Vehicle
from links.gcs import Mode
from links.sim import N_THRUSTERS
from rehearsal.metrics import compute_metrics, navigation_metrics
from rehearsal.mission import initial_pose, load_mission
from rehearsal.report import summary_line
from rehearsal.report_folder import event_rows, vehicle_event_rows, write_folder
from rehearsal.runlog import IDX, RunLog
from rehearsal.scenario import (
    VESSEL_PROFILES,
    Scenario,
    ScenarioError,
    autopilot_params,
    load_scenario,
)
from rehearsal.sensor_frames import SensorFrames
from sitl.conditions import run_conditions
from sitl.esc import charge_mah
from sitl.frames import planar_truth
from sitl.options import SitlOptions
from sitl.sensor_faults import GpsFault
from sitl.sensor_profiles import SensorProfile, load_sensor_profile
from sitl.sensors import Home
from sitl.simulator import Event, Simulator
from sitl.state_index import DISTURBANCE, State, Supply
from sitl.vessel import Vessel, load_vessel

log = logging.getLogger("roboboat.offline")

#: The sitl's physics and frame rates (its defaults): the two runners step alike.
PHYSICS_HZ = SitlOptions.physics_hz
CONTROL_HZ = SitlOptions.frame_hz
_HOME = Home()
DEFAULT_HOME = (_HOME.lat_deg, _HOME.lon_deg, _HOME.alt_m)


@dataclass
class RunResult:
    scenario: Scenario
    ideal: bool
    seed: int
    metrics: dict
    log: RunLog
    feasibility: Feasibility
    events: list[Event] = field(default_factory=list)
    statustext: list[tuple[float, str]] = field(default_factory=list)
    vehicle_events: list[dict] = field(default_factory=list)  # events.json rows


def envelope_config(model, voltage_v: float) -> AllocationConfig:
    """The thrust envelope the autopilot plans with at this supply voltage."""
    return AllocationConfig(lxt_m=model.Lxt_m, lyt_m=model.Lyt_m,
                            f_max_n=min(model.thrust_max_n, float(max_thrust_n(voltage_v))),
                            f_min_n=max(model.thrust_min_n, float(min_thrust_n(voltage_v))))


def bare_track_conditions(model) -> tuple[AllocationConfig, float, float]:
    """(envelope, current vx, vy [m/s]) a track without a scenario is judged and re-timed
    against: still water, all four thrusters, the autopilot's nominal supply."""
    return envelope_config(model, model.nominal_supply_v), 0.0, 0.0


def planning_voltage(scn: Scenario, model) -> float:
    """The supply [V] a reference is judged against: the scenario's fixed supply, else
    the autopilot's nominal one (what the offline runner and the rehearsal both use)."""
    return scn.supply_voltage_v if scn.supply_voltage_v is not None else model.nominal_supply_v


def feasibility_of(scn: Scenario, model, voltage_v: float) -> Feasibility:
    cvx, cvy = scn.environment.current.velocity(0.0)
    return check_reference(scn.trajectory, model, envelope_config(model, voltage_v), cvx, cvy,
                           scn.failed_thrusters)


def retimed_scenario(scn: Scenario, model, voltage_v: float,
                     target_fraction: float = 0.9) -> tuple[Scenario, RetimedResult]:
    """The scenario with its reference slowed along its path to fit the envelope
    (autopilot.planning.retiming); a feasible reference comes back unchanged."""
    cvx, cvy = scn.environment.current.velocity(0.0)
    res = retime(scn.trajectory, model, envelope_config(model, voltage_v), cvx, cvy,
                 scn.failed_thrusters, target_fraction)
    return replace(scn, trajectory=res.trajectory), res


def offline_vehicle(scn: Scenario, model: VehicleModel, ideal: bool,
                    sensors: SensorProfile | None = None) -> Vehicle:
    """The autopilot's Vehicle, configured as the rehearsal configures it over MAVLink,
    with the scenario's track as its AUTO plan."""
    params = ParamStore.from_table()
    params.set("SCHED_LOOP_RATE", CONTROL_HZ)
    for name, value in autopilot_params(scn, ideal, sensors).items():
        params.set(name, value)
    vehicle = Vehicle(params, model=model, ideal_actuators=ideal)
    vehicle.sim_alive = True
    vehicle.load_track(scn.trajectory)
    return vehicle


def _esc(sim: Simulator, consumed_mah: np.ndarray) -> EscSample:
    """The ESC telemetry of this frame, with each ESC's charge counter (the sitl's count,
    unrounded: the wire carries whole mAh, so a BATT_*_MAH threshold may trip a frame
    apart on the two paths)."""
    return EscSample(float(sim.voltage_v[0]), sim.current_a[0].copy(), sim.rpm[0].copy(),
                     consumed_mah.copy())


def _frame(sim: Simulator, k: int, t_s: float, consumed_mah: np.ndarray) -> SensorFrame:
    """What the autopilot would learn from frame k with truth feedback: truth, the ESCs,
    and a GPS fix at the local origin (home) on the first frame."""
    truth = planar_truth(sim.X)[0]
    gps = GpsFix(*DEFAULT_HOME, 0.0, 0.0, 3) if k == 0 else None
    zero = (0.0, 0.0, 0.0)
    return SensorFrame(round(t_s * 1e6), tuple(float(v) for v in truth), zero, zero, zero,
                       _esc(sim, consumed_mah), gps, t_s=t_s)


def _arm_in_auto(vehicle: Vehicle, scn: Scenario) -> None:
    for why in (vehicle.set_mode(Mode.AUTO), vehicle.arm()):
        if why is not None:
            raise RuntimeError(f"{scn.name}: the vehicle refused to fly: {why}")


def run_offline(scn: Scenario, *, ideal: bool = False, seed: int | None = None,
                profile: str | None = None, duration_s: float | None = None,
                progress: bool = False, retime_reference: bool = False,
                hold_s: float = 0.0, vessel: Vessel | None = None,
                sensors: SensorProfile | None = None,
                gps_faults: tuple[GpsFault, ...] = (),
                on_step: Callable[[Vehicle, float], None] | None = None,
                believed_sensors: SensorProfile | None = None) -> RunResult:
    """One closed-loop run; `duration_s` may shorten it (tests), never lengthen it.

    sensors: fly on the EKF fed with this sensor profile's samples (None: truth
    feedback); gps_faults: GPS outages and glitches on their schedule; on_step: called
    with the vehicle and the sim time after each control step (an observer: tests read
    the estimator there); believed_sensors: the profile the EKF is set up for, when it
    differs from the one flown (an uncalibrated compass, as `--sim '--mag-hard-iron'`
    does to a rehearsal).

    hold_s [s]: keep running after the reference ends, station-keeping at its end point
    and heading (the reference holds both), so what the loop does once saturation is
    over can be watched (windup shows as overshoot, a limit cycle as thrust ringing).
    vessel: the simulated hull instead of the packaged one in `profile` (what-if runs).

    retime_reference: first slow an infeasible reference down along its path until its
    feedforward wrench fits 90 % of the envelope (metrics then carry "retimed")."""
    if not (math.isfinite(hold_s) and hold_s >= 0.0):
        raise ValueError(f"hold_s {hold_s}: must be a finite number of seconds >= 0")
    seed = scn.seed if seed is None else seed
    model = load_vehicle_model()
    voltage = planning_voltage(scn, model)
    retimed = None
    if retime_reference:
        scn, retimed = retimed_scenario(scn, model, voltage)
    hull = vessel if vessel is not None else load_vessel(profile=profile or scn.vessel_profile)
    sim = Simulator(hull, scn.environment, seeds=seed,
                    dt_s=1.0 / PHYSICS_HZ, ideal_actuators=ideal,
                    fixed_voltage_v=scn.supply_voltage_v)
    x0, y0, psi0, u0, v0, r0 = initial_pose(scn)
    sim.X[0, State.X], sim.X[0, State.Y], sim.X[0, State.PSI] = x0, y0, psi0
    sim.X[0, State.U], sim.X[0, State.V], sim.X[0, State.R] = u0, v0, r0

    vehicle = offline_vehicle(scn, model, ideal, believed_sensors or sensors)
    source = SensorFrames(sensors, seed, faults=gps_faults) if sensors is not None else None
    duration = scn.duration_s if duration_s is None else min(duration_s, scn.duration_s)
    duration += hold_s
    n_ctrl = round(duration * CONTROL_HZ)
    nsub = PHYSICS_HZ // CONTROL_HZ
    runlog = RunLog(n_ctrl)
    dt_c = 1.0 / CONTROL_HZ
    failed_applied = False
    mah = np.zeros(N_THRUSTERS)  # each ESC's consumed charge [mAh], as the sitl counts it
    wall0 = time.perf_counter()
    bar = tqdm(total=n_ctrl, disable=not progress, unit="step", desc=scn.name, leave=False,
               mininterval=0.5)
    for k in range(n_ctrl):
        t = k * dt_c
        if not failed_applied and t >= scn.fail_at_s and scn.failed_thrusters:
            for i in scn.failed_thrusters:
                sim.set_fault(i, "dead")
            if ideal:  # the thesis's controller is told; real runs must find out
                mask = sum(1 << i for i in scn.failed_thrusters)
                vehicle.params.set("THR_DISABLE", mask)
            failed_applied = True
        f = _frame(sim, k, t, mah) if source is None else source.frame(
            sim, round(t * 1e6), t, _esc(sim, mah))
        pwm = vehicle.on_frame(f)
        if k == 0:  # the lockstep start: arm in AUTO at t = 0, then answer frame 0
            _arm_in_auto(vehicle, scn)
            pwm = vehicle.on_frame(f)
        out = vehicle.last_output
        cmd = out.forces.f_n if ideal else pwm
        if k == 0:  # started moving: the ESCs are already spun up to the first command
            sim.thrust_n[0] = out.forces.f_n
        truth = f.truth
        row = runlog.row()
        row[IDX["t_s"]:IDX["r_radps"] + 1] = (t, *truth)
        row[IDX["xd_m"]], row[IDX["yd_m"]], row[IDX["psid_rad"]] = (
            out.ref.x_m, out.ref.y_m, out.ref.psi_rad)
        row[IDX["f1_cmd_n"]:IDX["f4_cmd_n"] + 1] = out.forces.f_n
        row[IDX["pwm1_us"]:IDX["pwm4_us"] + 1] = cmd if not ideal else np.nan
        row[IDX["saturated"]] = float(out.forces.saturated)
        row[IDX["f_max_n"]], row[IDX["f_min_n"]] = out.f_limits_n
        row[IDX["tau_x_n"]:IDX["tau_n_nm"] + 1] = (out.tau_cmd.X_n, out.tau_cmd.Y_n,
                                                   out.tau_cmd.N_nm)
        row[IDX["xe_m"]:IDX["psie_rad"] + 1] = vehicle.state[:3]
        if vehicle.nav is not None:
            row[IDX["ekf_flags"]] = vehicle.estimator_status().flags
            if vehicle.nav.gps_xy is not None:
                row[IDX["gps_x_m"]], row[IDX["gps_y_m"]] = vehicle.nav.gps_xy
        if on_step is not None:
            on_step(vehicle, t)
        sim.step(cmd, nsub)
        mah += charge_mah(sim.current_a[0], dt_c)
        row[IDX["f1_n"]:IDX["f4_n"] + 1] = sim.thrust_n[0]
        row[IDX["fdx_n"]:IDX["fdy_n"] + 1] = sim.U[0, DISTURBANCE]
        row[IDX["voltage_v"]] = sim.voltage_v[0]
        row[IDX["current_a"]] = sim.supply[0, Supply.CURRENT_A]
        if sim.capsized[0]:
            log.error("capsized at t=%.2f s; run stopped", sim.t_s)
            break
        if k % 100 == 0:
            bar.update(100)
    # the ESC sample of the last step reaches the vehicle as the next frame would bring it
    vehicle.on_frame(_frame(sim, n_ctrl, n_ctrl * dt_c, mah))
    bar.close()
    wall = time.perf_counter() - wall0
    metrics = compute_metrics(runlog, scenario=scn.name, seed=seed, wall_time_s=wall,
                              track_speed=scn.trajectory.speed_statistics(4001), ideal=ideal)
    feas = feasibility_of(scn, model, voltage)
    metrics["feasibility"] = feas.as_dict()
    metrics["fit_box_excursions"] = int(sim.fit_excursions[0])
    metrics["capsized"] = bool(sim.capsized[0])
    metrics["failed_thrusters_detected"] = sorted(i + 1 for i in vehicle.monitor.failed)
    metrics["vessel_profile"] = hull.profile
    if retimed is not None:
        metrics["retimed"] = retimed.as_dict()
    metrics["supply_voltage_v"] = scn.supply_voltage_v
    metrics["hold_s"] = hold_s
    if duration_s is not None:  # shortened on purpose: the report says so, not "failed"
        metrics["stop_after_s"] = duration_s
    metrics |= navigation_metrics(runlog, sensors)
    metrics["conditions"] = run_conditions(
        scn.environment, supply_v=scn.supply_voltage_v, vessel_profile=hull.profile,
        sensors=sensors.name if sensors is not None else None, seed=seed,
        faults=[(i + 1, "dead", None, scn.fail_at_s) for i in scn.failed_thrusters])
    taken = vehicle.take_events()
    statustext = [(e.t_s, e.text) for e in taken if isinstance(e, StatusText)]
    return RunResult(scn, ideal, seed, metrics, runlog, feas, list(sim.events), statustext,
                     vehicle_event_rows(taken))


def write_outputs(res: RunResult, out: Path, figures: bool = True) -> None:
    """The report folder (rehearsal.report_folder), as roboboat-rehearse writes it."""
    sim_rows = [{"t_s": e.t_s, "kind": e.kind, "detail": e.detail} for e in res.events]
    events = event_rows(sim_rows, res.vehicle_events, statustext=res.statustext)
    write_folder(out, name=res.scenario.name,
                 title=f"{res.scenario.name} ({'ideal' if res.ideal else 'T200'})",
                 description=res.scenario.description, metrics=res.metrics, runlog=res.log,
                 events=events, plan_s=res.scenario.trajectory.duration_s,
                 thesis=res.scenario.thesis, feasibility=res.feasibility, figures=figures)


def _seconds(text: str) -> float:
    """argparse type: a finite, non-negative number of seconds."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number >= 0")
    return value


def _not_a_scenario(path: str) -> str | None:
    """The message for a track file given where a scenario is needed, else None (the
    classification is rehearsal.mission's)."""
    try:
        kind = load_mission(path).kind
    except ValueError:  # not a readable mission of any kind: the scenario error says why
        return None
    if kind != "track":
        return None
    return (f"{path}: a track file, not a scenario: roboboat-offline flies thesis "
            "scenarios (a scenario names its track); fly a track file with "
            "roboboat-rehearse")


def _positive_seconds(text: str) -> float:
    """argparse type: a finite number of seconds > 0."""
    value = _seconds(text)
    if value == 0.0:
        raise argparse.ArgumentTypeError(f"{text!r}: must be > 0")
    return value


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="roboboat-offline", description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", help="scenario TOML (e.g. missions/thesis/sim1.toml)")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--ideal-actuators", action="store_true",
                    help="the thesis's ideal thrusters (thrust = command) and gains")
    ap.add_argument("--seed", type=int, default=None, help="disturbance seed (default: file)")
    ap.add_argument("--profile", default=None, choices=VESSEL_PROFILES,
                    help="vessel profile (default: the scenario's [vessel] profile, thesis)")
    ap.add_argument("--duration", type=_positive_seconds, default=None,
                    help="stop early, after S > 0 seconds", metavar="S")
    ap.add_argument("--hold", type=_seconds, default=0.0, metavar="S",
                    help="run S seconds past the reference's end, holding its end point")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--sensors", default=None, metavar="PROFILE",
                    help="fly on the EKF with this sensor profile (sitl/data/sensors.toml: "
                         "ideal, gnss, rtk); default: truth feedback")
    ap.add_argument("--retime", action="store_true",
                    help="slow an infeasible reference down along its path to fit the "
                         "thrust envelope (90 %%) before running it")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        scn = load_scenario(args.scenario)
    except ScenarioError as exc:
        print(f"roboboat-offline: {_not_a_scenario(args.scenario) or exc}", file=sys.stderr)
        return 2
    try:
        sensors = (load_sensor_profile(args.sensors, CONTROL_HZ) if args.sensors is not None
                   else None)
    except ValueError as exc:
        print(f"roboboat-offline: --sensors: {exc}", file=sys.stderr)
        return 2
    res = run_offline(scn, ideal=args.ideal_actuators, seed=args.seed, profile=args.profile,
                      duration_s=args.duration, progress=sys.stderr.isatty(),
                      retime_reference=args.retime, hold_s=args.hold, sensors=sensors)
    if args.retime and "retimed" in res.metrics:
        from rehearsal.retime import as_given  # it runs this module's loop

        res.metrics["retimed"]["as_given"] = as_given(scn, res.seed, sensors)
    out = Path(args.out)
    write_outputs(res, out, figures=not args.no_figures)
    print(summary_line(scn.name, res.metrics, out))
    return 0 if not math.isnan(res.metrics["e_xy_m"]["mean"]) else 1


if __name__ == "__main__":
    sys.exit(main())
