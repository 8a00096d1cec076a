"""ESC emulation for the four T200 thrusters (docs/simulator.md; telemetry: docs/links.md).

The thesis assumes ideal, instant thrusters; this project maps each ESC PWM to thrust
through the measured T200 curve at the supply voltage (deadband and saturation come from
the data, see ``sitl.thrust_curve``) and adds a first-order spin-up lag on thrust with an
*assumed* time constant of 0.1 s, discretised exactly:

    T_k+1 = T_k + (T_ss(pwm, V) - T_k) * (1 - exp(-dt / tau))

so the response does not depend on the physics step as long as the inputs are held
constant over it.

Reported current and rpm follow the lagged thrust, not the command: they are the table
values at the operating point whose steady thrust equals the lagged thrust (the inverse
curve at the present voltage, ``pwm_for_thrust``). A propeller still spinning up draws
the current of the speed it has reached; the extra current spent accelerating the rotor
is neglected. This is what real ESC telemetry shows and what lets the autopilot notice a
thruster that draws nothing while commanded.

Faults, settable at any time (ArduPilot-style SIM knobs are mapped onto these by the
caller):
    0 ok       nominal.
    1 dead     thrust, current and rpm 0 whatever is commanded; the lag state is zeroed,
               so the thrust of a windmilling propeller is neglected and a thruster
               brought back spins up from rest.
    2 stuck    the commanded PWM is replaced by a fixed PWM (``fault_value`` [us]).
    3 derated  thrust and current multiplied by ``derate`` (0..1), e.g. a fouled
               propeller or a power-limited ESC; rpm is that of the equivalent healthy
               operating point (not scaled: the data does not say how a fouled
               propeller's speed changes).
A NaN PWM (no valid pulse) is treated as neutral, 1500 us, as the ESC would.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

import numpy as np
from numba import njit

from links.sim import N_THRUSTERS, NEUTRAL_PWM_US
from sitl.thrust_curve import T200Table, grid_bilinear, load_t200_table, pwm_for_thrust

#: Spin-up time constant [s]: *assumed* (docs/simulator.md).
DEFAULT_TAU_S = 0.1


def charge_mah(current_a: np.ndarray, dt_s: float) -> np.ndarray:
    """Charge [mAh] each ESC counts over dt_s [s] at current_a [A]: what its telemetry's
    consumed counter adds (A*s / 3.6 = mAh); the sitl and the offline runner both count
    with it, so their batteries drain alike."""
    return current_a * (dt_s / 3.6)


class EscFault(IntEnum):
    """Fault modes understood by ``esc_substep`` (the integer is what the kernel sees)."""

    OK = 0
    DEAD = 1
    STUCK = 2
    DERATED = 3


_FAULT_OK = int(EscFault.OK)
_FAULT_DEAD = int(EscFault.DEAD)
_FAULT_STUCK = int(EscFault.STUCK)
_FAULT_DERATED = int(EscFault.DERATED)


class EscFaultError(ValueError):
    """A fault request is invalid; the message names the argument at fault."""


@njit(cache=True)
def esc_substep(
    pwm_us: np.ndarray,
    voltage_v: float,
    thrust_state_n: np.ndarray,
    dt_s: float,
    tau_s: float,
    fault_mode: np.ndarray,
    fault_value: np.ndarray,
    derate: np.ndarray,
    thrust_tab: np.ndarray,
    current_tab: np.ndarray,
    rpm_tab: np.ndarray,
    pwm0: float,
    dpwm: float,
    v0: float,
    dv: float,
    current_out_a: np.ndarray,
    rpm_out: np.ndarray,
) -> float:
    """Advance every ESC by dt_s at supply voltage voltage_v; return the total current [A].

    In place: thrust_state_n (lagged thrust [N], the state), current_out_a [A], rpm_out.
    fault_mode holds ``EscFault`` integers; fault_value is the stuck PWM [us] (mode 2);
    derate the factor (mode 3). tau_s <= 0 means an instant thruster (the thesis's ideal).
    The caller feeds the battery's terminal voltage back in on the next step, so sag
    under load lowers the thrust.
    """
    alpha = 1.0 if tau_s <= 0.0 else 1.0 - math.exp(-dt_s / tau_s)
    total_a = 0.0
    for k in range(pwm_us.shape[0]):
        mode = fault_mode[k]
        if mode == _FAULT_DEAD:
            thrust_state_n[k] = 0.0
            current_out_a[k] = 0.0
            rpm_out[k] = 0.0
            continue
        pwm = pwm_us[k]
        if pwm != pwm:
            pwm = NEUTRAL_PWM_US
        if mode == _FAULT_STUCK:
            pwm = fault_value[k]
        scale = derate[k] if mode == _FAULT_DERATED else 1.0

        t_ss = scale * grid_bilinear(thrust_tab, pwm0, dpwm, v0, dv, pwm, voltage_v)
        t = thrust_state_n[k] + (t_ss - thrust_state_n[k]) * alpha
        thrust_state_n[k] = t

        if scale > 0.0:
            pwm_eff = pwm_for_thrust(thrust_tab, pwm0, dpwm, v0, dv, t / scale, voltage_v)
            i_a = scale * grid_bilinear(current_tab, pwm0, dpwm, v0, dv, pwm_eff, voltage_v)
            rpm = grid_bilinear(rpm_tab, pwm0, dpwm, v0, dv, pwm_eff, voltage_v)
        else:
            i_a = 0.0
            rpm = 0.0
        current_out_a[k] = i_a
        rpm_out[k] = rpm
        total_a += i_a
    return total_a


class EscKernelState(NamedTuple):
    """The live arrays of a bank, for a compiled physics loop that calls esc_substep."""

    thrust_state_n: np.ndarray
    fault_mode: np.ndarray
    fault_value: np.ndarray
    derate: np.ndarray
    current_out_a: np.ndarray
    rpm_out: np.ndarray


class T200Bank:
    """The four T200 ESCs of one boat: PWM and supply voltage in, thrust per thruster out.

    Thruster order and sign follow the thesis (1 front-starboard, 2 front-port,
    3 rear-starboard, 4 rear-port; index 0..3 here).
    """

    def __init__(self, tau_s: float = DEFAULT_TAU_S, table: T200Table | None = None) -> None:
        if not (math.isfinite(tau_s) and tau_s >= 0.0):
            raise ValueError(f"tau_s: spin-up time constant must be finite and >= 0, got {tau_s}")
        self._tau_s = float(tau_s)
        self._table = table if table is not None else load_t200_table()
        n = N_THRUSTERS
        self._state = EscKernelState(
            thrust_state_n=np.zeros(n),
            fault_mode=np.full(n, _FAULT_OK, dtype=np.int64),
            fault_value=np.full(n, NEUTRAL_PWM_US),
            derate=np.ones(n),
            current_out_a=np.zeros(n),
            rpm_out=np.zeros(n),
        )
        self._total_current_a = 0.0

    @property
    def tau_s(self) -> float:
        """Spin-up time constant [s]."""
        return self._tau_s

    @property
    def table(self) -> T200Table:
        """The T200 curve this bank uses."""
        return self._table

    @property
    def thrust_n(self) -> np.ndarray:
        """Thrust of each thruster after the last step [N] (copy)."""
        return self._state.thrust_state_n.copy()

    @property
    def current_a(self) -> np.ndarray:
        """Current of each thruster after the last step [A] (copy)."""
        return self._state.current_out_a.copy()

    @property
    def rpm(self) -> np.ndarray:
        """Propeller speed of each thruster after the last step [rpm], unsigned (copy)."""
        return self._state.rpm_out.copy()

    @property
    def total_current_a(self) -> float:
        """Sum of the four thruster currents after the last step [A]."""
        return self._total_current_a

    def kernel_state(self) -> EscKernelState:
        """The bank's live arrays (not copies), to pass to esc_substep from compiled code."""
        return self._state

    def set_fault(self, index: int, mode: str | EscFault, value: float | None = None) -> None:
        """Set the fault of thruster ``index`` (0..3); takes effect from the next step.

        mode 'ok' or 'dead' take no value; 'stuck' takes the stuck PWM [us];
        'derated' takes the factor in [0, 1] applied to thrust and current.
        """
        if isinstance(index, bool) or not isinstance(index, int | np.integer):
            raise EscFaultError(f"index: thruster index must be an int 0..3, got {index!r}")
        if not 0 <= index < N_THRUSTERS:
            raise EscFaultError(f"index: thruster index must be 0..3, got {index}")
        fault = _parse_mode(mode)
        s = self._state
        if fault in (EscFault.OK, EscFault.DEAD):
            if value is not None:
                raise EscFaultError(
                    f"value: fault mode {fault.name.lower()!r} takes no value, got {value!r}"
                )
            number = math.nan
        else:
            number = _finite_or_nan(value)
            if not math.isfinite(number):
                raise EscFaultError(
                    f"value: fault mode {fault.name.lower()!r} needs a finite number, got {value!r}"
                )
            if fault == EscFault.DERATED and not 0.0 <= number <= 1.0:
                raise EscFaultError(f"value: derate factor must be in [0, 1], got {value}")
        s.fault_mode[index] = int(fault)
        s.fault_value[index] = number if fault == EscFault.STUCK else NEUTRAL_PWM_US
        s.derate[index] = number if fault == EscFault.DERATED else 1.0

    def fault(self, index: int) -> tuple[str, float | None]:
        """(mode name, value) of thruster ``index``; value is None for 'ok' and 'dead'."""
        mode = EscFault(int(self._state.fault_mode[index]))
        if mode == EscFault.STUCK:
            return "stuck", float(self._state.fault_value[index])
        if mode == EscFault.DERATED:
            return "derated", float(self._state.derate[index])
        return mode.name.lower(), None

    def clear_faults(self) -> None:
        """Every thruster back to 'ok'."""
        for k in range(N_THRUSTERS):
            self.set_fault(k, "ok")

    def reset(self) -> None:
        """Thrusters at rest (faults are kept)."""
        self._state.thrust_state_n[:] = 0.0
        self._state.current_out_a[:] = 0.0
        self._state.rpm_out[:] = 0.0
        self._total_current_a = 0.0

    def step(self, pwm_us: np.ndarray, voltage_v: float, dt_s: float) -> np.ndarray:
        """Advance the four ESCs by dt_s [s] with PWM [us] at supply voltage [V].

        Returns the thrust of each thruster [N] (copy). NaN PWM means neutral.
        """
        pwm = np.asarray(pwm_us, dtype=np.float64)
        if pwm.shape != (N_THRUSTERS,):
            raise ValueError(f"pwm_us: expected {N_THRUSTERS} values, got shape {pwm.shape}")
        if not (math.isfinite(voltage_v) and voltage_v > 0.0):
            raise ValueError(f"voltage_v: supply voltage must be finite and > 0, got {voltage_v}")
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s: time step must be finite and > 0, got {dt_s}")
        t = self._table
        s = self._state
        self._total_current_a = esc_substep(
            np.ascontiguousarray(pwm),
            float(voltage_v),
            s.thrust_state_n,
            float(dt_s),
            self._tau_s,
            s.fault_mode,
            s.fault_value,
            s.derate,
            t.thrust_n,
            t.current_a,
            t.rpm,
            t.pwm0_us,
            t.dpwm_us,
            t.v0_v,
            t.dv_v,
            s.current_out_a,
            s.rpm_out,
        )
        return s.thrust_state_n.copy()


def _finite_or_nan(value: object) -> float:
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.nan


def _parse_mode(mode: str | EscFault) -> EscFault:
    if isinstance(mode, EscFault):
        return mode
    names = [m.name.lower() for m in EscFault]
    if not isinstance(mode, str) or mode.lower() not in names:
        raise EscFaultError(f"mode: fault mode must be one of {names}, got {mode!r}")
    return EscFault[mode.upper()]
