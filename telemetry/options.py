"""Telemetry command-line options, shared by roboboat-sitl and roboboat-autopilot
(docs/telemetry.md#options), validated into a `TelemetryOptions` before anything opens.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from pathlib import Path

from links import telemetry as keys


class TelemetryOptionError(ValueError):
    """A telemetry option is malformed; the message names the option."""


@dataclass(frozen=True)
class TelemetryOptions:
    """Where a program's Zenoh session listens and connects, and at what rates it
    publishes. Empty listen and connect with no config file: the program's defaults."""

    enabled: bool = True
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    config_file: str | None = None
    rates_hz: dict[str, float] = field(default_factory=dict)  # topic -> Hz (sim time)


def add_options(ap: argparse.ArgumentParser, program: str) -> None:
    """--no-telemetry, --telemetry-listen/-connect/-config, --telemetry-rate."""
    names = ", ".join(t.name for t in keys.topics_of(program) if t.periodic)
    a = ap.add_argument
    a("--no-telemetry", action="store_true", help="publish no Zenoh telemetry")
    a("--telemetry-listen", action="append", default=[], metavar="ENDPOINT",
      help="Zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable; default: "
           + ("tcp/127.0.0.1:7447 + 10 N" if program == keys.SITL else "none") + ")")
    a("--telemetry-connect", action="append", default=[], metavar="ENDPOINT",
      help="Zenoh endpoint to connect to, e.g. a router (repeatable; default: "
           + ("none" if program == keys.SITL else "tcp/127.0.0.1:7447 + 10 N, the sitl")
           + ")")
    a("--telemetry-config", default=None, metavar="FILE",
      help="Zenoh JSON5 config file (its endpoints and scouting win over the defaults)")
    a("--telemetry-rate", action="append", default=[], metavar="TOPIC=HZ",
      help=f"publish rate of a topic [Hz sim time], repeatable; topics: {names}")


def check_endpoints(option: str, endpoints: list[str]) -> None:
    """TelemetryOptionError naming `option` for anything not shaped PROTO/HOST:PORT (Zenoh's
    own error is a JSON5 parse trace)."""
    for ep in endpoints:
        proto, sep, addr = ep.partition("/")
        if not sep or not proto or ":" not in addr:
            raise TelemetryOptionError(f"{option} {ep!r}: expected a Zenoh endpoint such as "
                                       "tcp/127.0.0.1:7447")


def check_config_file(option: str, path: str | None) -> None:
    """TelemetryOptionError naming the option and the file when it is not there."""
    if path is not None and not Path(path).is_file():
        raise TelemetryOptionError(f"{option} {path}: no such file")


def options_from_args(ns: argparse.Namespace, program: str) -> TelemetryOptions:
    """Validate; TelemetryOptionError names the option at fault."""
    rates: dict[str, float] = {}
    periodic = {t.name: t for t in keys.topics_of(program) if t.periodic}
    for text in ns.telemetry_rate:
        name, sep, hz_text = text.partition("=")
        if not sep or name not in periodic:
            raise TelemetryOptionError(
                f"--telemetry-rate {text!r}: expected TOPIC=HZ with TOPIC one of "
                f"{', '.join(periodic)}")
        try:
            hz = float(hz_text)
        except ValueError:
            raise TelemetryOptionError(f"--telemetry-rate {text!r}: HZ must be a number") \
                from None
        if not (math.isfinite(hz) and 0.0 < hz <= 1000.0):
            raise TelemetryOptionError(f"--telemetry-rate {text!r}: HZ must be in (0, 1000]")
        rates[name] = hz
    check_endpoints("--telemetry-listen", ns.telemetry_listen)
    check_endpoints("--telemetry-connect", ns.telemetry_connect)
    check_config_file("--telemetry-config", ns.telemetry_config)
    return TelemetryOptions(not ns.no_telemetry, tuple(ns.telemetry_listen),
                            tuple(ns.telemetry_connect), ns.telemetry_config, rates)
