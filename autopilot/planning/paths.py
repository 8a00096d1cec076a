"""Elementary time-parameterised paths the operator modes are made of.

Why here and not in waypoints.py: a waypoint run is lines and blended arcs between
points; the operator modes also need a stop from the present velocity (HOLD, LOITER,
GUIDED's loiter), a point held still, a circle flown a number of turns
(NAV_LOITER_TURNS) and two paths flown one after the other. Each is exact to second
order (position, velocity, acceleration analytic), so the tracking loop's derivative
term and feedforward see the same kind of reference they see on a thesis track
(docs/scenarios.md#control).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

from autopilot.core.trajectory import Path, PathSample

#: The duration given to a path that does not move (the reference holds it after).
STILL_S = 1e-3
#: Points closer than this [m] are the same point (no leg between them).
SAME_POINT_M = 1e-3
#: Speeds below this [m/s] count as at rest (no direction, nothing to brake).
REST_MPS = 1e-6


@dataclass(frozen=True, slots=True)
class StationPath:
    """Hold one point for a duration (and, as every path, after it)."""

    x_m: float
    y_m: float
    duration: float = STILL_S
    course_rad: float = 0.0

    @property
    def duration_s(self) -> float:
        return self.duration

    def evaluate(self, t_s: float) -> PathSample:
        return PathSample(self.x_m, self.y_m, 0.0, 0.0, 0.0, 0.0, self.course_rad)


@dataclass(frozen=True, slots=True)
class BrakePath:
    """From (x0, y0) moving at (vx0, vy0), decelerate at accel_mps2 in a straight line to
    rest at the stopping point, v0^2 / (2 a) ahead (ArduPilot's stopping location)."""

    x0_m: float
    y0_m: float
    vx0_mps: float
    vy0_mps: float
    accel_mps2: float

    @property
    def speed0_mps(self) -> float:
        return math.hypot(self.vx0_mps, self.vy0_mps)

    @property
    def duration_s(self) -> float:
        v0 = self.speed0_mps
        return v0 / self.accel_mps2 if v0 > REST_MPS else STILL_S

    @property
    def end_m(self) -> tuple[float, float]:
        p = self.evaluate(self.duration_s)
        return p.x_m, p.y_m

    def evaluate(self, t_s: float) -> PathSample:
        v0 = self.speed0_mps
        if v0 <= REST_MPS:
            return PathSample(self.x0_m, self.y0_m, 0.0, 0.0, 0.0, 0.0, 0.0)
        ux, uy = self.vx0_mps / v0, self.vy0_mps / v0
        a = self.accel_mps2
        t = min(max(t_s, 0.0), self.duration_s)
        s = v0 * t - 0.5 * a * t * t
        v = max(v0 - a * t, 0.0)
        acc = a if t < self.duration_s else 0.0
        return PathSample(self.x0_m + ux * s, self.y0_m + uy * s, ux * v, uy * v,
                          -ux * acc, -uy * acc, math.atan2(uy, ux))


def trapezoid(length_m: float, speed_mps: float, accel_mps2: float
              ) -> tuple[float, float, float]:
    """Rest-to-rest speed profile over a distance: (cruise speed, ramp time, total time);
    triangular when the distance is too short to reach speed_mps."""
    v = min(speed_mps, math.sqrt(accel_mps2 * length_m))
    t_ramp = v / accel_mps2
    return v, t_ramp, 2.0 * t_ramp + (length_m - v * t_ramp) / v


def trapezoid_at(t_s: float, length_m: float, v_mps: float, t_ramp_s: float,
                 total_s: float, accel_mps2: float) -> tuple[float, float, float]:
    """Distance, speed and acceleration at t_s along trapezoid(...)'s profile."""
    t = min(max(t_s, 0.0), total_s)
    if t < t_ramp_s:
        return 0.5 * accel_mps2 * t * t, accel_mps2 * t, accel_mps2
    ramp_m = 0.5 * accel_mps2 * t_ramp_s * t_ramp_s
    if t <= total_s - t_ramp_s:
        return ramp_m + v_mps * (t - t_ramp_s), v_mps, 0.0
    left = total_s - t
    if left <= 0.0:
        return length_m, 0.0, 0.0
    return length_m - 0.5 * accel_mps2 * left * left, accel_mps2 * left, -accel_mps2


@dataclass(frozen=True)
class CirclePath:
    """`turns` full turns round (cx, cy) at radius_m, from the polar angle phi0_rad,
    counter-clockwise for direction +1 and clockwise for -1 (ENU), rest to rest: speed
    ramps up and down at accel_mps2, and is capped so the centripetal acceleration
    v^2 / R stays within accel_mps2 too."""

    cx_m: float
    cy_m: float
    radius_m: float
    phi0_rad: float
    direction: float
    turns: float
    speed_mps: float
    accel_mps2: float

    def __post_init__(self) -> None:
        if not (self.radius_m > 0 and self.turns >= 0 and self.speed_mps > 0
                and self.accel_mps2 > 0 and self.direction in (-1.0, 1.0)):
            raise ValueError(f"CirclePath: invalid {self!r}")

    @property
    def length_m(self) -> float:
        return 2.0 * math.pi * self.radius_m * self.turns

    def _profile(self) -> tuple[float, float, float]:
        v = min(self.speed_mps, math.sqrt(self.accel_mps2 * self.radius_m))
        if self.length_m <= 0.0:
            return v, 0.0, STILL_S
        return trapezoid(self.length_m, v, self.accel_mps2)

    @property
    def duration_s(self) -> float:
        return self._profile()[2]

    def angle_at(self, t_s: float) -> float:
        """Angle covered [rad] by t_s (ArduRover counts turns with it)."""
        v, t_ramp, total = self._profile()
        if self.length_m <= 0.0:
            return 0.0
        return trapezoid_at(t_s, self.length_m, v, t_ramp, total, self.accel_mps2)[0] \
            / self.radius_m

    def point(self, phi_rad: float) -> tuple[float, float]:
        return (self.cx_m + self.radius_m * math.cos(phi_rad),
                self.cy_m + self.radius_m * math.sin(phi_rad))

    def evaluate(self, t_s: float) -> PathSample:
        v, t_ramp, total = self._profile()
        if self.length_m > 0.0:
            s, sd, sdd = trapezoid_at(t_s, self.length_m, v, t_ramp, total, self.accel_mps2)
        else:
            s = sd = sdd = 0.0
        R, d = self.radius_m, self.direction
        phi = self.phi0_rad + d * s / R
        c, si = math.cos(phi), math.sin(phi)
        tx, ty = -d * si, d * c  # unit tangent in the direction of travel
        return PathSample(self.cx_m + R * c, self.cy_m + R * si, sd * tx, sd * ty,
                          sdd * tx - sd * sd * c / R, sdd * ty - sd * sd * si / R,
                          math.atan2(ty, tx))


@dataclass(frozen=True, slots=True)
class VelocityPath:
    """From (x0, y0) moving at (vx0, vy0), change velocity to (vx1, vy1) at accel_mps2
    (a straight blend), then keep it for horizon_s: a GUIDED velocity setpoint, which
    runs until it is renewed or times out."""

    x0_m: float
    y0_m: float
    vx0_mps: float
    vy0_mps: float
    vx1_mps: float
    vy1_mps: float
    accel_mps2: float
    horizon_s: float = 3600.0

    @property
    def blend_s(self) -> float:
        dv = math.hypot(self.vx1_mps - self.vx0_mps, self.vy1_mps - self.vy0_mps)
        return dv / self.accel_mps2

    @property
    def duration_s(self) -> float:
        return self.blend_s + self.horizon_s

    def evaluate(self, t_s: float) -> PathSample:
        tb = self.blend_s
        t = min(max(t_s, 0.0), self.duration_s)
        if tb > 0.0 and t < tb:
            ax, ay = (self.vx1_mps - self.vx0_mps) / tb, (self.vy1_mps - self.vy0_mps) / tb
            vx, vy = self.vx0_mps + ax * t, self.vy0_mps + ay * t
            x = self.x0_m + self.vx0_mps * t + 0.5 * ax * t * t
            y = self.y0_m + self.vy0_mps * t + 0.5 * ay * t * t
        else:
            ax = ay = 0.0
            xb = self.x0_m + 0.5 * (self.vx0_mps + self.vx1_mps) * tb
            yb = self.y0_m + 0.5 * (self.vy0_mps + self.vy1_mps) * tb
            vx, vy = self.vx1_mps, self.vy1_mps
            x, y = xb + vx * (t - tb), yb + vy * (t - tb)
        return PathSample(x, y, vx, vy, ax, ay, math.atan2(vy, vx))


@dataclass(frozen=True)
class ChainedPath:
    """Paths flown one after the other (each must start where the previous one ends, at
    rest, for the chain to stay continuous)."""

    parts: tuple[Path, ...]

    def __post_init__(self) -> None:
        if not self.parts:
            raise ValueError("ChainedPath: no parts")

    @property
    def starts_s(self) -> tuple[float, ...]:
        out, t = [], 0.0
        for p in self.parts:
            out.append(t)
            t += p.duration_s
        return tuple(out)

    @property
    def duration_s(self) -> float:
        return sum(p.duration_s for p in self.parts)

    def evaluate(self, t_s: float) -> PathSample:
        starts = self.starts_s
        k = max(bisect.bisect_right(starts, t_s) - 1, 0)
        part = self.parts[k]
        return part.evaluate(min(t_s - starts[k], part.duration_s))


def chain(parts: Sequence[Path]) -> Path:
    """One path, or a ChainedPath of several."""
    return parts[0] if len(parts) == 1 else ChainedPath(tuple(parts))
