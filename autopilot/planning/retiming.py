"""Retiming: slow a reference down along its own path until four T200s can follow it.

No gain fixes a reference that asks for more thrust than exists; traversing the same
path more slowly where it is expensive does (docs/control.md#retiming). Position and
heading are re-parameterised together by one time scaling with exact chain-rule
derivatives, smoothed so the result stays within the target fraction of the envelope,
and checked with the feasibility check before it is returned.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterable
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.interpolate import BPoly, PchipInterpolator, PPoly
from scipy.ndimage import minimum_filter1d, uniform_filter1d

from autopilot.control.allocation import AllocationConfig, thrust_envelope_fraction
from autopilot.control.feedforward import reference_wrench
from autopilot.core.messages import Reference
from autopilot.core.trajectory import (
    HeadingLaw,
    HeadingSample,
    Path,
    PathSample,
    TangentHeading,
    Trajectory,
)
from autopilot.core.vehicle_model import VehicleModel
from autopilot.planning.feasibility import Feasibility, check_reference

# Per bisection the bracket halves; 30 halvings of [0, 1] resolve s to 1e-9.
_BISECTION_STEPS = 30
# Coarse downward scan of s before bisecting, so the *largest* feasible s is found even
# where the fraction is not monotone in s (drag relative to a following current).
_SCAN_STEP = 0.05
# Quintic samples per interval when checking that tau(t) is strictly increasing.
_MONOTONE_SAMPLES = 8


class RetimingError(ValueError):
    """A reference cannot be retimed (bad argument, or infeasible even nearly at rest)."""


# ------------------------------------------------------------------------ chain rule


def scale_path_sample(p: PathSample, s: float, s_dot: float) -> PathSample:
    """The path sample seen at rate s = dtau/dt with ds/dt = s_dot (chain rule)."""
    s2 = s * s
    return PathSample(
        p.x_m,
        p.y_m,
        p.vx_mps * s,
        p.vy_mps * s,
        p.ax_mps2 * s2 + p.vx_mps * s_dot,
        p.ay_mps2 * s2 + p.vy_mps * s_dot,
        p.course_rad,
    )


def scale_heading_sample(h: HeadingSample, s: float, s_dot: float) -> HeadingSample:
    """The heading sample seen at rate s = dtau/dt with ds/dt = s_dot (chain rule)."""
    return HeadingSample(h.psi_rad, h.r_radps * s, h.alpha_radps2 * s * s + h.r_radps * s_dot)


# ------------------------------------------------------------------------ time map


@dataclass(frozen=True, eq=False)
class TimeMap:
    """tau(t): piecewise quintic Hermite through nodes (t_i, tau_i, s_i, s_dot_i).

    Quintic so that tau, s = dtau/dt and s_dot all match at the nodes (C2): the retimed
    acceleration contains s_dot and must not step. Evaluated with Python floats (Horner)
    because the loop samples the reference at 100 Hz. eq=False: hashed by identity,
    as the trajectory module's memo needs.
    """

    t_nodes_s: tuple[float, ...]
    coefficients: tuple[tuple[float, ...], ...]  # per interval, highest power first
    tau_end_s: float
    # (tau_s, s, s_dot_per_s) per node: what a track file stores to rebuild this map
    # bit for bit (autopilot.planning.tracks, [time_map])
    node_values: tuple[tuple[float, ...], ...] = ()

    @classmethod
    def from_nodes(cls, t_s: np.ndarray, tau_s: np.ndarray, s: np.ndarray,
                   s_dot_per_s: np.ndarray) -> TimeMap:
        t_s, tau_s, s, s_dot_per_s = (np.asarray(a, dtype=float)
                                      for a in (t_s, tau_s, s, s_dot_per_s))
        bp = BPoly.from_derivatives(t_s, np.column_stack([tau_s, s, s_dot_per_s]))
        pp = PPoly.from_bernstein_basis(bp)
        rate = pp.derivative()
        fractions = np.arange(_MONOTONE_SAMPLES) / _MONOTONE_SAMPLES
        dense = (t_s[:-1, None] + np.diff(t_s)[:, None] * fractions).ravel()
        if not np.all(rate(dense) > 0.0):
            raise RetimingError("retime: the interpolated tau(t) is not strictly increasing; "
                                "refine grid_step_s or increase smoothing_window_s")
        return cls(tuple(float(x) for x in t_s), tuple(map(tuple, pp.c.T.tolist())),
                   float(tau_s[-1]), (tuple(tau_s.tolist()), tuple(s.tolist()),
                                      tuple(s_dot_per_s.tolist())))

    def as_table(self) -> dict[str, list[float]]:
        """The nodes as a track file's [time_map] table (autopilot.planning.tracks)."""
        tau, s, s_dot = self.node_values
        return {"t_s": list(self.t_nodes_s), "tau_s": list(tau), "rate": list(s),
                "rate_dot_per_s": list(s_dot)}

    @property
    def duration_s(self) -> float:
        return self.t_nodes_s[-1]

    def evaluate(self, t_s: float) -> tuple[float, float, float]:
        """(tau, s, s_dot) at 0 <= t_s <= duration; the ends are exact (0 and tau_end)."""
        if t_s <= 0.0:
            t_s, i = 0.0, 0
        elif t_s >= self.duration_s:
            i = len(self.coefficients) - 1
        else:
            i = min(bisect.bisect_right(self.t_nodes_s, t_s) - 1, len(self.coefficients) - 1)
        dx = min(t_s, self.duration_s) - self.t_nodes_s[i]
        c = self.coefficients[i]
        n = len(c) - 1
        tau = c[0]
        for ck in c[1:]:
            tau = tau * dx + ck
        s = n * c[0]
        for k, ck in enumerate(c[1:-1], start=1):
            s = s * dx + (n - k) * ck
        s_dot = n * (n - 1) * c[0]
        for k, ck in enumerate(c[1:-2], start=1):
            s_dot = s_dot * dx + (n - k) * (n - k - 1) * ck
        if t_s <= 0.0:
            tau = 0.0
        elif t_s >= self.duration_s:
            tau = self.tau_end_s
        return min(max(tau, 0.0), self.tau_end_s), s, s_dot

    def time_of(self, tau_s: float) -> float:
        """Inverse map t(tau) by bisection on the monotone tau(t) (waypoint times)."""
        if tau_s <= 0.0:
            return tau_s
        if tau_s >= self.tau_end_s:
            return self.duration_s + (tau_s - self.tau_end_s)
        lo, hi = 0.0, self.duration_s
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if self.evaluate(mid)[0] < tau_s:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)


@dataclass(frozen=True, eq=False)
class RetimedPath:
    """The original path traversed along tau(t): satisfies the trajectory Path protocol."""

    original: Path
    time_map: TimeMap

    @property
    def duration_s(self) -> float:
        return self.time_map.duration_s

    def evaluate(self, t_s: float) -> PathSample:
        tau, s, s_dot = self.time_map.evaluate(t_s)
        return scale_path_sample(self.original.evaluate(tau), s, s_dot)


@dataclass(frozen=True, eq=False)
class RetimedHeading:
    """A heading law of the original time, re-parameterised by the same tau(t).

    Inside [0, duration] the chain rule applies; outside, the original law is asked at
    the correspondingly shifted time (it holds there), unscaled.
    """

    original: HeadingLaw
    original_path: Path
    time_map: TimeMap

    def evaluate(self, t_s: float, path: Path) -> HeadingSample:
        if t_s < 0.0:
            return self.original.evaluate(t_s, self.original_path)
        if t_s > self.time_map.duration_s:
            shifted = self.time_map.tau_end_s + (t_s - self.time_map.duration_s)
            return self.original.evaluate(shifted, self.original_path)
        tau, s, s_dot = self.time_map.evaluate(t_s)
        return scale_heading_sample(self.original.evaluate(tau, self.original_path), s, s_dot)


def with_time_map(trajectory: Trajectory, time_map: TimeMap) -> Trajectory:
    """`trajectory` traversed along tau(t): its path, heading law and waypoint times
    re-parameterised (a tangent law follows the retimed path by itself)."""
    law = trajectory.heading
    heading = (law if isinstance(law, TangentHeading)
               else RetimedHeading(law, trajectory.path, time_map))
    return replace(
        trajectory,
        path=RetimedPath(trajectory.path, time_map),
        heading=heading,
        waypoint_times_s=tuple(time_map.time_of(w) for w in trajectory.waypoint_times_s),
    )


# ------------------------------------------------------------------------ the profile


@dataclass(frozen=True)
class _EnvelopeProblem:
    """What a wrench fraction needs besides the reference (shared by every evaluation)."""

    model: VehicleModel
    cfg: AllocationConfig
    current_vx_mps: float
    current_vy_mps: float
    failed: tuple[int, ...]

    def fraction(self, ref: Reference) -> float:
        tau = reference_wrench(ref, ref.psi_rad, self.current_vx_mps, self.current_vy_mps,
                               self.model)
        return thrust_envelope_fraction(tau.as_array(), self.cfg, self.failed)

    def fraction_at_rate(self, p: PathSample, h: HeadingSample, s: float) -> float:
        """Envelope fraction of the reference point (p, h) traversed at rate s, s_dot = 0."""
        ps, hs = scale_path_sample(p, s, 0.0), scale_heading_sample(h, s, 0.0)
        return self.fraction(Reference(0.0, ps.x_m, ps.y_m, hs.psi_rad, ps.vx_mps, ps.vy_mps,
                                       hs.r_radps, ps.ax_mps2, ps.ay_mps2, hs.alpha_radps2))

    def largest_rate(self, p: PathSample, h: HeadingSample, target: float,
                     s_min: float) -> float:
        """Largest s in [s_min, 1] with fraction <= target (scan from 1 down, bisect)."""
        if self.fraction_at_rate(p, h, 1.0) <= target:
            return 1.0
        hi = 1.0
        lo = hi - _SCAN_STEP
        while lo > s_min and self.fraction_at_rate(p, h, lo) > target:
            hi, lo = lo, lo - _SCAN_STEP
        if lo <= s_min:
            lo = s_min
            if self.fraction_at_rate(p, h, lo) > target:
                raise RetimingError(
                    f"retime: the reference needs more than {target:.0%} of the thrust "
                    f"envelope even at {s_min:.3g} of its speed (min_speed_scale); the current "
                    "or a failed thruster leaves no margin to follow it at any pace")
        for _ in range(_BISECTION_STEPS):
            mid = 0.5 * (lo + hi)
            if self.fraction_at_rate(p, h, mid) <= target:
                lo = mid
            else:
                hi = mid
        return lo


def smooth_rate_squared(b_limit: np.ndarray, dtau_s: float, max_s_rate_per_s: float,
                        window_s: float) -> np.ndarray:
    """A C1 profile b <= b_limit on a uniform tau grid with |s_dot| <= max_s_rate_per_s.

    Since db/dtau = 2 s_dot, bounding the slope of b by 2 max_s_rate bounds s_dot. The
    forward/backward pass is the largest such function below the limit; each erosion
    (running minimum) followed by a running mean of the same width stays below its input
    (every mean is over points whose minimum window contains the centre) and keeps the
    slope bound.
    """
    b = np.array(b_limit, dtype=float)
    step = 2.0 * max_s_rate_per_s * dtau_s
    for i in range(1, b.size):
        b[i] = min(b[i], b[i - 1] + step)
    for i in range(b.size - 2, -1, -1):
        b[i] = min(b[i], b[i + 1] + step)
    width = max(1, 2 * round(0.5 * window_s / dtau_s) + 1)
    for _ in range(2):
        b = uniform_filter1d(minimum_filter1d(b, width, mode="nearest"), width, mode="nearest")
    return np.minimum(b, b_limit)


def _time_map_from_profile(tau_s: np.ndarray, b: np.ndarray) -> TimeMap:
    """Integrate t(tau) = int dtau / sqrt(b) (Simpson) and build the quintic inverse."""
    spline = PchipInterpolator(tau_s, b)  # monotone: never above 1 between nodes
    s = np.sqrt(b)
    s_mid = np.sqrt(np.maximum(spline(0.5 * (tau_s[:-1] + tau_s[1:])), np.min(b)))
    dtau = np.diff(tau_s)
    dt = dtau / 6.0 * (1.0 / s[:-1] + 4.0 / s_mid + 1.0 / s[1:])
    t_s = np.concatenate([[0.0], np.cumsum(dt)])
    return TimeMap.from_nodes(t_s, tau_s, s, 0.5 * spline(tau_s, 1))


# ------------------------------------------------------------------------ public entry


@dataclass(frozen=True)
class RetimedResult:
    """The retimed trajectory and what retiming did to it."""

    trajectory: Trajectory
    original_duration_s: float
    duration_s: float
    min_s: float  # smallest dtau/dt along the reference (1: untouched)
    original_peak_fraction: float
    peak_fraction: float  # check_reference peak of the retimed reference
    iterations: int
    converged: bool  # peak_fraction <= target_fraction + tolerance
    feasibility: Feasibility = field(repr=False)
    time_map: TimeMap | None = field(default=None, repr=False)  # None when unchanged

    @property
    def duration_increase_fraction(self) -> float:
        return self.duration_s / self.original_duration_s - 1.0

    def as_dict(self) -> dict:
        return {
            "original_duration_s": round(self.original_duration_s, 3),
            "duration_s": round(self.duration_s, 3),
            "duration_increase_pct": round(100.0 * self.duration_increase_fraction, 2),
            "min_s": round(self.min_s, 4),
            "original_peak_envelope_fraction": round(self.original_peak_fraction, 4),
            "peak_envelope_fraction": round(self.peak_fraction, 4),
            "iterations": self.iterations,
            "converged": self.converged,
        }


def retime(
    trajectory: Trajectory,
    model: VehicleModel,
    cfg: AllocationConfig,
    current_vx_mps: float,
    current_vy_mps: float,
    failed: Iterable[int] = (),
    target_fraction: float = 0.9,
    *,
    tolerance: float = 0.005,
    grid_step_s: float = 0.05,
    max_s_rate_per_s: float = 0.05,
    smoothing_window_s: float = 2.0,
    min_speed_scale: float = 0.05,
    max_iterations: int = 25,
    check_dt_s: float = 0.05,
) -> RetimedResult:
    """Slow `trajectory` along its own path so its feedforward wrench fits the envelope.

    target_fraction: the envelope share the retimed reference may use (0.9 leaves 10 %
    for the PID's corrections; assumed). tolerance: accepted excess of the final
    check_reference peak over the target. grid_step_s: tau grid of the profile.
    max_s_rate_per_s: bound on |ds/dt| in the smoothing (its cost is M |v| s_dot; 0.05/s
    at 1.3 m/s is 1.8 N, assumed). smoothing_window_s: width of the running minimum and
    mean in tau. min_speed_scale: the smallest s allowed. A reference that already fits
    (every s = 1) is returned as the very same Trajectory object.
    """
    failed = tuple(failed)
    if not 0.0 < target_fraction:
        raise RetimingError(f"retime: target_fraction must be > 0, got {target_fraction}")
    for name, value in (("grid_step_s", grid_step_s), ("max_s_rate_per_s", max_s_rate_per_s),
                        ("smoothing_window_s", smoothing_window_s), ("check_dt_s", check_dt_s),
                        ("tolerance", tolerance)):
        if not value > 0.0:
            raise RetimingError(f"retime: {name} must be > 0, got {value}")
    if not 0.0 < min_speed_scale < 1.0:
        raise RetimingError(f"retime: min_speed_scale must lie in (0, 1), got {min_speed_scale}")
    if not trajectory.duration_s > 0.0:
        raise RetimingError(f"retime: trajectory {trajectory.name!r} has no duration")

    def check(traj: Trajectory) -> Feasibility:
        return check_reference(traj, model, cfg, current_vx_mps, current_vy_mps, failed,
                               dt_s=check_dt_s)

    original_check = check(trajectory)
    problem = _EnvelopeProblem(model, cfg, current_vx_mps, current_vy_mps, failed)
    path, law = trajectory.path, trajectory.heading
    n = max(2, math.ceil(trajectory.duration_s / grid_step_s) + 1)
    tau = np.linspace(0.0, trajectory.duration_s, n)
    samples = [(path.evaluate(float(x)), law.evaluate(float(x), path)) for x in tau]
    limit = np.array([problem.largest_rate(p, h, target_fraction, min_speed_scale)
                      for p, h in samples])
    if np.all(limit == 1.0):
        return RetimedResult(trajectory, trajectory.duration_s, trajectory.duration_s, 1.0,
                             original_check.peak_fraction, original_check.peak_fraction, 0,
                             original_check.peak_fraction <= target_fraction + tolerance,
                             original_check)

    for iteration in range(1, max_iterations + 1):
        b = smooth_rate_squared(limit**2, float(tau[1] - tau[0]), max_s_rate_per_s,
                                smoothing_window_s)
        time_map = _time_map_from_profile(tau, b)
        retimed = with_time_map(trajectory, time_map)
        result = check(retimed)
        over = result.fraction > target_fraction + 0.5 * tolerance
        converged = result.peak_fraction <= target_fraction + tolerance
        if converged or iteration == max_iterations:
            break
        # Lower the limit at the nodes bracketing each over-target check sample.
        factor = np.ones(n)
        tau_over = np.array([time_map.evaluate(float(t))[0] for t in result.t_s[over]])
        need = np.sqrt(target_fraction / result.fraction[over])
        j = np.clip(np.searchsorted(tau, tau_over), 1, n - 1)
        np.minimum.at(factor, j, need)
        np.minimum.at(factor, j - 1, need)
        limit = np.maximum(limit * factor, min_speed_scale)
    dense_t = np.linspace(0.0, time_map.duration_s, 20 * n)
    min_s = float(min(time_map.evaluate(float(t))[1] for t in dense_t))
    return RetimedResult(retimed, trajectory.duration_s, retimed.duration_s, min_s,
                         original_check.peak_fraction, result.peak_fraction, iteration,
                         converged, result, time_map)
