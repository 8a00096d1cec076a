"""Thrust allocation for RoboBoat's four T200s in an X: τ = [X, Y, N] -> forces f.

τ = B·f with the thesis's geometry (docs/control.md#allocation). Beyond the thesis's
pseudo-inverse, `allocate_saturating` uses the null space [1, 1, 1, 1] to meet any
demand the asymmetric +40/−30 N limits allow exactly, and scales an infeasible demand
with yaw first, then translation with its direction kept, instead of clipping single
thrusters (which turns the wrench and spins the boat). Feasibility is a closed-form
polytope test, so allocation is exact and deterministic.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import lsq_linear

from autopilot.core.messages import ThrusterForces, Wrench
from links.sim import N_THRUSTERS

# Unit vectors of a positive thruster force in body FLU (thesis figure 18).
_THRUST_DIRECTIONS = np.array([[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]]) / math.sqrt(2.0)
# Signs of the thruster positions (x, y) in units of (Lxt, Lyt): 1 FS, 2 FP, 3 RS, 4 RP.
_POSITION_SIGNS = np.array([[1.0, -1.0], [1.0, 1.0], [-1.0, -1.0], [-1.0, 1.0]])
# Relative tolerance below which a constraint's sensitivity to translation is noise.
_REL_EPS = 1e-12


class AllocationError(ValueError):
    """Bad allocation input or configuration; the message names the field at fault."""


@dataclass(frozen=True, slots=True)
class AllocationConfig:
    """Thruster geometry and per-thruster force limits.

    lxt_m, lyt_m: thruster offsets from G (*assumed* 0.263 m, docs/model.md, giving the
    thesis's LT = 0.372 m, table 1). f_max_n / f_min_n: forward / reverse limit of each
    thruster (thesis: about +40 / -30 N; derive them from the battery voltage with
    autopilot.control.thrust_curve.max_thrust_n / min_thrust_n when that matters).
    """

    lxt_m: float = 0.263
    lyt_m: float = 0.263
    f_max_n: float = 40.0
    f_min_n: float = -30.0

    def __post_init__(self) -> None:
        for name in ("lxt_m", "lyt_m", "f_max_n", "f_min_n"):
            value = getattr(self, name)
            if not isinstance(value, numbers.Real) or not math.isfinite(value):
                raise AllocationError(
                    f"AllocationConfig.{name} must be a finite number, got {value!r}"
                )
        if self.lxt_m <= 0.0 or self.lyt_m <= 0.0:
            raise AllocationError(
                f"AllocationConfig.lxt_m/lyt_m must be > 0, got {self.lxt_m}, {self.lyt_m}"
            )
        # 0 strictly inside the limits: zero demand is reachable with zero thrust and the
        # envelope fraction (a gauge of the feasible polytope) is well defined.
        if not self.f_min_n < 0.0 < self.f_max_n:
            raise AllocationError(
                "AllocationConfig needs f_min_n < 0 < f_max_n, got "
                f"f_min_n={self.f_min_n}, f_max_n={self.f_max_n}"
            )

    @property
    def lt_m(self) -> float:
        """Perpendicular moment arm LT = (Lxt + Lyt)/sqrt2 of every thruster [m]."""
        return (self.lxt_m + self.lyt_m) / math.sqrt(2.0)


DEFAULT_CONFIG = AllocationConfig()


def configuration_matrix(lxt_m: float, lyt_m: float) -> np.ndarray:
    """B (3x4) with tau = B f: columns are [direction; (r x direction)_z] per thruster."""
    positions = _POSITION_SIGNS * np.array([lxt_m, lyt_m])
    d = _THRUST_DIRECTIONS
    moment = positions[:, 0] * d[:, 1] - positions[:, 1] * d[:, 0]
    return np.vstack([d[:, 0], d[:, 1], moment])


@dataclass(frozen=True, eq=False)
class _Solver:
    """Everything about one (config, failed set) that does not depend on tau."""

    active: np.ndarray  # indices of working thrusters
    B: np.ndarray  # full 3x4 configuration matrix
    B_active: np.ndarray  # 3 x m
    P: np.ndarray  # m x 3: tau -> particular solution (B^+ or B_3^-1)
    G: np.ndarray | None  # k x 3, feasible set G tau <= h (None: under-actuated)
    h: np.ndarray | None
    f_min_n: float
    f_max_n: float
    lt_m: float

    @property
    def has_null_space(self) -> bool:
        return self.active.size == N_THRUSTERS


def _normalise_failed(failed: Iterable[int]) -> tuple[int, ...]:
    if isinstance(failed, tuple) and not failed:
        return ()  # the common case, kept cheap for the 100 Hz loop
    out = set()
    for index in failed:
        if isinstance(index, bool) or not isinstance(index, numbers.Integral):
            raise AllocationError(f"failed thruster index must be an int 0..3, got {index!r}")
        if not 0 <= int(index) < N_THRUSTERS:
            raise AllocationError(f"failed thruster index must be in 0..3, got {index}")
        out.add(int(index))
    return tuple(sorted(out))


@lru_cache(maxsize=64)
def _solver(cfg: AllocationConfig, failed: tuple[int, ...]) -> _Solver:
    B = configuration_matrix(cfg.lxt_m, cfg.lyt_m)
    active = np.array([i for i in range(N_THRUSTERS) if i not in failed], dtype=int)
    B_active = B[:, active]
    m = active.size
    G = h = None
    if m == 0:
        P = np.zeros((0, 3))
    else:
        P = np.linalg.pinv(B_active)
    if m == N_THRUSTERS:
        rows = [P[i] - P[j] for i in range(m) for j in range(m) if i != j]
        G = np.array(rows)
        h = np.full(len(rows), cfg.f_max_n - cfg.f_min_n)
    elif m == 3:
        P = np.linalg.inv(B_active)
        G = np.vstack([P, -P])
        h = np.concatenate([np.full(3, cfg.f_max_n), np.full(3, -cfg.f_min_n)])
    return _Solver(active, B, B_active, P, G, h, cfg.f_min_n, cfg.f_max_n, cfg.lt_m)


def _as_tau(tau: np.ndarray | Wrench | Iterable[float]) -> np.ndarray:
    # Fast paths for the 100 Hz loop (a float array or a Wrench): same result, no
    # array-wide checks for three numbers.
    if type(tau) is np.ndarray and tau.shape == (3,) and tau.dtype == np.float64:
        if all(map(math.isfinite, tau.tolist())):
            return tau
    elif isinstance(tau, Wrench):
        if math.isfinite(tau.X_n) and math.isfinite(tau.Y_n) and math.isfinite(tau.N_nm):
            return tau.as_array()
    if isinstance(tau, Wrench):
        arr = tau.as_array()
    else:
        arr = np.asarray(tau, dtype=float)
    if arr.shape != (3,):
        raise AllocationError(f"tau must be [X_n, Y_n, N_nm] (shape (3,)), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise AllocationError(f"tau must be finite, got {arr}")
    return arr


def _full_forces(solver: _Solver, f_active: np.ndarray) -> np.ndarray:
    f = np.zeros(N_THRUSTERS)
    f[solver.active] = f_active
    return f


def allocate_pinv(
    tau: np.ndarray | Wrench | Iterable[float],
    cfg: AllocationConfig = DEFAULT_CONFIG,
    failed: Iterable[int] = (),
) -> ThrusterForces:
    """Thesis allocation f = B^+ tau (Moore-Penrose), limits ignored.

    Failed thrusters are dropped from B (their f = 0) and the pseudo-inverse of the
    remaining columns is used. `saturated` reports whether the result breaks the
    limits, which the thesis assumes never happens; `scale` is always 1.
    """
    tau = _as_tau(tau)
    solver = _solver(cfg, _normalise_failed(failed))
    f = _full_forces(solver, solver.P @ tau)
    saturated = bool(np.any(f > cfg.f_max_n) or np.any(f < cfg.f_min_n))
    return ThrusterForces(f_n=f, saturated=saturated, scale=1.0, tau_achieved=solver.B @ f)


def _envelope_fraction_polytope(solver: _Solver, tau: np.ndarray) -> float:
    return max(0.0, float(np.max((solver.G @ tau) / solver.h)))


def _forces_in_envelope(solver: _Solver, tau: np.ndarray) -> np.ndarray:
    """Active forces for a tau inside the envelope (min sum f^2 over the null space)."""
    a = (solver.P @ tau).tolist()  # a handful of forces: plain floats from here on
    f_min, f_max = solver.f_min_n, solver.f_max_n
    if solver.has_null_space:
        lo = f_min - min(a)
        hi = f_max - max(a)
        # lo > hi only by rounding on the boundary: take the midpoint of the sliver.
        lam = min(max(0.0, lo), hi) if lo <= hi else 0.5 * (lo + hi)
        a = [x + lam for x in a]
    # Guard against rounding on the boundary: the limits are never exceeded.
    return np.array([min(max(x, f_min), f_max) for x in a])


def allocate_saturating(
    tau: np.ndarray | Wrench | Iterable[float],
    cfg: AllocationConfig = DEFAULT_CONFIG,
    failed: Iterable[int] = (),
) -> ThrusterForces:
    """Saturation-aware, fault-tolerant allocation (module docstring: priority rules).

    Meets tau exactly whenever some f within [f_min_n, f_max_n] does (using the null
    space with four thrusters, the unique solution with three). Otherwise keeps as
    much of the yaw moment as fits, then scales [X, Y] by the largest factor that
    fits beside it, direction preserved. `scale` is the smallest factor applied to any
    component (1.0 = demand met), `saturated` is True when the demand had to be scaled.
    """
    tau = _as_tau(tau)
    solver = _solver(cfg, _normalise_failed(failed))
    if solver.G is None:
        return _allocate_underactuated(solver, tau)
    G, h = solver.G, solver.h
    c = G[:, 2] * tau[2]  # constraint load per unit of kept yaw moment
    d = G[:, :2] @ tau[:2]  # constraint load per unit of kept translation
    if (c + d <= h).all():
        yaw_scale = translation_scale = 1.0
        tau_cmd = tau  # met exactly (1.0 * tau would be tau, bit for bit)
    else:
        d_tol = _REL_EPS * float(np.max(np.abs(G[:, :2]))) * (abs(tau[0]) + abs(tau[1]))
        yaw_scale, translation_scale = _priority_scales(c, d, h, d_tol)
        tau_cmd = np.array([translation_scale * tau[0], translation_scale * tau[1],
                            yaw_scale * tau[2]])
    f_active = _forces_in_envelope(solver, tau_cmd)
    f = f_active if solver.has_null_space else _full_forces(solver, f_active)
    scale = min(yaw_scale, translation_scale)
    return ThrusterForces(f_n=f, saturated=scale < 1.0, scale=scale, tau_achieved=solver.B @ f)


def _priority_scales(
    c: np.ndarray, d: np.ndarray, h: np.ndarray, d_tol: float
) -> tuple[float, float]:
    """Lexicographic max of (s, k) in [0, 1]^2 subject to s c + k d <= h, exactly.

    s scales the yaw moment, k the translation. For a fixed s, each row with d > 0 caps
    k <= (h - s c)/d and each row with d < 0 floors it, so s is feasible iff every floor
    (including k >= 0) stays below every cap (including k <= 1): one linear inequality
    in s per (floor, cap) pair, all holding at s = 0 because h > 0. The largest s is the
    smallest crossing; k is then the lowest cap at that s.
    """
    up = d > d_tol
    down = d < -d_tol
    flat = ~(up | down)
    cap0 = np.concatenate([[1.0], h[up] / d[up]])
    cap1 = np.concatenate([[0.0], -c[up] / d[up]])
    floor0 = np.concatenate([[0.0], h[down] / d[down]])
    floor1 = np.concatenate([[0.0], -c[down] / d[down]])
    alpha = floor0[:, None] - cap0[None, :]  # < 0: feasible at s = 0
    beta = floor1[:, None] - cap1[None, :]
    s = 1.0
    rising = beta > 0.0
    if np.any(rising):
        s = min(s, float(np.min(-alpha[rising] / beta[rising])))
    yaw_only = flat & (c > 0.0)
    if np.any(yaw_only):
        s = min(s, float(np.min(h[yaw_only] / c[yaw_only])))
    s = max(s, 0.0)
    k = float(np.min(cap0 + cap1 * s))
    return s, min(max(k, 0.0), 1.0)


def _allocate_underactuated(solver: _Solver, tau: np.ndarray) -> ThrusterForces:
    """Two or more thrusters failed: bounded least squares, yaw weighted by 1/LT."""
    if solver.active.size == 0:
        f = np.zeros(N_THRUSTERS)
    else:
        weights = np.array([1.0, 1.0, 1.0 / solver.lt_m])
        A = solver.B_active * weights[:, None]
        result = lsq_linear(A, tau * weights, bounds=(solver.f_min_n, solver.f_max_n))
        f = _full_forces(solver, np.clip(result.x, solver.f_min_n, solver.f_max_n))
    tau_achieved = solver.B @ f
    tau_sq = float(tau @ tau)
    scale = 1.0 if tau_sq == 0.0 else min(1.0, max(0.0, float(tau_achieved @ tau) / tau_sq))
    met = np.allclose(tau_achieved, tau, rtol=1e-9, atol=1e-9)
    return ThrusterForces(
        f_n=f, saturated=not met, scale=1.0 if met else scale, tau_achieved=tau_achieved
    )


def thrust_envelope_fraction(
    tau: np.ndarray | Wrench | Iterable[float],
    cfg: AllocationConfig = DEFAULT_CONFIG,
    failed: Iterable[int] = (),
) -> float:
    """Smallest s >= 0 with tau/s feasible: 1.0 on the envelope's boundary, > 1 outside.

    Used to check a reference's feedforward wrench before flying it. Returns inf for a
    demand the working thrusters cannot produce at any scale (under-actuated case).
    """
    tau = _as_tau(tau)
    solver = _solver(cfg, _normalise_failed(failed))
    if solver.G is not None:
        return _envelope_fraction_polytope(solver, tau)
    if not np.any(tau):
        return 0.0
    if solver.active.size == 0:
        return math.inf
    f = solver.P @ tau
    if not np.allclose(solver.B_active @ f, tau, rtol=1e-9, atol=1e-12):
        return math.inf
    return max(0.0, float(np.max(np.maximum(f / solver.f_max_n, f / solver.f_min_n))))
