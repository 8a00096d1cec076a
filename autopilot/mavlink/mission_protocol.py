"""MAVLink mission protocol server (mission, fence, rally), without sockets.

https://mavlink.io/en/services/mission.html, with ArduPilot's conventions (docs/links.md
"GCS-facing vehicle"). `MissionProtocol.handle(msg, now)` takes a received pymavlink
message and a monotonic wall time (s) and returns the messages to send;
`tick(now)` drives the timeouts and retries. The owner sends every returned message on
its GCS link(s) and calls `tick` at least every ~50 ms.

Upload: MISSION_COUNT -> MISSION_REQUEST_INT(0) -> MISSION_ITEM_INT(0) -> ... -> MISSION_ACK.
A client answering with the legacy MISSION_ITEM gets legacy MISSION_REQUESTs from then on.
Requests are addressed to the uploading client's sysid/compid; every ACK echoes
mission_type. No reply within 1.5 s (first item) or 250 ms (later items) re-sends the
request, up to 5 retries, then MAV_MISSION_OPERATION_CANCELLED. A duplicate of an item
already received (a re-request crossing the client's answer) is ignored; an item ahead
of the one requested ends the transfer with MAV_MISSION_INVALID_SEQUENCE. Any error ends
the transfer with its MAV_MISSION_RESULT (plus a STATUSTEXT saying why) and leaves the
stored list untouched: items are collected aside and committed by `MissionStore.replace`
only when the last one arrived and the whole list validated.

Download: MISSION_REQUEST_LIST -> MISSION_COUNT; MISSION_REQUEST_INT / MISSION_REQUEST
-> MISSION_ITEM_INT / MISSION_ITEM exactly as stored (mission item 0 = current home).
The list is snapshotted at REQUEST_LIST so an upload committed meanwhile by another
client cannot mix two missions in one download.

One upload at a time: MISSION_COUNT from a second client during an upload gets
MAV_MISSION_DENIED; the same client sending MISSION_COUNT again restarts its upload.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.mavlink.mission_store import (
    MISSION,
    MISSION_TYPES,
    MissionItem,
    MissionItemError,
    MissionStore,
    mission_result_name,
    validate_item,
)
from autopilot.mavlink.statustext import statustext_msgs

M = mavlink
UINT16_MAX = 65535
Address = tuple[int, int]  # (sysid, compid)






@dataclass
class _Upload:
    partner: Address
    mission_type: int
    count: int
    request_time_s: float
    items: list[MissionItem] = field(default_factory=list)
    legacy: bool = False
    retries: int = 0


@dataclass
class _Download:
    items: tuple[MissionItem, ...]
    last_activity_s: float


@dataclass
class _FinishedUpload:
    partner: Address
    mission_type: int
    count: int
    result: int
    time_s: float


class MissionProtocol:
    """Socket-free mission transfer state machine over a `MissionStore`.

    Progress hooks for the owner (executor / telemetry):
    - `mission_current_msg(mission_state)` builds MISSION_CURRENT for the stream;
    - `item_reached_msgs(seq)` gives MISSION_ITEM_REACHED for navigation items only;
    - `set_current(seq)` / `do_set_mission_current(param1, param2)` apply a change of
      the current item (the store's current listeners tell the executor);
    - `add_reset_listener(cb)` is called when DO_SET_MISSION_CURRENT asks for a
      mission reset (param2 = 1: jump counters and mission state restart).
    """

    MESSAGE_TYPES = frozenset(
        {
            "MISSION_COUNT",
            "MISSION_ITEM_INT",
            "MISSION_ITEM",
            "MISSION_REQUEST_LIST",
            "MISSION_REQUEST_INT",
            "MISSION_REQUEST",
            "MISSION_ACK",
            "MISSION_CLEAR_ALL",
            "MISSION_SET_CURRENT",
        }
    )

    def __init__(
        self,
        store: MissionStore,
        sysid: int = 1,
        compid: int = 1,
        first_timeout_s: float = 1.5,
        item_timeout_s: float = 0.25,
        max_retries: int = 5,
        download_idle_s: float = 5.0,
        ack_memory_s: float = 3.0,
    ):
        self.store = store
        self.sysid = sysid
        self.compid = compid
        self.first_timeout_s = first_timeout_s
        self.item_timeout_s = item_timeout_s
        self.max_retries = max_retries
        self.download_idle_s = download_idle_s
        self.ack_memory_s = ack_memory_s
        self._upload: _Upload | None = None
        self._downloads: dict[tuple[Address, int], _Download] = {}
        self._finished: _FinishedUpload | None = None
        self._reset_listeners: list[Callable[[], None]] = []

    # --- state for the owner ------------------------------------------------------
    @property
    def busy(self) -> bool:
        """True while an upload is in progress."""
        return self._upload is not None

    @property
    def upload_partner(self) -> Address | None:
        return self._upload.partner if self._upload else None

    def add_reset_listener(self, cb: Callable[[], None]) -> None:
        self._reset_listeners.append(cb)

    # --- entry points -------------------------------------------------------------
    def handle(self, msg: Any, now: float) -> list[Any]:
        """Process one received message; returns the messages to send."""
        kind = msg.get_type()
        if kind not in self.MESSAGE_TYPES:
            return []
        if msg.target_system not in (0, self.sysid) or msg.target_component not in (
            0,
            self.compid,
        ):
            return []
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = int(getattr(msg, "mission_type", MISSION))
        if kind == "MISSION_COUNT":
            return self._on_count(src, mission_type, int(msg.count), now)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._on_item(src, mission_type, msg, now)
        if kind == "MISSION_REQUEST_LIST":
            return self._on_request_list(src, mission_type, now)
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._on_request(src, mission_type, int(msg.seq), kind == "MISSION_REQUEST", now)
        if kind == "MISSION_ACK":
            return self._on_ack(src, mission_type)
        if kind == "MISSION_CLEAR_ALL":
            return self._on_clear(src, mission_type)
        return self.set_current(int(msg.seq))[1]  # MISSION_SET_CURRENT

    def tick(self, now: float) -> list[Any]:
        """Re-send overdue requests; cancel an upload after `max_retries`."""
        for key, dl in list(self._downloads.items()):
            if now - dl.last_activity_s > self.download_idle_s:
                del self._downloads[key]
        up = self._upload
        if up is None:
            return []
        timeout = self.first_timeout_s if not up.items else self.item_timeout_s
        if now - up.request_time_s < timeout:
            return []
        if up.retries >= self.max_retries:
            return self._finish(
                M.MAV_MISSION_OPERATION_CANCELLED,
                f"item {len(up.items)} not received",
                now,
            )
        up.retries += 1
        up.request_time_s = now
        return [self._request_msg(up)]

    # --- upload -------------------------------------------------------------------
    def _ack(self, dest: Address, result: int, mission_type: int) -> Any:
        return M.MAVLink_mission_ack_message(dest[0], dest[1], result, mission_type)

    def _refusal(self, dest: Address, result: int, mission_type: int, why: str) -> list[Any]:
        text = f"Mission {mission_result_name(result)}: {why}"
        return [self._ack(dest, result, mission_type),
                *statustext_msgs(M.MAV_SEVERITY_WARNING, text)]

    def _request_msg(self, up: _Upload) -> Any:
        cls = M.MAVLink_mission_request_message if up.legacy else (
            M.MAVLink_mission_request_int_message
        )
        return cls(up.partner[0], up.partner[1], len(up.items), up.mission_type)

    def _on_count(self, src: Address, mission_type: int, count: int, now: float) -> list[Any]:
        if mission_type not in MISSION_TYPES:
            return self._refusal(src, M.MAV_MISSION_UNSUPPORTED, mission_type,
                                 f"type {mission_type}")
        if self._upload is not None and self._upload.partner != src:
            return self._refusal(src, M.MAV_MISSION_DENIED, mission_type,
                                 f"busy with upload from {self._upload.partner[0]}")
        self._upload = None  # the same client starting again abandons its old upload
        if count == 0:
            self.store.clear(mission_type)
            return [self._ack(src, M.MAV_MISSION_ACCEPTED, mission_type)]
        capacity = self.store.max_items(mission_type)
        if count > capacity:
            return self._refusal(src, M.MAV_MISSION_NO_SPACE, mission_type,
                                 f"{count} items, max {capacity}")
        self._upload = _Upload(partner=src, mission_type=mission_type, count=count,
                               request_time_s=now)
        return [self._request_msg(self._upload)]

    def _on_item(self, src: Address, mission_type: int, msg: Any, now: float) -> list[Any]:
        up = self._upload
        seq = int(msg.seq)
        if up is None or up.partner != src or up.mission_type != mission_type:
            done = self._finished
            if (
                done is not None
                and done.partner == src
                and done.mission_type == mission_type
                and seq == done.count - 1
                and now - done.time_s <= self.ack_memory_s
            ):
                # The client re-sent its last item because our ACK was lost: re-ACK.
                return [self._ack(src, done.result, mission_type)]
            if up is not None and up.partner != src:
                return [self._ack(src, M.MAV_MISSION_DENIED, mission_type)]
            return []
        if msg.get_type() == "MISSION_ITEM":
            up.legacy = True
        if seq < len(up.items):
            return []  # duplicate of an item we already have: keep waiting
        if seq > len(up.items):
            return self._finish(M.MAV_MISSION_INVALID_SEQUENCE,
                                f"got item {seq}, expected {len(up.items)}", now)
        try:
            item = MissionItem.from_message(msg)
            validate_item(item, mission_type)
        except MissionItemError as exc:
            return self._finish(exc.result, str(exc), now)
        up.items.append(item)
        up.retries = 0
        up.request_time_s = now
        if len(up.items) < up.count:
            return [self._request_msg(up)]
        try:
            self.store.replace(mission_type, up.items)
        except MissionItemError as exc:
            return self._finish(exc.result, str(exc), now)
        return self._finish(M.MAV_MISSION_ACCEPTED, "", now)

    def _finish(self, result: int, why: str, now: float) -> list[Any]:
        up = self._upload
        assert up is not None
        self._upload = None
        self._finished = _FinishedUpload(up.partner, up.mission_type, up.count, result, now)
        if result == M.MAV_MISSION_ACCEPTED:
            return [self._ack(up.partner, result, up.mission_type)]
        return self._refusal(up.partner, result, up.mission_type, why)

    def _on_ack(self, src: Address, mission_type: int) -> list[Any]:
        up = self._upload
        if up is not None and up.partner == src and up.mission_type == mission_type:
            self._upload = None  # the client cancelled its upload; nothing is committed
        self._downloads.pop((src, mission_type), None)
        return []

    def _on_clear(self, src: Address, mission_type: int) -> list[Any]:
        if mission_type not in (*MISSION_TYPES, M.MAV_MISSION_TYPE_ALL):
            return self._refusal(src, M.MAV_MISSION_UNSUPPORTED, mission_type,
                                 f"type {mission_type}")
        if self._upload is not None and self._upload.partner == src:
            self._upload = None
        self.store.clear(mission_type)
        return [self._ack(src, M.MAV_MISSION_ACCEPTED, mission_type)]

    # --- download -----------------------------------------------------------------
    def _on_request_list(self, src: Address, mission_type: int, now: float) -> list[Any]:
        if mission_type not in MISSION_TYPES:
            return self._refusal(src, M.MAV_MISSION_UNSUPPORTED, mission_type,
                                 f"type {mission_type}")
        items = self.store.download_items(mission_type)
        self._downloads[(src, mission_type)] = _Download(items, now)
        return [M.MAVLink_mission_count_message(src[0], src[1], len(items), mission_type)]

    def _on_request(
        self, src: Address, mission_type: int, seq: int, legacy: bool, now: float
    ) -> list[Any]:
        if mission_type not in MISSION_TYPES:
            return self._refusal(src, M.MAV_MISSION_UNSUPPORTED, mission_type,
                                 f"type {mission_type}")
        dl = self._downloads.get((src, mission_type))
        if dl is not None:
            dl.last_activity_s = now
            items = dl.items
        else:
            items = self.store.download_items(mission_type)
        if not 0 <= seq < len(items):
            return self._refusal(src, M.MAV_MISSION_INVALID_SEQUENCE, mission_type,
                                 f"no item {seq} (count {len(items)})")
        item = items[seq]
        if legacy:
            return [item.to_message_float(src[0], src[1])]
        return [item.to_message_int(src[0], src[1])]

    # --- progress / current item ------------------------------------------------
    def mission_current_msg(self, mission_state: int | None = None, mission_mode: int = 0) -> Any:
        """MISSION_CURRENT: seq, total (items excluding home; UINT16_MAX if none) and
        mission_state (default: NO_MISSION or NOT_STARTED; the executor passes
        ACTIVE / PAUSED / COMPLETE)."""
        n = len(self.store.items(MISSION))
        total = n - 1 if n > 1 else UINT16_MAX
        if mission_state is None:
            mission_state = (
                M.MISSION_STATE_NOT_STARTED if n > 1 else M.MISSION_STATE_NO_MISSION
            )
        return M.MAVLink_mission_current_message(
            self.store.current_seq, total, mission_state, mission_mode
        )

    def item_reached_msgs(self, seq: int) -> list[Any]:
        """MISSION_ITEM_REACHED for `seq` if it is a navigation item (ArduPilot)."""
        items = self.store.items(MISSION)
        if 0 <= seq < len(items) and items[seq].is_nav:
            return [M.MAVLink_mission_item_reached_message(seq)]
        return []

    def set_current(self, seq: int) -> tuple[bool, list[Any]]:
        """Apply a GCS request for a new current item; returns (accepted, messages):
        MISSION_CURRENT either way (as ArduPilot answers), plus STATUSTEXT on refusal."""
        ok = self.store.set_current(seq)
        out = [self.mission_current_msg()]
        if not ok:
            n = len(self.store.items(MISSION))
            out.extend(statustext_msgs(M.MAV_SEVERITY_WARNING,
                                   f"Mission seq {seq} invalid (items 1..{n - 1})"))
        return ok, out

    def do_set_mission_current(self, param1: float, param2: float = 0.0) -> tuple[int, list[Any]]:
        """MAV_CMD_DO_SET_MISSION_CURRENT (224): param1 = seq (-1: keep current),
        param2 = 1 to reset the mission. Returns (MAV_RESULT, messages); the owner
        sends the single COMMAND_ACK with that result."""
        if not math.isfinite(param1):
            return M.MAV_RESULT_DENIED, [self.mission_current_msg()]
        seq = int(param1)
        if seq == -1:
            ok, out = True, [self.mission_current_msg()]
        else:
            ok, out = self.set_current(seq)
        if not ok:
            return M.MAV_RESULT_DENIED, out
        if param2 == 1.0:
            for cb in list(self._reset_listeners):
                cb()
        return M.MAV_RESULT_ACCEPTED, out
