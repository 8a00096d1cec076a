"""A small pymavlink test peer acting as the autopilot on the simulator link.

It does what the contract says the autopilot does on the sim link, nothing more: binds
an ephemeral UDP port on 127.0.0.1, sends HEARTBEAT (so the sitl learns its address),
collects the frames the sitl sends (a frame ends with its HIL_SENSOR) and answers each
with one HIL_ACTUATOR_CONTROLS stamped with the frame's time_usec.

In-process: `SimPeer(port)`; as a process (so a test can kill it):
    python -m tests.sim_peer --sitl-port P --pwm 1700,1700,1700,1700 [--frames N]
"""

from __future__ import annotations

import argparse
import os
import select
import socket
import sys
import time
from dataclasses import dataclass, field

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.sim_link import pwm_to_controls

ARMED_MODE = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


@dataclass
class ReceivedFrame:
    """The messages of one frame, by type (the last of each type), and its time."""

    time_usec: int
    msgs: dict = field(default_factory=dict)


class SimPeer:
    """Autopilot stand-in: heartbeat, frame collection, actuator answers."""

    def __init__(self, sitl_port: int, host: str = "127.0.0.1", sysid: int = 1,
                 compid: int = 1) -> None:
        self.sitl = (host, sitl_port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, 0))
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self._pending: dict = {}
        self._backlog: list[ReceivedFrame] = []
        self.frames_received = 0
        self.answers_sent = 0

    def close(self) -> None:
        self.sock.close()

    def _send(self, msg: mavlink.MAVLink_message) -> None:
        self.sock.sendto(msg.pack(self.mav), self.sitl)
        self.mav.seq = (self.mav.seq + 1) & 0xFF

    def heartbeat(self) -> None:
        self._send(self.mav.heartbeat_encode(mavlink.MAV_TYPE_SURFACE_BOAT,
                                             mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                             mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0,
                                             mavlink.MAV_STATE_STANDBY))

    def answer(self, time_usec: int, pwm_us, armed: bool = True) -> None:
        """One HIL_ACTUATOR_CONTROLS answering the frame stamped time_usec."""
        controls = pwm_to_controls(pwm_us) if armed else [0.0] * 16
        self._send(self.mav.hil_actuator_controls_encode(
            time_usec, controls, ARMED_MODE if armed else
            mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 1))
        self.answers_sent += 1

    def next_frame(self, timeout_s: float = 2.0, latest: bool = False) -> ReceivedFrame | None:
        """The next complete frame (up to and including its HIL_SENSOR), or None.

        latest: skip older frames already queued (real time: answer the newest)."""
        deadline = time.perf_counter() + timeout_s
        while True:
            while True:
                try:
                    data = self.sock.recv(65535)
                except BlockingIOError:
                    break
                for m in self.mav.parse_buffer(data) or []:
                    name = m.get_type()
                    self._pending[name] = m
                    if name == "HIL_SENSOR":
                        f = ReceivedFrame(int(m.time_usec), self._pending)
                        self._pending = {}
                        self.frames_received += 1
                        self._backlog.append(f)
            if self._backlog:
                if latest:
                    del self._backlog[:-1]
                return self._backlog.pop(0)
            rem = deadline - time.perf_counter()
            if rem <= 0:
                return None
            select.select([self.sock], [], [], rem)

    def frames_for(self, duration_s: float) -> list[ReceivedFrame]:
        """Every frame that arrives within duration_s [s wall], without answering."""
        out = []
        end = time.perf_counter() + duration_s
        while (rem := end - time.perf_counter()) > 0:
            f = self.next_frame(rem)
            if f is not None:
                out.append(f)
        return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="sim-link test peer: answers every frame")
    ap.add_argument("--sitl-port", type=int, required=True)
    ap.add_argument("--pwm", default="1500,1500,1500,1500")
    ap.add_argument("--frames", type=int, default=0, help="stop after N answers (0: never)")
    args = ap.parse_args(argv)
    pwm = [float(p) for p in args.pwm.split(",")]
    peer = SimPeer(args.sitl_port)
    next_hb = 0.0
    print(f"PEER ready port={peer.sock.getsockname()[1]}", flush=True)
    while args.frames == 0 or peer.answers_sent < args.frames:
        now = time.perf_counter()
        if now >= next_hb:
            peer.heartbeat()
            next_hb = now + 1.0
        f = peer.next_frame(0.2)
        if f is not None:
            peer.answer(f.time_usec, pwm)
    print(f"PEER done answers={peer.answers_sent}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
