"""Test harness: a vehicle process hosting the REAL parameter and mission state machines
on a UDP socket, so tests can talk to them with pymavlink's client code across
processes. It is not a mock: every reply comes from `ParamProtocol` /
`MissionProtocol`; this file only moves bytes and calls `tick`.

Run: python -m tests.mavlink_vehicle_stub --params-file P [--home LAT,LON,ALT]
It binds 127.0.0.1 on a free port, prints `READY <port>` on stdout, and serves until
SIGTERM or stdin closes. `VehicleStub` starts and stops it from a test.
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
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil

REPO = Path(__file__).resolve().parents[1]
HEARTBEAT_PERIOD_S = 1.0
LOOP_PERIOD_S = 0.005


def serve(params_file: str, home: tuple[float, float, float], sysid: int = 1) -> None:
    from autopilot.core.params import ParamStore
    from autopilot.mavlink.mission_protocol import MissionProtocol
    from autopilot.mavlink.mission_store import MISSION, MissionStore
    from autopilot.mavlink.param_protocol import ParamProtocol

    params = ParamStore.from_table(persist_path=params_file)
    store = MissionStore(max_items=int(params["MIS_MAX_ITEMS"]))
    params.add_listener(
        lambda name, _old, new: store.set_max_items(MISSION, int(new))
        if name == "MIS_MAX_ITEMS" else None
    )
    store.set_home(round(home[0] * 1e7), round(home[1] * 1e7), home[2])
    param_proto = ParamProtocol(params, sysid=sysid)
    mission_proto = MissionProtocol(store, sysid=sysid)

    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=sysid,
                                      source_component=1, dialect="ardupilotmega")
    port = conn.port.getsockname()[1]
    print(f"READY {port}", flush=True)

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()

    next_heartbeat = 0.0
    while not stop.is_set():
        now = time.monotonic()
        out = []
        readable, _, _ = select.select([conn.port], [], [], LOOP_PERIOD_S)
        if readable:
            while (msg := conn.recv_msg()) is not None:
                if msg.get_type() == "BAD_DATA":
                    continue
                now = time.monotonic()
                out += param_proto.handle(msg, now)
                out += mission_proto.handle(msg, now)
        now = time.monotonic()
        out += param_proto.tick(now)
        out += mission_proto.tick(now)
        if now >= next_heartbeat and conn.clients:
            conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_SURFACE_BOAT,
                                    mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                    mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0,
                                    mavutil.mavlink.MAV_STATE_STANDBY)
            next_heartbeat = now + HEARTBEAT_PERIOD_S
        if conn.clients:
            for m in out:
                conn.mav.send(m)


class VehicleStub:
    """Start the stub process; `connect()` returns a pymavlink client link to it."""

    def __init__(self, params_file: Path, home: tuple[float, float, float]):
        self.params_file = Path(params_file)
        self.home = home
        self.proc: subprocess.Popen[str] | None = None
        self.port = 0

    def start(self, timeout_s: float = 10.0) -> VehicleStub:
        home = ",".join(repr(v) for v in self.home)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "tests.mavlink_vehicle_stub",
             "--params-file", str(self.params_file), "--home", home],
            cwd=REPO, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        )
        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout_s)
        line = self.proc.stdout.readline() if ready else ""
        if not line.startswith("READY "):
            self.stop()
            raise RuntimeError(f"vehicle stub did not start (got {line!r})")
        self.port = int(line.split()[1])
        return self

    def stop(self) -> None:
        if self.proc is None:
            return
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for f in (self.proc.stdin, self.proc.stdout):
            if f is not None:
                f.close()
        self.proc = None

    def connect(self, source_system: int = 245, source_component: int = 190):
        """A GCS-side pymavlink connection that has exchanged heartbeats with the stub."""
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{self.port}",
                                          source_system=source_system,
                                          source_component=source_component,
                                          dialect="ardupilotmega")
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                    mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            if conn.wait_heartbeat(timeout=0.3) is not None:
                return conn
        conn.close()
        raise RuntimeError("no heartbeat from vehicle stub")

    def __enter__(self) -> VehicleStub:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--params-file", required=True)
    ap.add_argument("--home", default="47.3977419,8.5455938,488.0", help="lat,lon,alt_m")
    ap.add_argument("--sysid", type=int, default=1)
    args = ap.parse_args()
    lat, lon, alt = (float(v) for v in args.home.split(","))
    serve(args.params_file, (lat, lon, alt), args.sysid)


if __name__ == "__main__":
    main()
