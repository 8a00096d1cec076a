"""The MAVLink parameter protocol, without sockets (the store is autopilot.core.params).

`handle(msg, now, link)` answers PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET;
a list is streamed, paced so a slow link is not flooded, to the link that asked for it
only, as ArduPilot queues it per channel (`link_chunks`; a request without a link is
paced out through `tick`); `tick` also broadcasts PARAM_VALUE for changes made by other
code, as ArduPilot does, and `take_echoes` gives every other link the PARAM_VALUE of an
accepted PARAM_SET, so a second ground station sees the first one's change without
reading it (docs/links.md#parameters). Integers travel as MAV_PARAM_TYPE_INT32 with
ArduPilot's PARAM_ENCODE_C_CAST convention (the integer's float value, not its bits).
"""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.core.params import ParamRangeError, ParamSpec, ParamStore, ParamValue
from autopilot.mavlink.statustext import statustext_msgs


def mav_param_type(spec: ParamSpec) -> int:
    """MAV_PARAM_TYPE of a parameter on the wire."""
    return mavlink.MAV_PARAM_TYPE_INT32 if spec.type == "int" else mavlink.MAV_PARAM_TYPE_REAL32



def _decode_param_id(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


class ParamProtocol:
    """MAVLink parameter protocol server, without sockets.

    `handle(msg, now)` accepts PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET
    (others return []); `tick(now)` returns the next paced chunk of a list stream and
    PARAM_VALUEs for changes made by other code (the loop, a command), which ArduPilot
    also broadcasts. Every returned message is ready for `mav.send(msg)`.
    """

    MESSAGE_TYPES = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"})

    def __init__(
        self,
        store: ParamStore,
        sysid: int = 1,
        compid: int = 1,
        chunk_size: int = 10,
        chunk_period_s: float = 0.02,
    ):
        if chunk_size < 1 or chunk_period_s < 0:
            raise ValueError("chunk_size must be >= 1 and chunk_period_s >= 0")
        self.store = store
        self.sysid = sysid
        self.compid = compid
        self.chunk_size = chunk_size
        self.chunk_period_s = chunk_period_s
        # the lists being streamed: requesting link (None: no link given) -> (next, due)
        self._lists: dict[object, tuple[int, float]] = {}
        self._answering: str | None = None
        self._changed: list[str] = []
        self._echoes: list[str] = []  # names set by the message being handled
        store.add_listener(self._on_change)

    @property
    def streaming(self) -> bool:
        """True while a PARAM_REQUEST_LIST stream is still being sent."""
        return bool(self._lists)

    def param_value_msg(self, name: str) -> mavlink.MAVLink_param_value_message:
        """PARAM_VALUE for `name` with its current value, count and index."""
        spec = self.store.spec(name)
        return mavlink.MAVLink_param_value_message(
            name.encode("ascii"),
            float(self.store.get(name)),  # C-cast: integers travel as their float value
            mav_param_type(spec),
            self.store.count,
            self.store.index_of(name),
        )

    def _for_us(self, msg: Any) -> bool:
        return msg.target_system in (0, self.sysid) and msg.target_component in (0, self.compid)

    def handle(self, msg: Any, now: float, link: object = None) -> list[Any]:
        """Process one received message from `link` (any key naming the sender's link);
        returns the messages to send it."""
        kind = msg.get_type()
        if kind not in self.MESSAGE_TYPES or not self._for_us(msg):
            return []
        if kind == "PARAM_REQUEST_LIST":
            self._lists[link] = (0, now)
            return self._stream_chunk(link, now)
        if kind == "PARAM_REQUEST_READ":
            return self._handle_read(msg)
        return self._handle_set(msg)

    def take_echoes(self) -> list[Any]:
        """PARAM_VALUE of each PARAM_SET accepted since the last call, for every ground
        station but the setter, which had its answer from `handle` (the caller takes them
        after each message, so it knows the setter)."""
        out = [self.param_value_msg(name) for name in self._echoes]
        self._echoes.clear()
        return out

    def tick(self, now: float) -> list[Any]:
        """For every link: broadcasts of other changes, and the next chunk of a list
        requested without a link."""
        out = [self.param_value_msg(n) for n in self._changed]
        self._changed.clear()
        out.extend(self._stream_chunk(None, now))
        return out

    def link_chunks(self, now: float) -> dict[object, list[Any]]:
        """The next chunk of each link's own list stream, by link."""
        out = {}
        for link in [k for k in self._lists if k is not None]:
            chunk = self._stream_chunk(link, now)
            if chunk:
                out[link] = chunk
        return out

    def _stream_chunk(self, link: object, now: float) -> list[Any]:
        if link not in self._lists or now < self._lists[link][1]:
            return []
        start = self._lists[link][0]
        stop = min(start + self.chunk_size, self.store.count)
        out = [self.param_value_msg(self.store.name_at(i)) for i in range(start, stop)]
        if stop < self.store.count:
            self._lists[link] = (stop, now + self.chunk_period_s)
        else:
            del self._lists[link]
        return out

    def _handle_read(self, msg: Any) -> list[Any]:
        index = int(msg.param_index)
        if index >= 0:
            if index >= self.store.count:
                return statustext_msgs(mavlink.MAV_SEVERITY_WARNING,
                                       f"Param index {index} unknown (count {self.store.count})")
            return [self.param_value_msg(self.store.name_at(index))]
        name = _decode_param_id(msg.param_id)
        if name not in self.store:
            return statustext_msgs(mavlink.MAV_SEVERITY_WARNING, f"Unknown param {name}")
        return [self.param_value_msg(name)]

    def _handle_set(self, msg: Any) -> list[Any]:
        name = _decode_param_id(msg.param_id)
        if name not in self.store:
            return statustext_msgs(mavlink.MAV_SEVERITY_WARNING, f"Unknown param {name}")
        out: list[Any] = []
        self._answering = name
        try:
            self.store.set(name, float(msg.param_value))
        except ParamRangeError:
            spec = self.store.spec(name)
            text = f"{name} {float(msg.param_value):g} refused: range {spec.range_text()}"
            out += statustext_msgs(mavlink.MAV_SEVERITY_WARNING, text)
        else:
            self._echoes.append(name)
        finally:
            self._answering = None
        # Always answered with the current value: the new one, or the old one if refused.
        out.insert(0, self.param_value_msg(name))
        return out

    def _on_change(self, name: str, _old: ParamValue, _new: ParamValue) -> None:
        if name != self._answering and name not in self._changed:
            self._changed.append(name)
