"""The thesis's analytic tracks (chapter 8) and the TOML track files that define them.

The thesis gives each track's shape, duration and speed statistics but no formulas, so
each shape here is a closed-form path whose parameters (in missions/tracks/*.toml) were
chosen to reproduce those statistics; missions/README.md lists the file fields and how
each parameter set was found. Every shape is analytic: position, velocity and
acceleration are exact for any t, which is what the PID's derivative term and any
feed-forward need, and what a mission of quantised waypoints cannot give (docs/links.md,
"Time-parameterised tracks").

Shapes (ENU metres relative to the track's start point `start_m`, t from track start):
- corner: two straight legs meeting in a sharp geometric corner; the speed along the
  path is a smooth quadratic ramp, so the speed is continuous and only the direction
  jumps at the corner (the acceleration impulse docs/scenarios.md says no vessel follows).
- line: one straight leg with the same quadratic speed ramp (thesis track 5).
- lemniscate: Gerono figure eight x = A sin(theta), y = (B/2) sin(2 theta).
- ellipse: x = a cos(theta), y = b sin(theta) about a centre placed so the start is at
  theta = 0, going counter-clockwise.
For the two closed curves, theta(t) = omega t + eps sin(2 omega t), omega = 2 pi laps / T:
eps = 0 is the uniform law of the thesis's hints; a small eps redistributes speed around
the loop without changing the path (so the mean speed stays path length / T) and lets
max and min match the thesis as well.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any

from autopilot.core.trajectory import (
    FixedHeading,
    HeadingLaw,
    PathSample,
    PolynomialHeading,
    TangentHeading,
    Trajectory,
    rotate,
)
from autopilot.planning.retiming import RetimingError, TimeMap, with_time_map
from datafile import DataFileError, Table, read_toml

# The repository's track files (valid for a source checkout / editable install).
DEFAULT_TRACKS_DIR = FilePath(__file__).resolve().parents[2] / "missions" / "tracks"


class ParameterError(ValueError):
    """A shape or heading parameter is out of range; `field` names the parameter."""

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem


class TrackFileError(DataFileError):
    """A track file (or a heading table) is invalid; names the file and the field once.

    `source` is the file (or the name it came under, e.g. the FTP path); `field` the
    dotted path of the field at fault (None: the whole file); `problem` what is wrong.
    """

    @property
    def source(self) -> str:
        return self.file or ""


# ----------------------------------------------------------------------------- time laws


@dataclass(frozen=True, slots=True)
class QuadraticSpeedRamp:
    """Speed v(t) = v0 + (v1 - v0) g(t/T), g(tau) = tau + c tau (1 - tau), along a path.

    Defined by the speeds at start and end and the mean speed (= path length / T), the
    three numbers the thesis gives for tracks 1 and 5. The bend c = 6 (f - 1/2), with f
    the mean's fraction of the way from v0 to v1, is what makes the mean come out; |c|
    <= 1 keeps g monotonic, so v0 and v1 are the extreme speeds. Speed is smooth (a
    polynomial), distance s(t) is its exact integral, a cubic.
    """

    duration_s: float
    speed_start_mps: float
    speed_end_mps: float
    speed_mean_mps: float

    def __post_init__(self) -> None:
        for name in ("speed_start_mps", "speed_end_mps", "speed_mean_mps"):
            if getattr(self, name) < 0.0:
                raise ParameterError(name, "must be >= 0")
        v0, v1, vm = self.speed_start_mps, self.speed_end_mps, self.speed_mean_mps
        if v0 == v1:
            if not math.isclose(vm, v0, rel_tol=1e-12, abs_tol=1e-12):
                raise ParameterError(
                    "speed_mean_mps", f"must equal the constant speed {v0} when start == end"
                )
            return
        fraction = (vm - v0) / (v1 - v0)
        if not 1.0 / 3.0 <= fraction <= 2.0 / 3.0:
            lo, hi = v0 + (v1 - v0) / 3.0, v0 + 2.0 * (v1 - v0) / 3.0
            raise ParameterError(
                "speed_mean_mps",
                f"{vm} is outside [{min(lo, hi):.6g}, {max(lo, hi):.6g}], the range a "
                "monotonic quadratic ramp between the start and end speeds can have",
            )

    @property
    def bend(self) -> float:
        v0, v1 = self.speed_start_mps, self.speed_end_mps
        if v0 == v1:
            return 0.0
        return 6.0 * ((self.speed_mean_mps - v0) / (v1 - v0) - 0.5)

    @property
    def length_m(self) -> float:
        return self.speed_mean_mps * self.duration_s

    def evaluate(self, t_s: float) -> tuple[float, float, float]:
        """Distance s [m], speed s_dot [m/s] and s_ddot [m/s^2] at t."""
        T, c = self.duration_s, self.bend
        dv = self.speed_end_mps - self.speed_start_mps
        tau = t_s / T
        g = (1.0 + c) * tau - c * tau * tau
        g_int = (1.0 + c) * tau * tau / 2.0 - c * tau**3 / 3.0
        s = self.speed_start_mps * t_s + dv * T * g_int
        v = self.speed_start_mps + dv * g
        a = dv / T * (1.0 + c - 2.0 * c * tau)
        return s, v, a


@dataclass(frozen=True, slots=True)
class PhaseLaw:
    """theta(t) = omega t + eps sin(2 omega t), omega = 2 pi laps / T, for closed curves.

    Any eps keeps theta(T) = 2 pi laps (the loop closes on time); |eps| < 1/2 keeps
    theta_dot > 0 so the curve is never stopped or reversed.
    """

    duration_s: float
    laps: int = 1
    modulation: float = 0.0

    def __post_init__(self) -> None:
        if self.laps < 1:
            raise ParameterError("laps", "must be an integer >= 1")
        if not abs(self.modulation) < 0.5:
            raise ParameterError("phase_modulation", "must satisfy |eps| < 0.5")

    def evaluate(self, t_s: float) -> tuple[float, float, float]:
        """theta [rad], theta_dot [rad/s], theta_ddot [rad/s^2]."""
        w = 2.0 * math.pi * self.laps / self.duration_s
        eps = self.modulation
        theta = w * t_s + eps * math.sin(2.0 * w * t_s)
        theta_dot = w * (1.0 + 2.0 * eps * math.cos(2.0 * w * t_s))
        theta_ddot = -4.0 * w * w * eps * math.sin(2.0 * w * t_s)
        return theta, theta_dot, theta_ddot


# ---------------------------------------------------------------------------------- paths


def _curve_sample(
    start_m: tuple[float, float],
    rotation_rad: float,
    p: tuple[float, float],
    dp: tuple[float, float],
    ddp: tuple[float, float],
    phase: tuple[float, float, float],
) -> PathSample:
    """Chain rule for a curve P(theta(t)): v = P' theta_dot, a = P'' theta_dot^2 + P' theta_ddot."""
    _, th_d, th_dd = phase
    vx, vy = dp[0] * th_d, dp[1] * th_d
    ax, ay = ddp[0] * th_d**2 + dp[0] * th_dd, ddp[1] * th_d**2 + dp[1] * th_dd
    px, py = rotate(p[0], p[1], rotation_rad)
    vx, vy = rotate(vx, vy, rotation_rad)
    ax, ay = rotate(ax, ay, rotation_rad)
    return PathSample(start_m[0] + px, start_m[1] + py, vx, vy, ax, ay, math.atan2(vy, vx))


@dataclass(frozen=True, slots=True)
class LemniscatePath:
    """Gerono lemniscate x = A sin(theta), y = (B/2) sin(2 theta) (thesis track 2)."""

    start_m: tuple[float, float]
    a_m: float
    b_m: float
    phase: PhaseLaw
    rotation_rad: float = 0.0

    @property
    def duration_s(self) -> float:
        return self.phase.duration_s

    def evaluate(self, t_s: float) -> PathSample:
        ph = self.phase.evaluate(t_s)
        th = ph[0]
        A, B = self.a_m, self.b_m
        p = (A * math.sin(th), 0.5 * B * math.sin(2.0 * th))
        dp = (A * math.cos(th), B * math.cos(2.0 * th))
        ddp = (-A * math.sin(th), -2.0 * B * math.sin(2.0 * th))
        return _curve_sample(self.start_m, self.rotation_rad, p, dp, ddp, ph)


@dataclass(frozen=True, slots=True)
class EllipsePath:
    """Ellipse with semi-axes (a, b), counter-clockwise, starting at theta = 0 (tracks 3, 4)."""

    start_m: tuple[float, float]
    semi_axis_x_m: float
    semi_axis_y_m: float
    phase: PhaseLaw
    rotation_rad: float = 0.0

    @property
    def duration_s(self) -> float:
        return self.phase.duration_s

    def evaluate(self, t_s: float) -> PathSample:
        ph = self.phase.evaluate(t_s)
        th = ph[0]
        a, b = self.semi_axis_x_m, self.semi_axis_y_m
        p = (a * (math.cos(th) - 1.0), b * math.sin(th))
        dp = (-a * math.sin(th), b * math.cos(th))
        ddp = (-a * math.cos(th), -b * math.sin(th))
        return _curve_sample(self.start_m, self.rotation_rad, p, dp, ddp, ph)


@dataclass(frozen=True, slots=True)
class LinePath:
    """Straight leg along direction_rad with a quadratic speed ramp (thesis track 5)."""

    start_m: tuple[float, float]
    direction_rad: float
    ramp: QuadraticSpeedRamp

    @property
    def duration_s(self) -> float:
        return self.ramp.duration_s

    def evaluate(self, t_s: float) -> PathSample:
        s, v, a = self.ramp.evaluate(t_s)
        ux, uy = math.cos(self.direction_rad), math.sin(self.direction_rad)
        return PathSample(
            self.start_m[0] + s * ux,
            self.start_m[1] + s * uy,
            v * ux,
            v * uy,
            a * ux,
            a * uy,
            self.direction_rad,
        )


@dataclass(frozen=True, slots=True)
class CornerPath:
    """Two straight legs with a sharp corner after leg1_length_m (thesis track 1).

    The corner is geometric: the speed (from the ramp) is continuous through it, the
    direction turns by turn_rad instantly. At the corner instant itself the sample
    belongs to leg 1 (one-sided derivatives).
    """

    start_m: tuple[float, float]
    leg1_direction_rad: float
    turn_rad: float
    leg1_length_m: float
    ramp: QuadraticSpeedRamp

    def __post_init__(self) -> None:
        if not 0.0 < self.leg1_length_m < self.ramp.length_m:
            raise ParameterError(
                "leg1_length_m",
                f"must lie in (0, {self.ramp.length_m:.6g}) m, the path length "
                "speed_mean_mps * duration_s",
            )
        if not 0.0 < abs(self.turn_rad) < math.pi:
            raise ParameterError("turn_deg", "must be non-zero and within (-180, 180) deg")

    @property
    def duration_s(self) -> float:
        return self.ramp.duration_s

    @property
    def corner_time_s(self) -> float:
        """When the reference reaches the corner (bisection on the monotonic s(t))."""
        lo, hi = 0.0, self.duration_s
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if self.ramp.evaluate(mid)[0] < self.leg1_length_m:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    def evaluate(self, t_s: float) -> PathSample:
        s, v, a = self.ramp.evaluate(t_s)
        if s <= self.leg1_length_m:
            course, x0, y0, along = self.leg1_direction_rad, *self.start_m, s
        else:
            course = self.leg1_direction_rad + self.turn_rad
            x0 = self.start_m[0] + self.leg1_length_m * math.cos(self.leg1_direction_rad)
            y0 = self.start_m[1] + self.leg1_length_m * math.sin(self.leg1_direction_rad)
            along = s - self.leg1_length_m
        ux, uy = math.cos(course), math.sin(course)
        return PathSample(x0 + along * ux, y0 + along * uy, v * ux, v * uy, a * ux, a * uy, course)


# ------------------------------------------------------------------------------ TOML files

_COMMON_FIELDS = (
    "name",
    "description",
    "shape",
    "duration_s",
    "start_m",
    "initial_offset_m",
    "heading",
    "time_map",
)
_SHAPE_FIELDS: dict[str, tuple[str, ...]] = {
    "corner": (
        "speed_start_mps",
        "speed_end_mps",
        "speed_mean_mps",
        "leg1_length_m",
        "leg1_direction_deg",
        "turn_deg",
    ),
    "line": ("speed_start_mps", "speed_end_mps", "speed_mean_mps", "direction_deg"),
    "lemniscate": ("a_m", "b_m", "laps", "phase_modulation", "rotation_deg"),
    "ellipse": ("semi_axis_x_m", "semi_axis_y_m", "laps", "phase_modulation", "rotation_deg"),
}
SHAPES = tuple(_SHAPE_FIELDS)
# every key some track file may have: without a (known) shape, a key outside these is
# reported as misspelt before the missing shape is
_ANY_TRACK_FIELD = tuple(dict.fromkeys(_COMMON_FIELDS + sum(_SHAPE_FIELDS.values(), ())))
_XY = "[x, y] in metres"

_HEADING_FIELDS = {
    "tangent": ("law", "t_lat_s"),
    "fixed": ("law", "psi_deg"),
    "polynomial": ("law", "coefficients_deg"),
}


def heading_law(fields: Table) -> HeadingLaw:
    """Build a heading law from a [heading] table (a track file's or a scenario's).

    law = "tangent" (t_lat_s), "fixed" (psi_deg) or "polynomial" (coefficients_deg =
    [deg, deg/s, deg/s^2, ...]). Errors are `fields`' error type, so a scenario's
    heading is reported as a scenario error naming the scenario file.
    """
    if "law" not in fields or fields.raw("law") not in _HEADING_FIELDS:
        fields.check_keys(tuple(dict.fromkeys(sum(_HEADING_FIELDS.values(), ()))))
    law = fields.text("law", choices=_HEADING_FIELDS, what="heading law")
    fields.check_keys(_HEADING_FIELDS[law])
    if law == "tangent":
        return TangentHeading(fields.number("t_lat_s", lo=0.0, lo_open=True, unit="s"))
    if law == "fixed":
        return FixedHeading(math.radians(fields.number("psi_deg")))
    return PolynomialHeading(fields.numbers("coefficients_deg", nonempty=True))


def heading_law_from_table(
    table: Mapping[str, Any], source: str, prefix: str = "heading."
) -> HeadingLaw:
    """`heading_law` of a plain mapping; errors are TrackFileError naming `source`."""
    return heading_law(Table(table, source, error=TrackFileError, path=prefix.rstrip(".")))


def _positive(fields: Table, key: str, unit: str) -> float:
    return fields.number(key, lo=0.0, lo_open=True, unit=unit)


def _build_path(fields: Table, shape: str, duration_s: float, start_m: tuple[float, float]):
    if shape in ("corner", "line"):
        ramp = QuadraticSpeedRamp(
            duration_s,
            fields.number("speed_start_mps"),
            fields.number("speed_end_mps"),
            _positive(fields, "speed_mean_mps", "m/s"),
        )
        if shape == "line":
            return LinePath(start_m, math.radians(fields.number("direction_deg")), ramp)
        return CornerPath(
            start_m,
            math.radians(fields.number("leg1_direction_deg")),
            math.radians(fields.number("turn_deg")),
            _positive(fields, "leg1_length_m", "m"),
            ramp,
        )
    phase = PhaseLaw(duration_s, fields.integer("laps", 1), fields.number("phase_modulation", 0.0))
    rotation = math.radians(fields.number("rotation_deg", 0.0))
    if shape == "lemniscate":
        return LemniscatePath(
            start_m,
            _positive(fields, "a_m", "m"),
            _positive(fields, "b_m", "m"),
            phase,
            rotation,
        )
    return EllipsePath(
        start_m,
        _positive(fields, "semi_axis_x_m", "m"),
        _positive(fields, "semi_axis_y_m", "m"),
        phase,
        rotation,
    )


_TIME_MAP_FIELDS = ("t_s", "tau_s", "rate", "rate_dot_per_s")


def time_map_from_table(fields: Table, duration_s: float) -> TimeMap:
    """A [time_map] table: the re-timed traversal tau(t) of the track, as nodes
    (t_s, tau_s = track time, rate = dtau/dt, rate_dot_per_s) from
    autopilot.planning.retiming.TimeMap.as_table (docs/report.md#retime).

    The nodes must start at t = tau = 0, increase strictly, end at tau = duration_s (the
    track's own duration) and keep the rate in (0, 1]."""
    fields.check_keys(_TIME_MAP_FIELDS, required=_TIME_MAP_FIELDS)
    cols = [fields.numbers(k, nonempty=True) for k in _TIME_MAP_FIELDS]
    t, tau, rate, rate_dot = cols
    n = len(t)
    for key, col in zip(_TIME_MAP_FIELDS, cols, strict=True):
        if len(col) != n or n < 2:
            raise fields.error(key, f"{len(col)} values; every column needs the {n} of t_s "
                               "(at least 2)")
    if t[0] != 0.0 or tau[0] != 0.0:
        raise fields.error("t_s", "the first node must be t_s = tau_s = 0")
    for key, col in (("t_s", t), ("tau_s", tau)):
        if any(b <= a for a, b in itertools.pairwise(col)):
            raise fields.error(key, "must increase strictly")
    if not math.isclose(tau[-1], duration_s, rel_tol=0.0, abs_tol=1e-6):
        raise fields.error("tau_s", f"ends at {tau[-1]:g} s; must end at duration_s = "
                           f"{duration_s:g} s")
    if any(not 0.0 < r <= 1.0 for r in rate):
        raise fields.error("rate", "every rate must lie in (0, 1]")
    try:
        return TimeMap.from_nodes(t, tau, rate, rate_dot)
    except RetimingError as exc:
        raise fields.error(None, str(exc)) from exc


def _vector2(fields: Table, key: str) -> tuple[float, float]:
    x, y = fields.numbers(key, (0.0, 0.0), length=2, what=_XY)
    return x, y


def track_from_table(
    table: Mapping[str, Any],
    source: str,
    heading: HeadingLaw | None = None,
    initial_offset_m: tuple[float, float] | None = None,
) -> Trajectory:
    """Validate a parsed track table and build its Trajectory.

    `heading` and `initial_offset_m` override the file's [heading] table and
    initial_offset_m (a run reusing a track with another heading law, e.g. sims 1/2).
    """
    fields = Table(table, source, error=TrackFileError)
    if "shape" not in fields or fields.raw("shape") not in _SHAPE_FIELDS:
        fields.check_keys(_ANY_TRACK_FIELD)
    shape = fields.text("shape", choices=SHAPES, what="shape")
    fields.check_keys(_COMMON_FIELDS + _SHAPE_FIELDS[shape])
    duration_s = _positive(fields, "duration_s", "s")
    start_m = _vector2(fields, "start_m")
    offset = _vector2(fields, "initial_offset_m")
    name = fields.text("name", FilePath(source).stem)
    fields.text("description", "")
    try:
        path = _build_path(fields, shape, duration_s, start_m)
    except ParameterError as exc:
        raise fields.error(exc.field, exc.problem) from exc
    heading_table = fields.table("heading") if "heading" in fields else None
    if heading is None:
        if heading_table is None:
            raise fields.error("heading", "missing: give a [heading] table or pass heading=")
        heading = heading_law(heading_table)
    trajectory = Trajectory(
        path=path,
        heading=heading,
        name=name,
        initial_offset_m=offset if initial_offset_m is None else initial_offset_m,
    )
    if "time_map" in fields:
        time_map = time_map_from_table(fields.table("time_map"), duration_s)
        trajectory = with_time_map(trajectory, time_map)
    return trajectory


def load_track(
    file: str | FilePath,
    heading: HeadingLaw | None = None,
    initial_offset_m: tuple[float, float] | None = None,
) -> Trajectory:
    """Read and validate a TOML track file; errors name the file and the field."""
    return track_from_table(read_toml(file, TrackFileError), str(file), heading,
                            initial_offset_m)
