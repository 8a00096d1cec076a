"""Publish samples of the key space (links/telemetry.py) without ever blocking the loop
(docs/telemetry.md#encoding).

Each periodic topic is decimated on simulation time, on a grid of whole microseconds
from t = 0, so a rate is exact over any run and a sample's t_s never goes back; every
put uses CongestionControl.DROP: with nobody listening nothing is sent, with a slow
subscriber samples are dropped in Zenoh's bounded queues, never queued without bound.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable

import zenoh

from links import telemetry as keys


def _finite(v: object) -> object:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, list | tuple):
        return [_finite(x) for x in v]
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    return v


#: One encoder for every sample (json.dumps with options builds a new one per call).
_ENCODER = json.JSONEncoder(allow_nan=False, separators=(",", ":"))


def encode(sample: dict) -> bytes:
    """One JSON object; non-finite numbers become null (JSON has no NaN)."""
    try:
        return _ENCODER.encode(sample).encode()
    except ValueError:
        return _ENCODER.encode(_finite(sample)).encode()


class Publisher:
    """The topics of one program of one boat. `due(topic, t_us)` says whether a
    periodic topic takes a sample now; `put(topic, sample)` sends it."""

    def __init__(self, session: zenoh.Session, sysid: int, program: str,
                 rates_hz: dict[str, float] | None = None) -> None:
        self.session = session
        self.sysid = sysid
        self.program = program
        rates = rates_hz or {}
        self._pub: dict[str, zenoh.Publisher] = {}
        self._period_us: dict[str, int] = {}
        self._next_us: dict[str, int] = {}
        self._queryables: list[zenoh.Queryable] = []
        for t in keys.topics_of(program):
            if t.rate_hz is None:
                continue
            self._pub[t.name] = session.declare_publisher(
                keys.key(sysid, program, t.name), encoding=zenoh.Encoding.APPLICATION_JSON,
                congestion_control=zenoh.CongestionControl.DROP)
            if t.periodic:
                self._period_us[t.name] = max(1, round(1e6 / rates.get(t.name, t.rate_hz)))
                self._next_us[t.name] = 0

    def due(self, topic: str, t_us: int) -> bool:
        """Periodic topic: True once per period of sim time (the first at t >= 0)."""
        if t_us < self._next_us[topic]:
            return False
        p = self._period_us[topic]
        self._next_us[topic] = (t_us // p + 1) * p
        return True

    def put(self, topic: str, sample: dict) -> None:
        try:
            self._pub[topic].put(encode(sample))
        except zenoh.ZError:
            pass  # a closing session: telemetry never stops the loop

    def answer(self, topic: str, sample: Callable[[], dict]) -> None:
        """A query topic (static data): answer every `get` with sample()."""
        k = keys.key(self.sysid, self.program, topic)

        def reply(query: zenoh.Query) -> None:
            query.reply(k, encode(sample()), encoding=zenoh.Encoding.APPLICATION_JSON)

        self._queryables.append(self.session.declare_queryable(k, reply))

    def close(self) -> None:
        """Undeclare and close the session (flushes what is queued)."""
        try:
            for q in self._queryables:
                q.undeclare()
            for p in self._pub.values():
                p.undeclare()
            self.session.close()
        except zenoh.ZError:
            pass
