"""ArduRover's failsafe actions (Rover's FailsafeAction, shared by FS_ACTION,
BATT_FS_LOW_ACT, BATT_FS_CRT_ACT and FENCE_ACTION) and the modes each tries in order
(Rover/failsafe.cpp, Rover/fence.cpp; docs/failsafes.md#actions)."""

from __future__ import annotations

from enum import IntEnum

from links.gcs import Mode


class Action(IntEnum):
    NONE = 0
    RTL = 1
    HOLD = 2
    SMART_RTL = 3
    SMART_RTL_HOLD = 4
    TERMINATE = 5
    LOITER_HOLD = 6


#: The modes an action tries, first that can be entered wins (SmartRTL falls through to
#: RTL, RTL to Hold, as Rover's switch statements do).
FALLBACKS: dict[Action, tuple[Mode, ...]] = {
    Action.NONE: (),
    Action.RTL: (Mode.RTL, Mode.HOLD),
    Action.HOLD: (Mode.HOLD,),
    Action.SMART_RTL: (Mode.SMART_RTL, Mode.RTL, Mode.HOLD),
    Action.SMART_RTL_HOLD: (Mode.SMART_RTL, Mode.HOLD),
    Action.TERMINATE: (),
    Action.LOITER_HOLD: (Mode.LOITER, Mode.HOLD),
}


def modes_to_try(action: int) -> tuple[Mode, ...]:
    """The modes `action` tries in order (none for NONE and TERMINATE)."""
    return FALLBACKS[Action(action)]
