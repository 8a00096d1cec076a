"""What the vehicle tells the outside world, as data (the MAVLink services encode it).

Events are queued by the vehicle and drained by its owner once per loop turn: the
autopilot process turns them into STATUSTEXT, HEARTBEAT, MISSION_ITEM_REACHED, ...;
the offline runner records them. Nobody parses event text to learn what happened.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar


@dataclass(frozen=True, slots=True)
class StatusText:
    """A message for the operator; severity is MAV_SEVERITY (links.gcs.Severity)."""

    t_s: float
    severity: int
    text: str


@dataclass(frozen=True, slots=True)
class StateChanged:
    """Mode or arming changed (ground stations expect a HEARTBEAT at once); reason is
    the mode change's (autopilot.vehicle.modes.ModeReason: operator, mission end,
    failsafe, reboot)."""

    t_s: float
    mode: int
    armed: bool
    reason: int = 0


@dataclass(frozen=True, slots=True)
class ItemReached:
    """A navigation item of the running plan was reached (missed: outside its radius)."""

    t_s: float
    seq: int
    missed: bool


@dataclass(frozen=True, slots=True)
class PlanProgressed:
    """The running plan's current item or completion changed."""

    t_s: float
    current_seq: int
    complete: bool


@dataclass(frozen=True, slots=True)
class HomeSet:
    """Home was set (geodetic: deg, deg, m)."""

    t_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True, slots=True)
class ThrusterFailed:
    """The ESC monitor found thruster `thruster` (1..4) dead: commanded, drawing nothing."""

    t_s: float
    thruster: int
    pwm_us: float
    current_a: float


@dataclass(frozen=True, slots=True)
class FailsafeChanged:
    """A failsafe fired (active) or its cause cleared (docs/failsafes.md). type: "gcs",
    "battery_low", "battery_critical", "fence", "sim_link" or "thrusters"; action: what
    the vehicle did ("RTL", "HOLD", "SMART_RTL", "LOITER", "disarm", "continue",
    "report", "none"); mode: the mode after it (links.gcs.Mode)."""

    #: The kind both runners log it under (events.jsonl, events.json).
    KIND: ClassVar[str] = "failsafe"

    t_s: float
    type: str
    active: bool
    action: str
    mode: int


Event = (StatusText | StateChanged | ItemReached | PlanProgressed | HomeSet | ThrusterFailed
         | FailsafeChanged)
