"""What a `roboboat-sitl` run is asked to do, validated once, before anything starts.

The runner trusts a `SitlOptions` completely; every check lives here so an error names
the command-line option at fault (`OptionError`) rather than surfacing mid-run.
"""

from __future__ import annotations

import argparse
import math
import re
from dataclasses import dataclass, field

from datafile import DataFileError
from links.gcs import MAX_INSTANCE, MAX_PORT
from links.sim import DEFAULT_PORT, N_THRUSTERS, PWM_MAX_US, PWM_MIN_US, port_for
from sitl.environment import Environment, Flow
from sitl.sensor_faults import GpsFault, SensorFaultError, parse_gps_glitch, parse_gps_outage
from sitl.sensor_profiles import load_sensor_profile
from sitl.sensors import GPS_RATE_HZ, Home, SensorConfigError, SensorNoise
from telemetry.options import TelemetryOptionError, TelemetryOptions
from telemetry.options import options_from_args as telemetry_from_args


class OptionError(ValueError):
    """A command-line value is malformed; the message names the option."""


@dataclass(frozen=True)
class FaultSpec:
    """--fault K:MODE[:VALUE]@T: thesis thruster K (1..4) enters MODE at sim time T [s]."""

    thruster: int  # 1..4
    mode: str
    value: float | None  # stuck PWM [us] or derate factor; None for dead / ok
    at_s: float


@dataclass
class SitlOptions:
    """One run's settings; the defaults are the command line's."""

    lockstep: bool = False
    speed: float = 1.0  # real-time factor
    instance: int = 0  # boat N on this machine: the sim port is 4560 + 10 N
    sim_host: str = "127.0.0.1"
    sim_port: int = DEFAULT_PORT
    physics_hz: int = 200
    frame_hz: int = 100
    peer_timeout_s: float = 1.0  # [s wall], lockstep
    esc_timeout_s: float = 0.5  # [s sim], real time
    profile: str = "realistic"
    vessel: str | None = None
    home: Home = field(default_factory=Home)
    environment: Environment = field(default_factory=Environment)
    seed: int = 0
    supply_v: float | None = None  # fixed supply [V]; None: the vessel's battery
    faults: tuple[FaultSpec, ...] = ()
    start: tuple[float, float, float, float, float, float] | None = None  # x, y, psi, u, v, r
    prespin: bool = False
    moored: bool = False  # hull held at the start pose until the first armed command
    noise: SensorNoise = field(default_factory=SensorNoise)
    sensors: str | None = None  # the sensor profile the noise came from (None: defaults)
    gps_faults: tuple[GpsFault, ...] = ()  # outages and glitches (sitl.sensor_faults)
    gps_hz: float = GPS_RATE_HZ
    state_hz: float = 25.0
    esc_hz: float = 20.0
    log_dir: str | None = None
    duration_s: float | None = None  # [s sim]
    status_interval_s: float = 5.0  # [s wall]
    telemetry: TelemetryOptions = field(default_factory=TelemetryOptions)


def _floats(opt: str, text: str, n_min: int, n_max: int) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise OptionError(f"{opt} {text!r}: expected comma-separated numbers") from None
    if not (n_min <= len(vals) <= n_max) or not all(math.isfinite(v) for v in vals):
        want = n_min if n_min == n_max else f"{n_min}..{n_max}"
        raise OptionError(f"{opt} {text!r}: expected {want} finite numbers")
    return vals


_FAULT_RE = re.compile(rf"^([1-{N_THRUSTERS}]):(ok|dead|stuck|derated)(?::([^@]+))?@(.+)$")


def parse_fault(text: str) -> FaultSpec:
    """'1:dead@0', '2:stuck:1650@5', '3:derated:0.5@10', '1:ok@20' -> FaultSpec."""
    m = _FAULT_RE.match(text.strip().lower())
    if not m:
        raise OptionError(f"--fault {text!r}: expected K:MODE[:VALUE]@T with K in "
                          f"1..{N_THRUSTERS} and MODE dead|stuck:PWM|derated:F|ok")
    k, mode, value_s, at_s = int(m[1]), m[2], m[3], m[4]
    try:
        at = float(at_s)
        value = float(value_s) if value_s is not None else None
    except ValueError:
        raise OptionError(f"--fault {text!r}: value and time must be numbers") from None
    if not (math.isfinite(at) and at >= 0.0):
        raise OptionError(f"--fault {text!r}: time must be >= 0 s")
    if mode in ("dead", "ok") and value is not None:
        raise OptionError(f"--fault {text!r}: mode {mode} takes no value")
    if mode == "stuck" and (value is None or not PWM_MIN_US <= value <= PWM_MAX_US):
        raise OptionError(f"--fault {text!r}: stuck needs a PWM in "
                          f"[{PWM_MIN_US:.0f}, {PWM_MAX_US:.0f}] us")
    if mode == "derated" and (value is None or not 0.0 <= value <= 1.0):
        raise OptionError(f"--fault {text!r}: derated needs a factor in [0, 1]")
    return FaultSpec(k, mode, value, at)


def options_from_args(ns: argparse.Namespace) -> SitlOptions:
    """Validate the parsed arguments; OptionError names the option at fault."""
    if not (math.isfinite(ns.speed) and 0.01 <= ns.speed <= 1000.0):
        raise OptionError(f"--speed {ns.speed}: must be in [0.01, 1000]")
    if not 0 <= ns.instance <= MAX_INSTANCE:
        raise OptionError(f"--instance {ns.instance}: must be in 0..{MAX_INSTANCE}")
    sim_port = port_for(ns.instance) if ns.sim_port is None else ns.sim_port
    if not 0 <= sim_port <= MAX_PORT:
        raise OptionError(f"--sim-port {sim_port}: not a UDP port")
    if ns.frame_hz <= 0 or ns.physics_hz <= 0 or ns.physics_hz % ns.frame_hz:
        raise OptionError(f"--physics-hz {ns.physics_hz} must be a positive multiple of "
                          f"--frame-hz {ns.frame_hz}")
    if 1_000_000 % ns.frame_hz:
        raise OptionError(f"--frame-hz {ns.frame_hz}: the frame period must be a whole "
                          "number of microseconds")
    if not 20 <= ns.physics_hz <= 10000:
        raise OptionError(f"--physics-hz {ns.physics_hz}: must be in [20, 10000]")
    for opt, v in (("--peer-timeout", ns.peer_timeout), ("--esc-timeout", ns.esc_timeout),
                   ("--gps-hz", GPS_RATE_HZ if ns.gps_hz is None else ns.gps_hz),
                   ("--state-hz", ns.state_hz), ("--esc-hz", ns.esc_hz)):
        if not (math.isfinite(v) and v > 0.0):
            raise OptionError(f"{opt} {v}: must be > 0")
    if ns.duration is not None and not (math.isfinite(ns.duration) and ns.duration > 0):
        raise OptionError(f"--duration {ns.duration}: must be > 0 s")
    try:
        home = Home() if ns.home is None else Home(*_floats("--home", ns.home, 3, 3))
    except SensorConfigError as exc:
        raise OptionError(f"--home {ns.home!r}: {exc}") from None
    flows = {}
    for opt, text in (("--current", ns.current), ("--wind", ns.wind)):
        if text is None:
            flows[opt] = Flow()
            continue
        s, d = _floats(opt, text, 2, 2)
        try:
            flows[opt] = Flow(s, d)
        except ValueError as exc:
            raise OptionError(f"{opt} {text!r}: {exc}") from None
    dist_n, hold_s = 0.0, 2.0
    if ns.disturbance is not None:
        vals = _floats("--disturbance", ns.disturbance, 1, 2)
        dist_n = vals[0]
        hold_s = vals[1] if len(vals) > 1 else hold_s
        if dist_n < 0 or hold_s <= 0:
            raise OptionError(f"--disturbance {ns.disturbance!r}: N must be >= 0, HOLD_S > 0")
    env = Environment(flows["--current"], flows["--wind"], dist_n, hold_s)
    start = None
    if ns.start is not None:
        x, y, psi_deg, u, v, r = _floats("--start", ns.start, 6, 6)
        start = (x, y, math.radians(psi_deg), u, v, r)
    if ns.supply is not None and not 10.0 <= ns.supply <= 20.0:
        raise OptionError(f"--supply {ns.supply}: must be within the T200 data, [10, 20] V")
    base, gps_hz = (SensorNoise.none() if ns.no_noise else SensorNoise()), GPS_RATE_HZ
    if ns.sensors is not None:
        if ns.no_noise:
            raise OptionError("--sensors and --no-noise: choose one (profile 'ideal' has no "
                              "noise)")
        try:
            profile = load_sensor_profile(ns.sensors, ns.frame_hz)
        except DataFileError as exc:
            raise OptionError(f"--sensors {ns.sensors}: {exc}") from None
        base, gps_hz = profile.noise, profile.gps_rate_hz
    over = {k[6:]: v for k, v in vars(ns).items() if k.startswith("noise_") and v is not None}
    if ns.mag_hard_iron is not None:
        over["mag_hard_iron_gauss"] = tuple(
            v * 1e-3 for v in _floats("--mag-hard-iron", ns.mag_hard_iron, 3, 3))
    try:
        noise = SensorNoise(**(vars(base) | over))
    except SensorConfigError as exc:
        raise OptionError(f"--noise-*: {exc}") from None
    try:
        gps_faults = tuple([parse_gps_outage(t) for t in ns.gps_outage]
                           + [parse_gps_glitch(t) for t in ns.gps_glitch])
    except SensorFaultError as exc:
        raise OptionError(str(exc)) from None
    if ns.seed < 0:
        raise OptionError(f"--seed {ns.seed}: must be >= 0")
    try:
        telemetry = telemetry_from_args(ns, "sitl")
    except TelemetryOptionError as exc:
        raise OptionError(str(exc)) from None
    return SitlOptions(
        lockstep=ns.lockstep, speed=ns.speed, instance=ns.instance, sim_host=ns.sim_host,
        sim_port=sim_port,
        physics_hz=ns.physics_hz, frame_hz=ns.frame_hz, peer_timeout_s=ns.peer_timeout,
        esc_timeout_s=ns.esc_timeout, profile=ns.profile, vessel=ns.vessel, home=home,
        environment=env, seed=ns.seed, supply_v=ns.supply,
        faults=tuple(parse_fault(f) for f in ns.fault), start=start, prespin=ns.prespin,
        moored=ns.moored,
        noise=noise, sensors=ns.sensors, gps_faults=gps_faults,
        gps_hz=gps_hz if ns.gps_hz is None else ns.gps_hz, state_hz=ns.state_hz,
        esc_hz=ns.esc_hz,
        log_dir=ns.log_dir, duration_s=ns.duration, status_interval_s=ns.status_interval,
        telemetry=telemetry)
