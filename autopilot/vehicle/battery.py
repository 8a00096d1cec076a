"""What the autopilot knows about its pack: a battery monitor fed by ESC telemetry.

This is ArduPilot's ESC battery monitor (`BATT_MONITOR` = 9, docs/ardurover.md#battery-
failsafe): the pack voltage is the mean of the ESCs' voltages, the current the sum of
their currents and the consumed charge the sum of their own mAh counters. The remaining
capacity is `BATT_CAPACITY` minus that charge, in percent of `BATT_CAPACITY`, truncated to
a whole percent as ArduPilot does; it is unknown (None) for a capacity of 10 mAh or less
and until a current has been measured at all. The consumed energy is integrated from
V x I over the ESC samples' own time stamps (sim time), so a lockstep run is repeatable.

Parameters are read at every call: a new `BATT_CAPACITY` applies at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autopilot.core.messages import EscSample
from autopilot.core.params import ParamStore

#: BATT_MONITOR values this vehicle has (ArduPilot's numbers).
BATT_MONITOR_DISABLED = 0
BATT_MONITOR_ESC = 9
#: A capacity at or below this gives no remaining percentage (ArduPilot's rule) [mAh].
MIN_CAPACITY_MAH = 10
_S_PER_H = 3600.0


@dataclass(frozen=True, slots=True)
class BatteryState:
    """The pack as the monitor sees it now."""

    voltage_v: float
    current_a: float
    consumed_mah: float
    consumed_wh: float
    remaining_pct: int | None  # None: unknown
    temperature_degc: float


class BatteryMonitor:
    """Pack state from ESC telemetry; `update` per ESC sample, `state()` when asked."""

    def __init__(self, params: ParamStore) -> None:
        self.params = params
        self._esc: EscSample | None = None
        self._t_usec: int | None = None
        self._energy_wh = 0.0
        self._have_current = False

    @property
    def enabled(self) -> bool:
        return int(self.params["BATT_MONITOR"]) != BATT_MONITOR_DISABLED

    @property
    def has_current(self) -> bool:
        """A current has been measured (ArduPilot's capacity failsafes need one)."""
        return self._have_current

    def update(self, esc: EscSample, time_usec: int) -> None:
        """One ESC sample measured up to `time_usec` (sim time)."""
        power_w = esc.voltage_v * float(np.sum(esc.current_a))
        if self._t_usec is not None and time_usec > self._t_usec:
            self._energy_wh += power_w * (time_usec - self._t_usec) * 1e-6 / _S_PER_H
        self._t_usec = time_usec
        self._have_current = self._have_current or float(np.sum(esc.current_a)) > 0.0
        self._esc = esc

    def remaining_pct(self, consumed_mah: float) -> int | None:
        """Percent of BATT_CAPACITY left after `consumed_mah`, or None when unknown."""
        capacity = float(self.params["BATT_CAPACITY"])
        if capacity <= MIN_CAPACITY_MAH or not self._have_current:
            return None
        return int(min(max(100.0 * (capacity - consumed_mah) / capacity, 0.0), 100.0))

    def state(self) -> BatteryState | None:
        """None while disabled (BATT_MONITOR = 0) or before the first ESC sample."""
        esc = self._esc
        if esc is None or not self.enabled:
            return None
        consumed = float(np.sum(esc.consumed_mah))
        return BatteryState(esc.voltage_v, float(np.sum(esc.current_a)), consumed,
                            self._energy_wh, self.remaining_pct(consumed),
                            float(np.mean(esc.temperature_degc)))
