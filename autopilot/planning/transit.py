"""References from the boat's present state: stop here, turn on the spot, go there.

Every operator mode flies one of these through the same tracking loop (PID +
feedforward + disturbance observer + saturation-aware allocation) that flies the
thesis tracks: HOLD and LOITER stop at the stopping point and keep station there;
GUIDED, RTL and SMART_RTL transit to a point (or along points) at a speed and then keep
station. They start from where the boat is and how fast it moves, so taking over from
another mode causes no jump in the reference (docs/ardurover.md#modes).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

from autopilot.core.frames import wrap_pi
from autopilot.core.trajectory import (
    FixedHeading,
    HeadingLaw,
    HeadingSample,
    RoiHeading,
    Trajectory,
)
from autopilot.planning.paths import SAME_POINT_M, STILL_S, BrakePath, StationPath
from autopilot.planning.waypoints import Waypoint, YawSchedule, waypoint_trajectory

#: The peak rate of a quintic smoothstep turn is this many times its mean rate.
QUINTIC_PEAK = 1.875


@dataclass(frozen=True, slots=True)
class HeadingChoice:
    """How the bow points while a reference runs: at a region of interest (wins), to a
    commanded heading (turning there smoothly), or, with neither, along the path (LOS)
    in transit and held where it is on the spot."""

    yaw_rad: float | None = None
    roi_m: tuple[float, float] | None = None
    turn_rate_radps: float | None = None  # a turn on the spot at this peak rate


#: The default: LOS in transit, the heading held on the spot.
NO_HEADING = HeadingChoice()


@dataclass(frozen=True, slots=True)
class TransitSettings:
    """The parameters a transit is shaped by (WP_ACCEL, WP_RADIUS, LOS_TLAT,
    ATC_STR_RAT_MAX)."""

    accel_mps2: float
    radius_m: float
    t_lat_s: float
    turn_rate_radps: float


@dataclass(frozen=True, slots=True)
class RateHeading:
    """psi_d = psi0 + r t: a commanded yaw rate (GUIDED yaw_rate setpoints)."""

    psi0_rad: float
    r_radps: float

    def evaluate(self, t_s: float, path) -> HeadingSample:
        return HeadingSample(self.psi0_rad + self.r_radps * max(t_s, 0.0), self.r_radps, 0.0)


def stopping_point(x_m: float, y_m: float, vx_mps: float, vy_mps: float,
                   accel_mps2: float) -> tuple[float, float]:
    """Where a boat at (x, y) moving at (vx, vy) comes to rest braking at accel_mps2."""
    return BrakePath(x_m, y_m, vx_mps, vy_mps, accel_mps2).end_m


def turn_duration_s(psi0_rad: float, psi1_rad: float, rate_radps: float) -> float:
    """How long turn_heading takes: the quintic's peak rate is rate_radps."""
    if rate_radps <= 0.0:
        return 0.0
    return QUINTIC_PEAK * abs(wrap_pi(psi1_rad - psi0_rad)) / rate_radps


def turn_heading(psi0_rad: float, psi1_rad: float, rate_radps: float) -> HeadingLaw:
    """From psi0 to psi1 the shorter way round, a quintic smoothstep whose peak rate is
    rate_radps; held after."""
    dpsi = wrap_pi(psi1_rad - psi0_rad)
    if abs(dpsi) < 1e-9 or rate_radps <= 0.0:
        return FixedHeading(psi0_rad + dpsi)
    t_turn = turn_duration_s(psi0_rad, psi1_rad, rate_radps)
    return YawSchedule(arrive_s=(0.0, t_turn), depart_s=(0.0, t_turn),
                       psi_rad=(psi0_rad, psi0_rad + dpsi))


def _spot_heading(psi_rad: float, heading: HeadingChoice, turn_rate_radps: float
                  ) -> HeadingLaw:
    if heading.roi_m is not None:
        return RoiHeading(*heading.roi_m)
    if heading.yaw_rad is not None:
        return turn_heading(psi_rad, heading.yaw_rad, heading.turn_rate_radps or turn_rate_radps)
    return FixedHeading(psi_rad)


def hold_trajectory(x_m: float, y_m: float, vx_mps: float, vy_mps: float, psi_rad: float,
                    settings: TransitSettings, heading: HeadingChoice = NO_HEADING,
                    name: str = "hold") -> Trajectory:
    """Brake in a straight line from the present state to the stopping point and keep
    station there (the reference holds its end), bow held at psi_rad, turned to the
    commanded heading or pointed at the region of interest."""
    path = BrakePath(x_m, y_m, vx_mps, vy_mps, settings.accel_mps2)
    return Trajectory(path, _spot_heading(psi_rad, heading, settings.turn_rate_radps),
                      name=name, waypoint_times_s=(path.duration_s,))


def station_trajectory(x_m: float, y_m: float, psi_rad: float, settings: TransitSettings,
                       heading: HeadingChoice = NO_HEADING, name: str = "station"
                       ) -> Trajectory:
    """Keep station at (x, y) from now on (the boat is there already, at rest)."""
    return Trajectory(StationPath(x_m, y_m, STILL_S),
                      _spot_heading(psi_rad, heading, settings.turn_rate_radps),
                      name=name, waypoint_times_s=(STILL_S,))


def transit_trajectory(start_m: tuple[float, float], points_m: Sequence[tuple[float, float]],
                       speed_mps: float, settings: TransitSettings, start_psi_rad: float,
                       heading: HeadingChoice = NO_HEADING, start_speed_mps: float = 0.0,
                       name: str = "transit") -> Trajectory:
    """From start_m through points_m (corners blended, stop at the last) at speed_mps,
    starting at start_speed_mps along the first leg; then hold the last point. A
    commanded heading is turned to over the whole way, or, with heading.turn_rate_radps,
    at that rate from the start.

    waypoint_times_s gives the time each of points_m is reached (the start is at 0)."""
    wps = [Waypoint(*start_m)]
    for p in points_m:
        if math.hypot(p[0] - wps[-1].x_m, p[1] - wps[-1].y_m) >= SAME_POINT_M:
            wps.append(Waypoint(*p))
    if len(wps) < 2:
        return station_trajectory(*start_m, start_psi_rad, settings, heading, name)
    if heading.roi_m is None and heading.yaw_rad is not None:
        yaw = start_psi_rad + wrap_pi(heading.yaw_rad - start_psi_rad)
        wps[0] = dataclasses.replace(wps[0], yaw_rad=start_psi_rad)
        wps[-1] = dataclasses.replace(wps[-1], yaw_rad=yaw)
    traj = waypoint_trajectory(wps, speed_mps, acceptance_radius_m=max(settings.radius_m, 0.01),
                               accel_max_mps2=settings.accel_mps2, t_lat_s=settings.t_lat_s,
                               name=name, start_speed_mps=start_speed_mps)
    if heading.roi_m is not None:
        traj = dataclasses.replace(traj, heading=RoiHeading(*heading.roi_m))
    elif heading.yaw_rad is not None and heading.turn_rate_radps:
        # turn first (at that rate), rather than over the whole way
        traj = dataclasses.replace(traj, heading=turn_heading(
            start_psi_rad, heading.yaw_rad, heading.turn_rate_radps))
    return traj


def along_track_speed(vx_mps: float, vy_mps: float, start_m: tuple[float, float],
                      target_m: tuple[float, float]) -> float:
    """The part of a velocity along the line from start to target (>= 0): how fast a
    new transit there may start."""
    dx, dy = target_m[0] - start_m[0], target_m[1] - start_m[1]
    d = math.hypot(dx, dy)
    if d < SAME_POINT_M:
        return 0.0
    return max((vx_mps * dx + vy_mps * dy) / d, 0.0)
