"""A Zenoh subscriber in its own process for the telemetry tests: listens on (or
connects to) endpoints, writes every sample of the key space as one JSON line
{"key", "sample"} to OUT, prints READY once subscribed; SIGINT/SIGTERM: drain, stop.

    python -m tests.telemetry_subscriber OUT [--listen EP ...] [--connect EP ...]
           [--slow-ms MS]
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time

import zenoh


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--listen", action="append", default=[])
    ap.add_argument("--connect", action="append", default=[])
    ap.add_argument("--slow-ms", type=float, default=0.0, help="sleep per sample (slow)")
    args = ap.parse_args()
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps(args.listen or ["tcp/127.0.0.1:0"]))
    cfg.insert_json5("connect/endpoints", json.dumps(args.connect))
    session = zenoh.open(cfg)
    out = open(args.out, "w")
    last = [time.monotonic()]

    def on_sample(s: zenoh.Sample) -> None:
        out.write(json.dumps({"key": str(s.key_expr),
                              "sample": json.loads(s.payload.to_bytes())}) + "\n")
        last[0] = time.monotonic()
        if args.slow_ms:
            time.sleep(args.slow_ms * 1e-3)

    sub = session.declare_subscriber("roboboat/**", on_sample)
    stop: list[int] = []
    signal.signal(signal.SIGINT, lambda s, _f: stop.append(s))
    signal.signal(signal.SIGTERM, lambda s, _f: stop.append(s))
    print("READY", flush=True)
    while not stop:
        time.sleep(0.05)
    end = time.monotonic() + 5.0
    while time.monotonic() < end and time.monotonic() - last[0] < 0.3:
        time.sleep(0.05)
    sub.undeclare()
    session.close()
    out.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
