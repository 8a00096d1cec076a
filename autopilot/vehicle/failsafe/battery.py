"""Battery low and critical, as ArduPilot's AP_BattMonitor_Backend::update_failsafes
decides them (docs/failsafes.md#battery).

Voltage: below BATT_LOW_VOLT (BATT_CRT_VOLT) continuously for more than BATT_LOW_TIMER
(0: never). Capacity: BATT_CAPACITY minus the consumed charge below BATT_LOW_MAH
(BATT_CRT_MAH), at once, once a current has been measured. A threshold of 0 is off.
Critical beats low. The level only rises (ArduPilot latches it until a reboot); it is
checked only while armed (the caller's business). Times are sim seconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class Level(IntEnum):
    NONE = 0
    LOW = 1
    CRITICAL = 2


@dataclass(frozen=True, slots=True)
class BatteryLimits:
    """The BATT_* thresholds (V, mAh, s) and actions (failsafe.actions.Action)."""

    capacity_mah: float
    low_volt_v: float
    crt_volt_v: float
    low_mah: float
    crt_mah: float
    low_timer_s: float
    low_action: int
    crt_action: int


class BatteryFailsafe:
    """The latched level and the voltage timers."""

    def __init__(self) -> None:
        self.level = Level.NONE
        self._below_s: dict[Level, float | None] = {Level.LOW: None, Level.CRITICAL: None}

    def _voltage_held(self, level: Level, below: bool, t_s: float, timer_s: float) -> bool:
        if not below:
            self._below_s[level] = None
            return False
        if self._below_s[level] is None:
            self._below_s[level] = t_s
            return False
        return timer_s > 0.0 and t_s - self._below_s[level] > timer_s

    def level_now(self, lim: BatteryLimits, voltage_v: float, consumed_mah: float,
                  has_current: bool, t_s: float) -> Level:
        """The level the pack is at now (timers advance)."""
        remaining = lim.capacity_mah - consumed_mah
        crt_v = self._voltage_held(Level.CRITICAL, voltage_v > 0.0 and lim.crt_volt_v > 0.0
                                   and voltage_v < lim.crt_volt_v, t_s, lim.low_timer_s)
        low_v = self._voltage_held(Level.LOW, voltage_v > 0.0 and lim.low_volt_v > 0.0
                                   and voltage_v < lim.low_volt_v, t_s, lim.low_timer_s)
        if crt_v or (has_current and lim.crt_mah > 0.0 and remaining < lim.crt_mah):
            return Level.CRITICAL
        if low_v or (has_current and lim.low_mah > 0.0 and remaining < lim.low_mah):
            return Level.LOW
        return Level.NONE

    def update(self, lim: BatteryLimits, voltage_v: float, consumed_mah: float,
               has_current: bool, t_s: float) -> Level | None:
        """The new level when it rose (the failsafe fires), else None."""
        now = self.level_now(lim, voltage_v, consumed_mah, has_current, t_s)
        if now <= self.level:
            return None
        self.level = now
        return now
