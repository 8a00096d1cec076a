"""Test harness: a process hosting the REAL `FtpServer` on a UDP socket, so tests talk to
it with pymavlink's MAVFTP client across processes (as tests/mavlink_vehicle_stub.py does
for the mission protocol). Not a mock: every reply comes from `FtpServer`; this file only
moves bytes, calls `tick`, and validates written track files with `autopilot.planning.tracks`
(what the autopilot's callback does).

Run: python -m tests.ftp_vehicle_stub --root DIR
It prints `READY <port>` and serves until SIGTERM or stdin closes.
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import subprocess
import sys
import threading
import time
import tomllib

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil

from tests.mavlink_vehicle_stub import REPO, VehicleStub

HEARTBEAT_PERIOD_S = 1.0
LOOP_PERIOD_S = 0.005


def validate_written(path: str, data: bytes) -> tuple[bool, str]:
    """Track files (/tracks/*.toml) must load as a track; anything else is accepted."""
    from autopilot.planning.tracks import TrackFileError, track_from_table

    if not (path.startswith("/tracks/") and path.endswith(".toml")):
        return True, ""
    try:
        track_from_table(tomllib.loads(data.decode("utf-8")), path)
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        return False, f"not TOML: {exc}"
    except TrackFileError as exc:
        return False, exc.detail  # the field named once; the path is the FTP server's to add
    return True, ""


def serve(root: str, sysid: int = 1) -> None:
    from autopilot.mavlink.ftp_server import FtpServer

    server = FtpServer(root, validate_written, sysid=sysid)
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=sysid,
                                      source_component=1, dialect="ardupilotmega")
    print(f"READY {conn.port.getsockname()[1]}", flush=True)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
    next_heartbeat = 0.0
    while not stop.is_set():
        out = []
        readable, _, _ = select.select([conn.port], [], [], LOOP_PERIOD_S)
        if readable:
            while (msg := conn.recv_msg()) is not None:
                if msg.get_type() != "BAD_DATA":
                    out += server.handle(msg, time.monotonic())
        now = time.monotonic()
        out += server.tick(now)
        if now >= next_heartbeat and conn.clients:
            conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_SURFACE_BOAT,
                                    mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                    mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0,
                                    mavutil.mavlink.MAV_STATE_STANDBY)
            next_heartbeat = now + HEARTBEAT_PERIOD_S
        if conn.clients:
            for m in out:
                conn.mav.send(m)


class FtpStub(VehicleStub):
    """`with FtpStub(root) as stub: conn = stub.connect()`; stop/connect are inherited."""

    def __init__(self, root) -> None:
        super().__init__(params_file=root, home=(0.0, 0.0, 0.0))
        self.root = root

    def start(self, timeout_s: float = 10.0) -> FtpStub:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "tests.ftp_vehicle_stub", "--root", str(self.root)],
            cwd=REPO, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout_s)
        line = self.proc.stdout.readline() if ready else ""
        if not line.startswith("READY "):
            self.stop()
            raise RuntimeError(f"FTP stub did not start (got {line!r})")
        self.port = int(line.split()[1])
        return self


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", required=True)
    ap.add_argument("--sysid", type=int, default=1)
    args = ap.parse_args()
    serve(args.root, args.sysid)


if __name__ == "__main__":
    main()
