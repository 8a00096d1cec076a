"""Open the Zenoh session a program publishes through (docs/telemetry.md#reach).

Without options: peer mode, multicast scouting off (works offline and in CI); the sitl
of instance N listens on tcp/127.0.0.1:7447 + 10 N and the autopilot connects to it,
so one subscriber connecting there receives both. A failure to open (a busy port, a bad
config file) is reported and telemetry is off: it never stops a run.
"""

from __future__ import annotations

import json
import logging

import zenoh

from links import telemetry as keys
from telemetry.options import TelemetryOptions

log = logging.getLogger("roboboat.telemetry")
#: Reconnect quickly to a peer that is not up yet (the two programs start in any order).
_RETRY = {"period_init_ms": 200, "period_max_ms": 1000, "period_increase_factor": 2}


def build_config(opt: TelemetryOptions, program: str, instance: int) -> zenoh.Config:
    """The session's config: the file if given, the defaults otherwise, endpoints given
    on the command line always winning."""
    if opt.config_file is not None:
        cfg = zenoh.Config.from_file(opt.config_file)
    else:
        cfg = zenoh.Config()
        cfg.insert_json5("mode", '"peer"')
        cfg.insert_json5("scouting/multicast/enabled", "false")
        cfg.insert_json5("connect/retry", json.dumps(_RETRY))
        # do not wait at open for a peer that is not up yet (0.5 s by default): the
        # connection is retried in the background
        cfg.insert_json5("scouting/delay", "0")
    listen, connect = list(opt.listen), list(opt.connect)
    if opt.config_file is None and not listen and not connect:
        if program == keys.SITL:
            listen = [keys.endpoint_for(instance)]
        else:
            connect = [keys.endpoint_for(instance)]
    if listen:
        cfg.insert_json5("listen/endpoints", json.dumps(listen))
    elif opt.config_file is None:
        cfg.insert_json5("listen/endpoints", json.dumps([f"tcp/{keys.LOOPBACK}:0"]))
    if connect:
        cfg.insert_json5("connect/endpoints", json.dumps(connect))
    return cfg


def open_session(opt: TelemetryOptions, program: str, instance: int) -> zenoh.Session | None:
    """The session, or None (telemetry off, or it could not open: logged)."""
    if not opt.enabled:
        return None
    zenoh.init_log_from_env_or("error")
    try:
        return zenoh.open(build_config(opt, program, instance))
    except (zenoh.ZError, ValueError, OSError) as exc:
        where = f" ({opt.config_file})" if opt.config_file else ""
        log.warning("telemetry off: cannot open the Zenoh session%s: %s", where, exc)
        return None
