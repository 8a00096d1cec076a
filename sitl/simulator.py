"""The simulator interface: N RoboBoats, their ESCs, supply and environment, stepped.

ArduPilot-style: this class owns what every simulated boat shares (time, rate, the
environment, faults, events); the vessel is data (the TOML) plus the compiled model in
`sitl.kernel` / `sitl.plant`. The physics never sees a protocol: ESC PWM (or, with
ideal actuators, thrust) in, truth out. One boat is a batch of one, so single and
batch runs share every line of code.

Truth layout: eta = (x, y, z [m] ENU; phi, theta, psi [rad] 3-1-2 Euler),
nu = (u, v, w [m/s]; p, q, r [rad/s]) body FLU about G.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from links.sim import N_THRUSTERS, NEUTRAL_PWM_US, PWM_MAX_US, PWM_MIN_US
from sitl.battery import BatteryParams
from sitl.environment import Environment
from sitl.esc import EscFault, EscFaultError
from sitl.params import STATUS_CAPSIZED, STATUS_NONFINITE, STATUS_OUTSIDE_FIT, pack_params
from sitl.plant import PARALLEL_MIN_BOATS, plant_batch, plant_serial
from sitl.state_index import (
    DISTURBANCE,
    ETA,
    N_INPUT,
    N_STATE,
    N_SUPPLY,
    NU,
    POSITION,
    WATER_CURRENT,
    WIND,
    State,
    Supply,
)
from sitl.thrust_curve import load_t200_table
from sitl.vessel import Vessel, load_vessel

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class Event:
    """Something the user must hear about: the hull left the fitted box, capsized, ..."""

    t_s: float
    boat: int
    kind: str  # "left_fit_box" | "back_in_fit_box" | "capsized" | "nonfinite"
    detail: str = ""


class Simulator:
    """Steps `n_boats` boats at `dt_s` (RK4), each control call holding its commands.

    supply: fixed_voltage_v=None uses the vessel's battery; a number [V] gives a fixed bench
    supply (the thesis scenarios fix theirs in their files). ideal_actuators: commands are
    thrusts [N].
    """

    def __init__(self, vessel: Vessel | None = None, environment: Environment | None = None,
                 n_boats: int = 1, seeds: int | np.ndarray = 0, dt_s: float = 0.005,
                 ideal_actuators: bool = False, fixed_voltage_v: float | None = None,
                 eta0: np.ndarray | None = None, nu0: np.ndarray | None = None) -> None:
        if n_boats < 1:
            raise ValueError(f"n_boats must be >= 1, got {n_boats}")
        if not (0.0 < dt_s <= 0.05):
            raise ValueError(f"dt_s must be in (0, 0.05] s, got {dt_s}")
        if fixed_voltage_v is not None and not (10.0 <= fixed_voltage_v <= 20.0):
            raise ValueError(
                f"fixed_voltage_v must be within the T200 data, [10, 20] V, got {fixed_voltage_v}")
        self.vessel = vessel if vessel is not None else load_vessel()
        self.environment = environment if environment is not None else Environment()
        self.n = n_boats
        self.dt_s = dt_s
        self.ideal = bool(ideal_actuators)
        seeds_arr = np.atleast_1d(np.asarray(seeds, dtype=np.int64))
        if seeds_arr.size == 1 and n_boats > 1:
            seeds_arr = seeds_arr[0] + np.arange(n_boats)
        if seeds_arr.size != n_boats:
            raise ValueError(f"need one seed per boat ({n_boats}), got {seeds_arr.size}")
        self.seeds = seeds_arr
        self.disturbance = self.environment.disturbance(seeds_arr)
        self.t_s = 0.0
        self._steps = 0

        self.P = np.tile(pack_params(self.vessel), (n_boats, 1))
        self.X = np.zeros((n_boats, N_STATE))
        self.X[:, State.Z] = self._equilibrium_heave()
        if eta0 is not None:
            self.X[:, ETA] = np.broadcast_to(eta0, (n_boats, 6))
        if nu0 is not None:
            self.X[:, NU] = np.broadcast_to(nu0, (n_boats, 6))
        self.U = np.zeros((n_boats, N_INPUT))
        nt = N_THRUSTERS
        self.cmd = np.full((n_boats, nt), 0.0 if self.ideal else NEUTRAL_PWM_US)
        self.thrust_n = np.zeros((n_boats, nt))
        self.current_a = np.zeros((n_boats, nt))
        self.rpm = np.zeros((n_boats, nt))
        self.fault_mode = np.zeros((n_boats, nt), dtype=np.int64)
        self.fault_value = np.full((n_boats, nt), NEUTRAL_PWM_US)
        self.derate = np.ones((n_boats, nt))
        self.status = np.zeros(n_boats, dtype=np.int64)
        self.events: list[Event] = []

        table = load_t200_table()
        self._tabs = (np.ascontiguousarray(table.thrust_n), np.ascontiguousarray(table.current_a),
                      np.ascontiguousarray(table.rpm), np.array(table.grid_args()))
        v = self.vessel
        self._tau_s = v.spinup_tau_s
        self.battery = BatteryParams(n_cells=int(v.n_cells), capacity_ah=v.capacity_ah,
                                     internal_resistance_ohm=v.internal_resistance_ohm)
        #: The pack's rated voltage [V] (14.8 V for the 4S): what to plan with when the
        #: supply is not fixed; the ESCs see `voltage_v`.
        self.nominal_voltage_v = self.battery.nominal_voltage_v
        soc_grid = np.asarray(self.battery.soc_grid, dtype=float)
        ocv = np.asarray(self.battery.ocv_per_cell_v, dtype=float)
        self._bat = (v.capacity_ah, v.internal_resistance_ohm, int(v.n_cells), soc_grid, ocv)
        self.supply = np.zeros((n_boats, N_SUPPLY))
        self.supply[:, Supply.SOC] = v.initial_soc
        self.supply[:, Supply.VOLTAGE_V] = (
            fixed_voltage_v if fixed_voltage_v is not None
            else int(v.n_cells) * np.interp(v.initial_soc, soc_grid, ocv))
        self.supply[:, Supply.FIXED_VOLTAGE_V] = (fixed_voltage_v if fixed_voltage_v is not None
                                                  else 0.0)
        self._outside = np.zeros(n_boats, dtype=bool)
        #: SIM_WIND_TURB's gust, t -> (vx, vy) [m/s] ENU added to the wind (sitl.sim_params)
        self.wind_gust: Callable[[float], np.ndarray] | None = None
        self.fit_excursions = np.zeros(n_boats, dtype=np.int64)

    def _equilibrium_heave(self) -> float:
        """z where buoyancy balances weight (about -0.35 mm for the thesis hull)."""
        from scipy.optimize import brentq

        from sitl.kernel import derivative

        p = self.P[0]

        def wdot(z: float) -> float:
            x = np.zeros(N_STATE)
            x[State.Z] = z
            dx = np.zeros(N_STATE)
            derivative(x, np.zeros(N_INPUT), p, dx)
            return dx[State.W]

        return brentq(wdot, -0.05, 0.05, xtol=1e-12)

    @property
    def capacity_ah(self) -> float:
        """The pack's capacity [Ah] the battery model drains."""
        return float(self._bat[0])

    @capacity_ah.setter
    def capacity_ah(self, value: float) -> None:
        if not value > 0.0:
            raise ValueError(f"capacity must be > 0 Ah, got {value}")
        self._bat = (float(value), *self._bat[1:])

    # ---- faults -------------------------------------------------------------------
    def set_fault(self, thruster: int, mode: str, value: float | None = None,
                  boat: int = 0) -> None:
        """Thruster fault at any time: 'ok', 'dead', 'stuck' (value = PWM us), 'derated'
        (value = factor 0..1)."""
        if not (0 <= thruster < N_THRUSTERS):
            raise EscFaultError(f"thruster index must be 0..3, got {thruster}")
        try:
            m = EscFault[mode.upper()]
        except KeyError:
            raise EscFaultError(f"fault mode must be ok/dead/stuck/derated, got {mode!r}") from None
        if m is EscFault.STUCK:
            if value is None or not (PWM_MIN_US <= value <= PWM_MAX_US):
                raise EscFaultError(f"stuck fault value must be a PWM in [{PWM_MIN_US:.0f}, "
                                    f"{PWM_MAX_US:.0f}] us, got {value}")
            self.fault_value[boat, thruster] = value
        if m is EscFault.DERATED:
            if value is None or not (0.0 <= value <= 1.0):
                raise EscFaultError(f"derated fault value must be in [0, 1], got {value}")
            self.derate[boat, thruster] = value
        self.fault_mode[boat, thruster] = int(m)

    # ---- stepping -----------------------------------------------------------------
    def _environment_inputs(self, t_s: float) -> None:
        vc = self.environment.current.velocity(t_s)
        vw = self.environment.wind.velocity(t_s)
        self.U[:, WATER_CURRENT] = vc
        self.U[:, WIND] = vw
        if self.wind_gust is not None:
            self.U[:, WIND] += self.wind_gust(t_s)
        self.U[:, DISTURBANCE] = self.disturbance.force(t_s)

    def step(self, command: np.ndarray | None = None, n_substeps: int = 1) -> np.ndarray:
        """Hold `command` ((n, 4) PWM us, or thrust N when ideal) for n_substeps steps.

        The environment is sampled at the start of the call and held over it (it varies on
        time scales of seconds). Returns the per-boat status bits of this call.
        """
        if command is not None:
            self.cmd[:] = np.broadcast_to(command, (self.n, N_THRUSTERS))
        self._environment_inputs(self.t_s)
        status = np.zeros(self.n, dtype=np.int64)
        status |= self.status & (STATUS_CAPSIZED | STATUS_NONFINITE)
        ttab, ctab, rtab, grid = self._tabs
        cap, rint, ncell, socg, ocv = self._bat
        step = plant_batch if self.n >= PARALLEL_MIN_BOATS else plant_serial
        step(self.X, self.U, self.P, self.dt_s, n_substeps, self.ideal, self.cmd,
                    self.thrust_n, self.fault_mode, self.fault_value, self.derate,
                    ttab, ctab, rtab, grid, self._tau_s, self.current_a, self.rpm,
                    self.supply, cap, rint, ncell, socg, ocv, status)
        self._steps += n_substeps
        self.t_s = self._steps * self.dt_s
        self._record_events(status)
        self.status = (self.status & (STATUS_CAPSIZED | STATUS_NONFINITE)) | status
        return status

    def _record_events(self, status: np.ndarray) -> None:
        outside = (status & STATUS_OUTSIDE_FIT) != 0
        for b in np.nonzero(outside != self._outside)[0]:
            kind = "left_fit_box" if outside[b] else "back_in_fit_box"
            z, phi, theta = self.X[b, State.Z], self.X[b, State.PHI], self.X[b, State.THETA]
            detail = (f"z={z:+.3f} m phi={np.degrees(phi):+.1f} deg "
                      f"theta={np.degrees(theta):+.1f} deg (fit: |z|<=0.08 m, |angles|<=5 deg)")
            self.events.append(Event(self.t_s, int(b), kind, detail))
            if outside[b]:
                self.fit_excursions[b] += 1
                # the first excursion is worth a warning; aggressive runs repeat it often
                level = logging.WARNING if self.fit_excursions[b] == 1 else logging.DEBUG
                log.log(level, "boat %d left the hydrostatic fit box at t=%.2f s: %s "
                        "(tangent continuation in use)", b, self.t_s, detail)
        self._outside = outside
        newly = (status & STATUS_CAPSIZED) & ~(self.status & STATUS_CAPSIZED)
        for b in np.nonzero(newly)[0]:
            kind = "nonfinite" if status[b] & STATUS_NONFINITE else "capsized"
            self.events.append(Event(self.t_s, int(b), kind,
                                     f"phi={np.degrees(self.X[b, State.PHI]):+.1f} deg "
                                     f"theta={np.degrees(self.X[b, State.THETA]):+.1f} deg"))
            log.error("boat %d %s at t=%.2f s; its state is frozen", b, kind, self.t_s)

    # ---- truth ---------------------------------------------------------------------
    @property
    def eta(self) -> np.ndarray:
        return self.X[:, ETA]

    @property
    def nu(self) -> np.ndarray:
        return self.X[:, NU]

    @property
    def voltage_v(self) -> np.ndarray:
        return self.supply[:, Supply.VOLTAGE_V]

    @property
    def soc(self) -> np.ndarray:
        return self.supply[:, Supply.SOC]

    @property
    def consumed_ah(self) -> np.ndarray:
        return self.supply[:, Supply.CONSUMED_AH]

    @property
    def capsized(self) -> np.ndarray:
        return (self.status & STATUS_CAPSIZED) != 0

    def inertial_velocity(self) -> np.ndarray:
        """(n, 3) ENU velocity of G and (n,) yaw rate psi_dot, from the kinematics."""
        from sitl.kernel import derivative

        out = np.zeros((self.n, 4))
        dx = np.zeros(N_STATE)
        for b in range(self.n):
            derivative(self.X[b], self.U[b], self.P[b], dx)
            out[b, :3] = dx[POSITION]
            out[b, 3] = dx[State.PSI]
        return out
