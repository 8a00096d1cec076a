"""Telemetry stream rates per ground-station link, as ArduRover keeps them
(docs/ardurover.md#streams, docs/links.md#streams).

Every link (each TCP client, the UDP out, each extra `--out`) has its own
`StreamScheduler`. Its group rates start at that link's `SRn_*` parameters (n =
`SERIAL_TCP`, `SERIAL_UDP_OUT` or `SERIAL_EXTRA_OUT`); REQUEST_DATA_STREAM sets a group
(or all of them) for that link only, and SET_MESSAGE_INTERVAL one message, so a second
ground station that stops its streams leaves the first one's alone. A message outside
every group is off until a SET_MESSAGE_INTERVAL asks for it (HOME_POSITION,
EXTENDED_SYS_STATE, as on ArduPilot); HEARTBEAT is always 1 Hz.

Rates run on the wall clock, not on sim time: a lockstep run at 100x real time must not
flood a ground station 100-fold.
"""

from __future__ import annotations

import os
from collections.abc import Iterable

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.core.params import ParamStore

M = mavlink

#: REQUEST_DATA_STREAM groups and the messages of each, ArduRover's membership
#: (libraries/GCS_MAVLink/GCS_MAVLink_Parameters.cpp) reduced to what this vehicle sends.
GROUPS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_RAW_SENSORS: (M.MAVLINK_MSG_ID_RAW_IMU,),
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (
        M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_MISSION_CURRENT,
        M.MAVLINK_MSG_ID_GPS_RAW_INT, M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT,
        M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT, M.MAVLINK_MSG_ID_FENCE_STATUS),
    M.MAV_DATA_STREAM_RC_CHANNELS: (M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
                                    M.MAVLINK_MSG_ID_RC_CHANNELS),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                 M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_ESC_TELEMETRY_1_TO_4),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_BATTERY_STATUS,
                               M.MAVLINK_MSG_ID_EKF_STATUS_REPORT),
}
#: The SRn_ parameter suffix of each group (ArduRover's names).
GROUP_PARAMS: dict[int, str] = {
    M.MAV_DATA_STREAM_RAW_SENSORS: "RAW_SENS",
    M.MAV_DATA_STREAM_EXTENDED_STATUS: "EXT_STAT",
    M.MAV_DATA_STREAM_RC_CHANNELS: "RC_CHAN",
    M.MAV_DATA_STREAM_POSITION: "POSITION",
    M.MAV_DATA_STREAM_EXTRA1: "EXTRA1",
    M.MAV_DATA_STREAM_EXTRA2: "EXTRA2",
    M.MAV_DATA_STREAM_EXTRA3: "EXTRA3",
}
#: Messages sent at a fixed rate whatever the groups say [Hz].
FIXED_RATES_HZ: dict[int, float] = {M.MAVLINK_MSG_ID_HEARTBEAT: 1.0}
#: ArduRover's default group rate [Hz] (every SRn_ parameter's default).
DEFAULT_GROUP_HZ = 1.0
#: The n of SRn_ for each kind of link.
SERIAL_TCP = 0
SERIAL_UDP_OUT = 1
SERIAL_EXTRA_OUT = 2

_GROUP_OF: dict[int, int] = {m: g for g, msgs in GROUPS.items() for m in msgs}


def group_of(msg_id: int) -> int | None:
    """The REQUEST_DATA_STREAM group of a message (None: in none)."""
    return _GROUP_OF.get(msg_id)


def param_name(serial: int, group: int) -> str:
    return f"SR{serial}_{GROUP_PARAMS[group]}"


def group_rates(params: ParamStore, serial: int) -> dict[int, float]:
    """A new link's starting group rates: its SRn_ parameters [Hz]."""
    return {g: float(params[param_name(serial, g)]) for g in GROUPS}


class StreamScheduler:
    """One link's rates on the wall clock; `due(now)` lists the message ids to send."""

    def __init__(self, group_rates_hz: dict[int, float] | None = None,
                 available: Iterable[int] | None = None) -> None:
        self._group_hz = {g: DEFAULT_GROUP_HZ for g in GROUPS}
        self._group_hz.update(group_rates_hz or {})
        in_groups = set(_GROUP_OF) | set(FIXED_RATES_HZ)
        self.available: frozenset[int] = frozenset(in_groups if available is None
                                                   else set(available) | in_groups)
        self._ids = tuple(sorted(self.available))  # a fixed order for due()
        self._override_s: dict[int, float | None] = {}  # None: stopped by SET_MESSAGE_INTERVAL
        self._next_s: dict[int, float] = {}

    # ------------------------------------------------------------------ rates
    def _default_period_s(self, msg_id: int) -> float | None:
        rate = FIXED_RATES_HZ.get(msg_id)
        if rate is None:
            group = group_of(msg_id)
            rate = self._group_hz[group] if group is not None else 0.0
        return 1.0 / rate if rate > 0 else None

    def period_s(self, msg_id: int) -> float | None:
        """Seconds between two sends, None when the message is not sent."""
        if msg_id in self._override_s:
            return self._override_s[msg_id]
        return self._default_period_s(msg_id) if msg_id in self.available else None

    def rate_hz(self, msg_id: int) -> float:
        p = self.period_s(msg_id)
        return 0.0 if p is None else 1.0 / p

    def interval_us(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL semantics: 0 not available, -1 not sent, else the interval."""
        if msg_id not in self.available:
            return 0
        p = self.period_s(msg_id)
        return -1 if p is None else round(p * 1e6)

    # ------------------------------------------------------------------ requests
    def set_interval(self, msg_id: int, interval_us: float) -> bool:
        """SET_MESSAGE_INTERVAL: -1 stops, 0 back to the group's rate; False: not served."""
        if msg_id not in self.available:
            return False
        if interval_us == 0:
            self._override_s.pop(msg_id, None)
        else:
            self._override_s[msg_id] = None if interval_us < 0 else interval_us * 1e-6
        self._next_s.pop(msg_id, None)
        return True

    def set_data_stream(self, stream_id: int, rate_hz: float, start: bool) -> bool:
        """REQUEST_DATA_STREAM: a group (or MAV_DATA_STREAM_ALL) to a rate, or stopped; a
        group's rate replaces what SET_MESSAGE_INTERVAL set for its messages."""
        if stream_id == M.MAV_DATA_STREAM_ALL:
            groups = list(GROUPS)
        elif stream_id in GROUPS:
            groups = [stream_id]
        else:
            return False
        for g in groups:
            self._group_hz[g] = float(rate_hz) if start and rate_hz > 0 else 0.0
            for msg_id in GROUPS[g]:
                self._override_s.pop(msg_id, None)
                self._next_s.pop(msg_id, None)
        return True

    # ------------------------------------------------------------------ schedule
    def due(self, now_s: float) -> list[int]:
        out = []
        for msg_id in self._ids:
            period = self.period_s(msg_id)
            if period is None:
                continue
            nxt = self._next_s.get(msg_id)
            if nxt is None or now_s >= nxt:
                out.append(msg_id)
                # Keep the phase, but never try to catch up a backlog (a stalled loop).
                base = now_s if nxt is None or now_s - nxt > period else nxt
                self._next_s[msg_id] = base + period
        return out
