"""The GCS failsafe's timing, as Rover's gcs_failsafe_check and failsafe_trigger do it
(docs/failsafes.md#gcs).

Lost: a ground station (SYSID_MYGCS) was seen once and not for FS_GCS_TIMEOUT since;
never before one was seen. Fires: the loss has lasted FS_TIMEOUT more, the vehicle is
not in RTL, and not in HOLD unless FS_OPTIONS bit 0; a loss that starts in HOLD fires
as soon as the mode allows. Cleared: the ground station is heard again ("GCS Failsafe
Cleared", said only if it had fired). Times are wall seconds: heartbeats arrive on the
wall clock, whatever the simulation's speed.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class Change(Enum):
    FIRED = "fired"
    CLEARED = "cleared"


def gcs_lost(last_seen_s: float | None, now_s: float, timeout_s: float) -> bool:
    """Rover's gcs_failsafe_check: never before a GCS was seen; then >= the timeout."""
    return last_seen_s is not None and now_s - last_seen_s >= timeout_s


@dataclass
class FailsafeTrigger:
    """One failsafe condition's state: on since `start_s`, fired or not."""

    on: bool = False
    triggered: bool = False
    start_s: float = 0.0

    def update(self, on: bool, now_s: float, timeout_s: float, may_act: bool) -> Change | None:
        """The condition now; returns FIRED (act now) or CLEARED (say so), else None."""
        if on and not self.on:
            self.start_s = now_s
        self.on = on
        if not on:
            was, self.triggered = self.triggered, False
            return Change.CLEARED if was else None
        if not self.triggered and now_s - self.start_s > timeout_s and may_act:
            self.triggered = True
            return Change.FIRED
        return None
