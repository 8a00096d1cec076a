"""roboboat-sitl link benchmark. Not a test: prints numbers.

    python benchmarks/bench_sitl.py [--sim-seconds 60] [--realtime-seconds 10]

1. Lockstep, minimal peer: the peer reads time_usec straight out of each HIL_SENSOR
   datagram (the frame's last message) and answers with one pymavlink-packed
   HIL_ACTUATOR_CONTROLS, so the figure is the sitl's own capacity (physics + sensors +
   MAVLink encode + UDP), i.e. the ceiling for the whole stack.
2. Lockstep, pymavlink peer (tests/sim_peer.py): the peer parses every message of every
   frame with pymavlink, as an autopilot written on pymavlink must.
3. Real time x1 with the pymavlink peer: p50 / p99 / max lateness of the 200 Hz physics
   step, from the sitl's own record (sitl_summary.json).
Cold start (process start -> first frame received) is printed too.
"""

from __future__ import annotations

import argparse
import json
import os
import select
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from tests.sim_peer import SimPeer  # noqa: E402

HIL_SENSOR_ID = mavlink.MAVLINK_MSG_ID_HIL_SENSOR


def _port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(args: list[str], log_dir: str) -> tuple[subprocess.Popen, int, float]:
    port = _port()
    t0 = time.perf_counter()
    p = subprocess.Popen([sys.executable, "-m", "sitl.cli", "--sim-port", str(port),
                          "--status-interval", "0", "--log-dir", log_dir, *args], cwd=REPO,
                         stderr=subprocess.DEVNULL)
    return p, port, t0


def _summary(p: subprocess.Popen, log_dir: str) -> dict:
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
    p.wait(30)
    return json.loads((Path(log_dir) / "sitl_summary.json").read_text())


def lockstep_minimal(sim_s: float) -> None:
    with tempfile.TemporaryDirectory() as d:
        p, port, t_start = _start(["--lockstep", "--duration", str(sim_s)], d)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        mav = mavlink.MAVLink(None, 1, 1)
        controls = [0.4, 0.4, 0.4, 0.4] + [0.0] * 12
        hb = mav.heartbeat_encode(11, 3, 1, 0, 3).pack(mav)
        first = None
        frames = 0
        end_us = round(sim_s * 1e6)
        while True:
            if first is None:
                sock.sendto(hb, ("127.0.0.1", port))
                if not select.select([sock], [], [], 0.2)[0]:
                    continue
            data = sock.recv(2048)
            if data[0] != 0xFD or struct.unpack_from("<I", data, 7)[0] & 0xFFFFFF != \
                    HIL_SENSOR_ID:
                continue
            t_us = struct.unpack_from("<Q", data, 10)[0]
            if first is None:
                first = time.perf_counter()
                print(f"cold start to first frame: {first - t_start:.2f} s")
            if t_us >= end_us:
                break
            sock.sendto(mav.hil_actuator_controls_encode(t_us, controls, 129, 1).pack(mav),
                        ("127.0.0.1", port))
            frames += 1
        wall = time.perf_counter() - first
        s = _summary(p, d)
        print(f"lockstep, minimal peer: {frames / wall:.0f} frames/s, "
              f"{frames * 0.01 / wall:.1f} sim s per wall s "
              f"(sitl-side {s['lockstep_frames_per_s']:.0f} frames/s; "
              f"{s['link']['sent'] / frames:.2f} messages per frame)")


def lockstep_pymavlink(sim_s: float) -> None:
    with tempfile.TemporaryDirectory() as d:
        p, port, _ = _start(["--lockstep", "--duration", str(sim_s)], d)
        peer = SimPeer(port)
        f = None
        while f is None:
            peer.heartbeat()
            f = peer.next_frame(0.3)
        t0, n = time.perf_counter(), 0
        while f is not None and f.time_usec < sim_s * 1e6:
            peer.answer(f.time_usec, [1660.0] * 4)
            n += 1
            f = peer.next_frame(2.0)
        wall = time.perf_counter() - t0
        _summary(p, d)
        print(f"lockstep, pymavlink peer: {n / wall:.0f} frames/s, "
              f"{n * 0.01 / wall:.1f} sim s per wall s")


def realtime(wall_s: float) -> None:
    with tempfile.TemporaryDirectory() as d:
        p, port, _ = _start([], d)
        peer = SimPeer(port)
        peer.heartbeat()
        end = time.perf_counter() + wall_s
        while time.perf_counter() < end:
            f = peer.next_frame(0.5, latest=True)
            if f is not None:
                peer.answer(f.time_usec, [1660.0] * 4)
        s = _summary(p, d)
        lat = s["step_lateness"]
        print(f"real time x1 ({lat['count']} physics steps): step lateness "
              f"p50 {lat['p50_ms']:.3f} ms, p99 {lat['p99_ms']:.3f} ms, max {lat['max_ms']:.2f} ms;"
              f" sim {s['sim_time_s']:.2f} s in wall {s['wall_time_s']:.2f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sim-seconds", type=float, default=60.0)
    ap.add_argument("--realtime-seconds", type=float, default=10.0)
    a = ap.parse_args()
    lockstep_minimal(a.sim_seconds)
    lockstep_pymavlink(a.sim_seconds / 2)
    realtime(a.realtime_seconds)


if __name__ == "__main__":
    main()
