"""`roboboat-sitl`: the simulator process (docs/simulator.md; its link: docs/links.md).

    roboboat-sitl [--lockstep] [--speed F] [--instance N] [--sim-port 4560] [--log-dir DIR] ...

Only the command line lives here: options are checked in `sitl.options` and the run is
`sitl.runner` (lockstep and real-time scheduling, truth log, summary).
"""

from __future__ import annotations

import os

# One boat: numba's thread pool only adds latency here (the plant is parallel over boats).
# Set before anything imports numba.
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import argparse
import sys

from links.sim import DEFAULT_PORT
from sitl.options import OptionError, SitlOptions, options_from_args
from sitl.runner import run
from sitl.sensors import SensorNoise
from telemetry.options import add_options as add_telemetry_options


def build_parser() -> argparse.ArgumentParser:
    """The command line; its defaults are `SitlOptions`'s."""
    d = SitlOptions()
    ap = argparse.ArgumentParser(prog="roboboat-sitl", description=__doc__.split("\n\n")[0])
    a = ap.add_argument
    a("--lockstep", action="store_true",
      help="advance one frame per HIL_ACTUATOR_CONTROLS (deterministic, as fast as possible)")
    a("--speed", type=float, default=d.speed, help=f"real-time speed factor (default {d.speed:g})")
    a("--sim-host", default=d.sim_host, help=f"sim link bind address (default {d.sim_host})")
    a("--instance", type=int, default=d.instance, metavar="N",
      help=f"boat N on this machine: sim link port {DEFAULT_PORT} + 10 N (ArduPilot's -I)")
    a("--sim-port", type=int, default=None,
      help=f"sim link UDP port (default {DEFAULT_PORT} + 10 N)")
    a("--physics-hz", type=int, default=d.physics_hz,
      help=f"physics rate (default {d.physics_hz})")
    a("--frame-hz", type=int, default=d.frame_hz,
      help=f"sensor frame / control rate (default {d.frame_hz})")
    a("--peer-timeout", type=float, default=d.peer_timeout_s,
      help="lockstep: wall seconds without actuator messages before the peer is gone")
    a("--esc-timeout", type=float, default=d.esc_timeout_s,
      help="real time: sim seconds without a PWM refresh before an ESC goes neutral")
    a("--profile", default=d.profile, choices=("thesis", "realistic"),
      help=f"vessel profile (default {d.profile}; roboboat-rehearse passes thesis)")
    a("--vessel", default=None, help="vessel TOML (default: the packaged RoboBoat)")
    a("--home", default=None, metavar="LAT,LON,ALT",
      help=f"the local ENU origin [deg, deg, m] (default {d.home.lat_deg:g},"
           f"{d.home.lon_deg:g},{d.home.alt_m:g})")
    a("--current", default=None, help="SPEED,DIR water current [m/s, deg CCW from east]")
    a("--wind", default=None, help="SPEED,DIR wind [m/s, deg CCW from east]")
    a("--disturbance", default=None, help="N[,HOLD_S] random force bound and knot spacing")
    a("--seed", type=int, default=d.seed, help="disturbance and sensor-noise seed")
    a("--supply", type=float, default=None, help="fixed supply voltage [V] (default battery)")
    a("--fault", action="append", default=[], metavar="K:MODE@T",
      help="thruster fault, thesis numbering: K:dead@T, K:stuck:PWM@T, K:derated:F@T, K:ok@T")
    a("--start", default=None, metavar="X,Y,PSI_DEG,U,V,R",
      help="initial pose and body velocity (ENU m, deg, m/s, rad/s)")
    a("--prespin", action="store_true",
      help="ESCs start at the steady thrust of the first actuator command")
    a("--moored", action="store_true",
      help="hold the hull at its start pose, at rest, until the autopilot arms")
    noise = SensorNoise()
    for name, unit in (("accel", "m/s^2"), ("gyro", "rad/s"), ("mag", "gauss"),
                       ("baro", "hPa"), ("gps-pos", "m"), ("gps-alt", "m"),
                       ("gps-vel", "m/s")):
        attr = name.replace("-", "_") + "_" + {"m/s^2": "mps2", "rad/s": "radps",
                                               "gauss": "gauss", "hPa": "hpa", "m": "m",
                                               "m/s": "mps"}[unit]
        a(f"--noise-{name}", type=float, default=None, dest=f"noise_{attr}",
          help=f"1-sigma {name} noise [{unit}] (default {getattr(noise, attr)})")
    a("--noise-gps-tau", type=float, default=None, dest="noise_gps_tau_s",
      help=f"GPS position error correlation time [s] (default {noise.gps_tau_s}; 0 white)")
    a("--no-noise", action="store_true", help="all sensor noise 0")
    a("--sensors", default=None, metavar="PROFILE",
      help="sensor profile of sitl/data/sensors.toml (ideal, gnss, rtk); --noise-* "
           "options override its figures")
    a("--mag-hard-iron", default=None, metavar="X,Y,Z",
      help="compass hard-iron offset, body FRD [mGauss] (replaces the profile's)")
    a("--gps-outage", action="append", default=[], metavar="T,DURATION",
      help="no GPS fix from T for DURATION seconds of sim time (repeatable)")
    a("--gps-glitch", action="append", default=[], metavar="T,DURATION,DN,DE",
      help="GPS position offset by DN north, DE east metres from T for DURATION s")
    a("--gps-hz", type=float, default=None,
      help=f"HIL_GPS rate, sim time (default: the profile's, else {d.gps_hz:g})")
    a("--state-hz", type=float, default=d.state_hz,
      help=f"HIL_STATE_QUATERNION rate (default {d.state_hz:g})")
    a("--esc-hz", type=float, default=d.esc_hz,
      help=f"ESC_TELEMETRY_1_TO_4 rate (default {d.esc_hz:g})")
    a("--log-dir", default=None, help="write DIR/truth.csv, events.json, sitl_summary.json")
    a("--duration", type=float, default=None, help="stop after this much sim time [s]")
    a("--status-interval", type=float, default=d.status_interval_s,
      help="wall seconds between STATUS lines (0: only events)")
    add_telemetry_options(ap, "sitl")
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    ns = ap.parse_args(argv)
    try:
        opt = options_from_args(ns)
    except OptionError as exc:
        ap.error(str(exc))
    return run(opt)


if __name__ == "__main__":
    sys.exit(main())
