"""Environment: water current, wind and the thesis's random disturbance force.

Current and wind are given as speed and direction (deg counter-clockwise from east, the
direction they flow toward, as in the thesis), constant or slowly varying (a sinusoid in
speed and in direction). The disturbance is the thesis's "random external force of
magnitude 15 N along +-n1 and +-n2" whose time profile the thesis does not give: here
each component is piecewise linear between knots drawn uniformly in [-F, F] every
`hold_s` seconds, so it is bounded by F on each axis, continuous (no impulse the
integrator would have to resolve) and reproducible from its seed: knots are drawn from
chunks keyed by (seed, chunk index), so the value at time t does not depend on the
step size or on how the run was split.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Flow:
    """A horizontal flow (current or wind): the velocity it moves toward, ENU."""

    speed_mps: float = 0.0
    direction_deg: float = 0.0  # CCW from east, direction of travel
    speed_amplitude_mps: float = 0.0  # slow variation: speed(t) = s + A sin(2 pi t / T)
    direction_amplitude_deg: float = 0.0
    period_s: float = 600.0

    def __post_init__(self) -> None:
        for name in ("speed_mps", "direction_deg", "speed_amplitude_mps",
                     "direction_amplitude_deg", "period_s"):
            val = getattr(self, name)
            if not isinstance(val, int | float) or not math.isfinite(val):
                raise ValueError(f"flow field {name!r} must be a finite number, got {val!r}")
        if self.speed_mps < 0 or self.speed_amplitude_mps < 0:
            raise ValueError("flow field 'speed_mps' / 'speed_amplitude_mps' must be >= 0")
        if self.speed_amplitude_mps > self.speed_mps:
            raise ValueError("flow field 'speed_amplitude_mps' must not exceed 'speed_mps'")
        if self.period_s <= 0:
            raise ValueError("flow field 'period_s' must be > 0")

    def velocity(self, t_s: float) -> tuple[float, float]:
        """(vx, vy) [m/s] ENU at time t."""
        ph = 2.0 * math.pi * t_s / self.period_s
        s = self.speed_mps + self.speed_amplitude_mps * math.sin(ph)
        d = math.radians(self.direction_deg + self.direction_amplitude_deg * math.sin(ph))
        return s * math.cos(d), s * math.sin(d)


_CHUNK = 64  # knots per chunk


@dataclass
class Disturbance:
    """Seeded, bounded random force [N] on n1 and n2 (inertial), applied at G."""

    magnitude_n: float = 0.0
    hold_s: float = 2.0
    seed: int = 0
    _cache: dict[int, np.ndarray] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if not math.isfinite(self.magnitude_n) or self.magnitude_n < 0:
            raise ValueError(f"disturbance field 'magnitude_n' must be >= 0, got "
                             f"{self.magnitude_n}")
        if not math.isfinite(self.hold_s) or self.hold_s <= 0:
            raise ValueError(f"disturbance field 'hold_s' must be > 0, got {self.hold_s}")

    def _knots(self, chunk: int) -> np.ndarray:
        k = self._cache.get(chunk)
        if k is None:
            rng = np.random.default_rng([int(self.seed) & 0xFFFFFFFF, chunk])
            k = rng.uniform(-1.0, 1.0, size=(_CHUNK, 2))
            if chunk == 0:
                k[0] = 0.0  # the run starts undisturbed
            if len(self._cache) > 8:
                self._cache.clear()
            self._cache[chunk] = k
        return k

    def _knot(self, i: int) -> np.ndarray:
        return self._knots(i // _CHUNK)[i % _CHUNK]

    def force(self, t_s: float) -> tuple[float, float]:
        """(Fx, Fy) [N] inertial at time t (t < 0 treated as 0)."""
        if self.magnitude_n == 0.0:
            return 0.0, 0.0
        s = max(t_s, 0.0) / self.hold_s
        i = int(s)
        w = s - i
        f = (1.0 - w) * self._knot(i) + w * self._knot(i + 1)
        return float(self.magnitude_n * f[0]), float(self.magnitude_n * f[1])


@dataclass(frozen=True)
class Environment:
    """Everything outside the hull: current, wind, disturbance."""

    current: Flow = Flow()
    wind: Flow = Flow()
    disturbance_magnitude_n: float = 0.0
    disturbance_hold_s: float = 2.0

    def disturbance(self, seed: int) -> Disturbance:
        return Disturbance(self.disturbance_magnitude_n, self.disturbance_hold_s, seed)

    @staticmethod
    def thesis(current_speed_mps: float = 0.2121) -> Environment:
        """The thesis's reference environment (scenarios.md): current toward 45 deg,
        wind 2.7042 m/s toward 33.7 deg, 15 N disturbance."""
        return Environment(Flow(current_speed_mps, 45.0), Flow(2.7042, 33.7), 15.0)
