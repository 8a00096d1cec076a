"""`roboboat-view`: subscribe to the telemetry key space over Zenoh and show it in Rerun
on the simulation timeline (docs/telemetry.md#viewer).

    roboboat-view [--instance N | --connect ENDPOINT ...] [--save FILE.rrd]
                  [--spawn] [--serve [--web-port P]] [--sysid S] [--ready]

By default it connects to tcp/127.0.0.1:7447 + 10 N (the sitl of instance N), so a
live run, several boats or another machine's boat (--connect tcp/HOST:7447) are all
the same. --save writes a recording, --spawn starts the native viewer, --serve the web
viewer on loopback; with none of them it spawns. --ready prints `READY` once the sitl
and the autopilot of --sysid answer (the rehearsal waits for it). SIGINT/SIGTERM: the
samples still in flight are taken, then the recording is closed.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time

from links import telemetry as keys
from telemetry.options import TelemetryOptionError, check_config_file, check_endpoints

#: After a stop request, wait until no sample came for this long (at most DRAIN_MAX_S).
DRAIN_QUIET_S = 0.3
DRAIN_MAX_S = 5.0
POLL_S = 0.1


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="roboboat-view", description=__doc__.split("\n\n")[0])
    a = ap.add_argument
    a("--instance", type=int, default=0, metavar="N",
      help="connect to instance N: tcp/127.0.0.1:7447 + 10 N (default 0)")
    a("--connect", action="append", default=[], metavar="ENDPOINT",
      help="Zenoh endpoint to connect to (repeatable), e.g. tcp/192.168.1.5:7447")
    a("--telemetry-config", default=None, metavar="FILE", help="Zenoh JSON5 config file")
    a("--sysid", type=int, action="append", default=[],
      help="show only this boat (repeatable; default: every boat heard)")
    a("--save", default=None, metavar="FILE.rrd", help="write a Rerun recording")
    a("--spawn", action="store_true", help="start the native Rerun viewer")
    a("--serve", action="store_true", help="serve the web viewer on 127.0.0.1")
    a("--web-port", type=int, default=9090, help="web viewer port with --serve (default 9090)")
    a("--ready", action="store_true",
      help="print READY when the sitl and autopilot of every --sysid answer")
    a("--ready-timeout", type=float, default=30.0, help="seconds to wait for --ready")
    return ap


def _session(args: argparse.Namespace):
    import zenoh

    zenoh.init_log_from_env_or("error")
    if args.telemetry_config:
        cfg = zenoh.Config.from_file(args.telemetry_config)
    else:
        cfg = zenoh.Config()
        # peer, not client: a client fails at open when the sitl is not listening yet
        cfg.insert_json5("mode", '"peer"')
        cfg.insert_json5("listen/endpoints", json.dumps([f"tcp/{keys.LOOPBACK}:0"]))
        cfg.insert_json5("scouting/multicast/enabled", "false")
        cfg.insert_json5("connect/retry", json.dumps(
            {"period_init_ms": 200, "period_max_ms": 1000, "period_increase_factor": 2}))
    if args.connect or not args.telemetry_config:
        cfg.insert_json5("connect/endpoints", json.dumps(
            args.connect or [keys.endpoint_for(args.instance)]))
    return zenoh.open(cfg)


def _query(session, k: str) -> dict | None:
    for reply in session.get(k, timeout=1.0):
        if reply.ok is not None:
            try:
                return json.loads(reply.ok.payload.to_bytes())
            except ValueError:
                return None
    return None


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:  # said by name here: Zenoh's own errors are a parse trace or a bare errno
        check_endpoints("--connect", args.connect)
        check_config_file("--telemetry-config", args.telemetry_config)
    except TelemetryOptionError as exc:
        ap.error(str(exc))
    import rerun as rr

    from viewer.blueprint import blueprint
    from viewer.sink import RerunSink

    try:
        session = _session(args)
    except Exception as exc:  # zenoh.ZError, a config file Zenoh cannot read
        where = f" ({args.telemetry_config})" if args.telemetry_config else ""
        print(f"roboboat-view: cannot open the Zenoh session{where}: {exc}", file=sys.stderr)
        return 2
    rec = rr.RecordingStream("roboboat", recording_id=None)
    bp = blueprint(sorted(args.sysid) or [1])
    if args.save:
        rec.save(args.save, default_blueprint=bp)
    if args.serve:
        url = rec.serve_grpc(default_blueprint=bp)
        rr.serve_web_viewer(web_port=args.web_port, open_browser=False, connect_to=url)
        print(f"roboboat-view: web viewer on http://127.0.0.1:{args.web_port}", flush=True)
    if args.spawn or not (args.save or args.serve):
        rec.spawn(default_blueprint=bp)
    sink = RerunSink(rec)
    wanted = set(args.sysid)
    last_rx = [time.monotonic()]

    def on_sample(sample) -> None:
        k = str(sample.key_expr)
        parsed = keys.parse_key(k)
        if parsed is None or (wanted and parsed[0] not in wanted):
            return
        last_rx[0] = time.monotonic()
        sink.sample(k, sample.payload.to_bytes())

    sub = session.declare_subscriber(f"{keys.ROOT}/**", on_sample)
    stop: list[int] = []
    signal.signal(signal.SIGINT, lambda s, _f: stop.append(s))
    signal.signal(signal.SIGTERM, lambda s, _f: stop.append(s))
    have_vessel: set[int] = set()
    shown = set(args.sysid) or {1}  # the boats the blueprint plots
    ready_pending = args.ready
    deadline = time.monotonic() + args.ready_timeout
    try:
        while not stop:
            heard = set(sink.boats())
            if not heard <= shown:
                shown |= heard
                rec.send_blueprint(blueprint(sorted(shown)))
            for sysid in sorted(wanted | heard):
                if sysid not in have_vessel:
                    v = _query(session, keys.key(sysid, keys.SITL, "vessel"))
                    if v is not None:
                        sink.vessel(sysid, v)
                        have_vessel.add(sysid)
            if ready_pending and wanted and wanted <= have_vessel and all(
                    _query(session, keys.key(s, keys.AUTOPILOT, "info")) is not None
                    for s in wanted):
                print("READY " + " ".join(f"sysid={s}" for s in sorted(wanted)), flush=True)
                ready_pending = False
            if ready_pending and time.monotonic() > deadline:
                print(f"roboboat-view: no answer from boats {sorted(wanted - have_vessel)} "
                      f"within {args.ready_timeout:g} s", file=sys.stderr)
                return 1
            sink.flush()
            time.sleep(POLL_S)
        end = time.monotonic() + DRAIN_MAX_S
        while time.monotonic() < end and time.monotonic() - last_rx[0] < DRAIN_QUIET_S:
            time.sleep(0.05)
    finally:
        sub.undeclare()
        session.close()
        sink.flush()
        rec.flush()
        rec.disconnect()
    print(f"roboboat-view: {sink.received} samples from boats {sink.boats()}"
          + (f", saved {args.save}" if args.save else ""), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
