"""`roboboat-rehearse`: fly a mission end to end through MAVLink, as in the field.

    roboboat-rehearse MISSION --out DIR [--realtime] [--speed N] [--seed S] [--duration S]
                      [--instance N] [--retime]
    roboboat-rehearse FLEET.toml --out DIR [--realtime] [--speed N] ...

Starts roboboat-sitl (lockstep by default) and roboboat-autopilot, uploads MISSION as a
ground station would, arms, follows it to the end, stops both, and writes what
roboboat-offline writes plus the processes' logs (DIR/logs). A program that dies is
reported at once with its own output; a failed run writes nothing into DIR. A fleet
file (rehearsal.fleet) rehearses several boats at once, one report folder each.
One module per step: rehearsal.mission, .stack, .fly, .merge, .outputs, .staging
(docs/rehearsal.md).
"""

from __future__ import annotations

import argparse
import logging
import math
import shlex
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs_scripts.connection import GcsError
from gcs_scripts.monitor import MonitorResult
from links.gcs import MAX_INSTANCE
from rehearsal.errors import RehearsalError
from rehearsal.fleet import is_fleet_file, load_fleet, rehearse_fleet, summary_lines
from rehearsal.fly import fly
from rehearsal.incident_report import with_applied_times, with_outcomes
from rehearsal.merge import CONTROL_HZ, merge_logs, read_json, read_statustext
from rehearsal.mission import Mission, load_mission, sensors_for, sitl_args
from rehearsal.processes import ProcessGroup
from rehearsal.recording import endpoint_for_run, program_options, start_recorder
from rehearsal.runlog import RunLog
from rehearsal.scenario import ScenarioError
from rehearsal.stack import Stack, connect_gcs, start_stack
from rehearsal.staging import staged_output
from sitl.sensor_profiles import load_sensor_profile

__all__ = ["RehearsalError", "RehearsalResult", "main", "rehearse"]


@dataclass
class RehearsalResult:
    mission: Mission
    metrics: dict
    log: RunLog
    monitor: MonitorResult
    exit_codes: dict[str, int] = field(default_factory=dict)
    statustext: list[tuple[float, str]] = field(default_factory=list)
    #: {"endpoint": the Zenoh endpoint or None, "recording": "rehearsal.rrd" or None}
    telemetry: dict = field(default_factory=dict)


def rehearse(mission_path: Path | str, out: Path | str, *, realtime: bool = False,
             speed: float = 1.0, seed: int | None = None, duration_s: float | None = None,
             progress: bool = False, timeout_s: float | None = None,
             figures: bool = True, extra_sitl_args: list[str] | None = None,
             instance: int | None = None, sensors: str | None = None,
             retime: bool = False,
             on_stack: Callable[[Stack], None] | None = None,
             telemetry: bool = True, telemetry_endpoint: str | None = None,
             record: bool = False, on_message: Callable[[Any], None] | None = None
             ) -> RehearsalResult:
    """Run MISSION through both processes and write the report folder `out`.

    extra_sitl_args are appended to the simulator's command line (they win over what the
    mission sets), e.g. ["--current", "0.2,45", "--wind", "3,30", "--profile", "realistic"].
    `instance` N runs the boat as instance N (system id 1 + N) on free ports.
    sensors: the sensor profile (sitl/data/sensors.toml) the boat flies on, through its
    EKF; by default thesis scenarios fly on truth (the reproduction), everything else on
    rehearsal.mission.DEFAULT_SENSORS.
    retime: fly the reference slowed along its path to fit the thrust envelope, uploaded
    as a track file (rehearsal.retime); the report says what it cost and gained.
    on_stack(stack) runs once both programs are up and connected, before the flight (a
    second ground station joins there, e.g. MAVProxy setting SIM_* mid-mission).
    telemetry: both programs publish on Zenoh at telemetry_endpoint (default: 7447 + 10 N
    when free, rehearsal.recording); record: DIR/rehearsal.rrd through roboboat-view (the
    command line records by default; a caller asks for it, since on two cores the
    recorder takes CPU from the lockstep pair, docs/telemetry.md#cost).
    """
    mission = load_mission(mission_path)
    given, retimed = mission, None
    if retime:
        from rehearsal.retime import retimed_mission  # the retimer: scipy, ≈ 1 s

        mission, retimed = retimed_mission(mission)
    sensor_name = sensors_for(mission, sensors)
    profile = load_sensor_profile(sensor_name, CONTROL_HZ) if sensor_name else None
    seed = mission.seed if seed is None else seed
    plan_s = mission.duration_s
    if duration_s is not None:
        plan_s = duration_s if plan_s is None else min(duration_s, plan_s)
    # lockstep: the sitl runs exactly the frames the offline runner runs, then stops
    sitl_stop_s = None if plan_s is None else plan_s + 0.5 / CONTROL_HZ
    if timeout_s is None:
        timeout_s = 3600.0 if plan_s is None else max(60.0, 3.0 * plan_s / (
            speed if realtime else 1.0))
    argv = sitl_args(mission, seed, sitl_stop_s, realtime, sensor_name) + list(
        extra_sitl_args or [])
    endpoint = (telemetry_endpoint or endpoint_for_run(instance)) if telemetry else None
    sitl_tel, ap_tel = program_options(endpoint)
    recorder = None
    with staged_output(Path(out)) as folder:
        log_dir = folder / "logs"
        # a failed run's logs go with the staging folder: no clean stop to wait for
        with ProcessGroup(kill_on_error=True) as group:
            stack = start_stack(group, log_dir, [*sitl_tel, *argv], realtime=realtime,
                                speed=speed, instance=instance, autopilot_extra=ap_tel)
            link = connect_gcs(stack)
            sysid = link.target_system
            if on_stack is not None:
                on_stack(stack)
            if on_message is not None:
                link.conn.message_hooks.append(lambda _conn, msg: on_message(msg))
            try:
                if endpoint is not None and record:
                    recorder = start_recorder(folder, endpoint, sysid)
                    if not recorder.wait_ready():
                        recorder = None
                flight = fly(link, stack, mission, duration_s=sitl_stop_s, timeout_s=timeout_s,
                             progress=progress, realtime=realtime, sensors=profile)
            except BaseException:
                if recorder is not None:
                    recorder.proc.kill()
                raise
            finally:
                link.close()
            wall = time.perf_counter() - flight.armed_wall_s  # plan wall time: from arming
            mon = flight.monitor
            if plan_s is None and not mon.completed:
                stack.check_alive()
                raise RehearsalError(f"mission not complete after {timeout_s:g} s wall "
                                     f"(items reached: {mon.reached})")
            if plan_s is not None and not realtime and stack.sitl.running():
                raise RehearsalError(f"the sitl did not reach t = {plan_s:g} s within "
                                     f"{timeout_s:g} s wall")
            exit_codes = group.stop_all()
        recording = None
        if recorder is not None and recorder.stop() == 0 and recorder.path.is_file():
            recording = recorder.path.name
        # imported now, not at the top: ≈ 1 s (matplotlib, the offline runner) that a run
        # failing at start-up should not wait for
        from rehearsal.outputs import feasibility_for, rehearsal_metrics, write_report

        runlog = merge_logs(log_dir / "sitl" / "truth.csv",
                            log_dir / "autopilot" / "control.csv", plan_s,
                            log_dir / "autopilot" / "nav.csv")
        statustext = read_statustext(log_dir / "autopilot" / "statustext.csv")
        feasibility = feasibility_for(mission)
        metrics = rehearsal_metrics(mission, runlog, seed=seed, wall_s=wall, log_dir=log_dir,
                                    feasibility=feasibility, realtime=realtime, speed=speed,
                                    exit_codes=exit_codes, flight=mon,
                                    params_unknown=flight.params_unknown, sensors=profile)
        metrics["rehearsal"] |= {"instance": instance, "sysid": sysid}
        if duration_s is not None:  # shortened on purpose: the report says so
            metrics["stop_after_s"] = duration_s
        if retimed is not None:
            from rehearsal.retime import RETIMED_TRACK_FILE, as_given

            metrics["retimed"] = retimed.as_dict()
            if given.scenario is not None:
                metrics["retimed"]["as_given"] = as_given(given.scenario, seed, profile)
            (folder / RETIMED_TRACK_FILE).write_text(mission.track_text or "")
        if mission.incidents:
            metrics["incidents"] = with_outcomes(
                with_applied_times(flight.incidents,
                                   read_json(log_dir / "sitl" / "events.json", [])),
                runlog, statustext, float(metrics["sim_time_s"]))
        telemetry_info = {"endpoint": endpoint, "recording": recording}
        write_report(folder, mission, metrics, runlog, statustext, feasibility, figures)
    return RehearsalResult(mission, metrics, runlog, mon, exit_codes, statustext,
                           telemetry_info)


def _raise_interrupt(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="roboboat-rehearse", description=__doc__.split("\n\n")[0])
    ap.add_argument("mission", help=".plan, .waypoints, track .toml or thesis scenario .toml")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--realtime", action="store_true", help="real time instead of lockstep")
    ap.add_argument("--speed", type=float, default=1.0, help="real-time speed factor")
    ap.add_argument("--seed", type=int, default=None, help="disturbance seed (default: file)")
    ap.add_argument("--duration", type=float, default=None,
                    help="stop after this much plan time [s] (shortened runs)")
    ap.add_argument("--timeout", type=float, default=None, help="wall-clock limit [s]")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--sensors", default=None, metavar="PROFILE",
                    help="fly on the EKF with this sensor profile (sitl/data/sensors.toml: "
                         "gnss, rtk, ideal); default: truth for thesis scenarios (the "
                         "reproduction), gnss otherwise")
    ap.add_argument("--sim", default="", metavar="ARGS",
                    help="extra roboboat-sitl options, quoted, e.g. "
                         "--sim '--current 0.2,45 --wind 3,30 --disturbance 15'")
    ap.add_argument("--retime", action="store_true",
                    help="fly the reference slowed along its path to fit the thrust envelope "
                         "(90 %%), uploaded as a track file; the report says what it cost "
                         "and gained")
    ap.add_argument("--instance", type=int, default=None, metavar="N",
                    help="run the boat as instance N (system id 1 + N), on free ports")
    ap.add_argument("--no-telemetry", action="store_true",
                    help="no Zenoh telemetry (and so no rehearsal.rrd)")
    ap.add_argument("--no-recording", action="store_true", help="do not write rehearsal.rrd")
    args = ap.parse_args(argv)
    if args.duration is not None and not args.duration > 0:
        ap.error(f"--duration {args.duration}: must be > 0")
    if args.timeout is not None and not (math.isfinite(args.timeout) and args.timeout > 0):
        ap.error(f"--timeout {args.timeout}: must be > 0 s of wall clock")
    if not (math.isfinite(args.speed) and args.speed > 0):
        ap.error(f"--speed {args.speed}: must be > 0")
    if args.instance is not None and not 0 <= args.instance <= MAX_INSTANCE:
        ap.error(f"--instance {args.instance}: must be in 0..{MAX_INSTANCE}")
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    # SIGTERM like Ctrl-C: unwind through the ProcessGroup, which stops the children
    signal.signal(signal.SIGTERM, _raise_interrupt)
    if is_fleet_file(args.mission):
        return fleet_main(ap, args)
    try:
        res = rehearse(args.mission, args.out, realtime=args.realtime, speed=args.speed,
                       seed=args.seed, duration_s=args.duration, timeout_s=args.timeout,
                       progress=sys.stderr.isatty(), figures=not args.no_figures,
                       extra_sitl_args=shlex.split(args.sim), instance=args.instance,
                       sensors=args.sensors, retime=args.retime,
                       telemetry=not args.no_telemetry, record=not args.no_recording)
    except (ScenarioError, ValueError, GcsError, RehearsalError) as exc:
        print(f"roboboat-rehearse: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("roboboat-rehearse: interrupted; processes stopped", file=sys.stderr)
        return 130
    from rehearsal.report import summary_line  # loaded by rehearse() already

    print(summary_line(res.mission.name, res.metrics, args.out))
    if res.telemetry.get("recording"):
        print(f"recording: rerun {Path(args.out) / res.telemetry['recording']}")
    return 0 if not math.isnan(res.metrics["e_xy_m"]["mean"]) else 1


def fleet_main(ap: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """A fleet file: every boat's rehearsal at once (rehearsal.fleet)."""
    if args.instance is not None or args.seed is not None or args.duration is not None \
            or args.sim or args.sensors is not None or args.retime:
        ap.error("with a fleet file, --instance, --seed, --duration, --sim, --sensors and "
                 "--retime are set per boat in the file")
    options = ["--speed", repr(args.speed)] + (["--realtime"] if args.realtime else [])
    options += [] if args.timeout is None else ["--timeout", repr(args.timeout)]
    options += ["--no-figures"] if args.no_figures else []
    try:
        boats = load_fleet(args.mission)
        rows = rehearse_fleet(boats, Path(args.out), options)
    except ValueError as exc:
        print(f"roboboat-rehearse: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("roboboat-rehearse: interrupted; processes stopped", file=sys.stderr)
        return 130
    print("\n".join(summary_lines(rows)))
    return 0 if all("e_xy_mean_m" in r for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
