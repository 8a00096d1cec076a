"""Start roboboat-sitl and roboboat-autopilot, connect a ground station, fail fast
(docs/rehearsal.md#start).

Either program may die at any moment (a bad option, a crash): every wait here and every
MAVLink wait on the connection `connect_gcs` returns (pymavlink's idle and message
hooks) checks both children, and a link error a death explains is reported as that
death (`Stack.dead_process_first`): within a poll (≈ 0.05 s), with the program's own
last output, not after a timeout.
"""

from __future__ import annotations

import os
import re
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

from gcs_scripts.connection import GCS_COMPID, GCS_SYSID, GcsError, Link, M
from links.gcs import LOOPBACK
from rehearsal.errors import ProcessExitedError, RehearsalError
from rehearsal.processes import ManagedProcess, ProcessGroup, free_port

STARTUP_TIMEOUT_S = 30.0  # cold start of both processes to the first GCS heartbeat
POLL_S = 0.05  # how often a wait looks at the children
REAP_WAIT_S = 0.5  # a link error may come a moment before its dead process can be reaped
GCS_BEAT_S = 0.5  # our heartbeat while waiting for the vehicle's
# The autopilot's start-up line on stdout, a machine interface (autopilot/cli.py): it
# binds TCP port 0 and says which port it got, so there is no free-port race.
READY_LINE = re.compile(r"READY .*\btcp=(\d+)")


def _command(module: str) -> list[str]:
    return [sys.executable, "-m", module]


@dataclass
class Stack:
    """The two running processes and the ports they were given."""

    group: ProcessGroup
    sitl: ManagedProcess
    autopilot: ManagedProcess
    sim_port: int
    tcp_port: int
    log_dir: Path
    #: Set at arming: from then on the sitl ending by itself with status 0 is the end of
    #: the run (lockstep runs give it --duration), not an error.
    flying: bool = False
    _next_check_s: float = field(default=0.0, init=False, repr=False)

    def check_alive(self) -> None:
        """Raise ProcessExitedError for a child that has ended (see `flying`)."""
        for p in (self.sitl, self.autopilot):
            status = p.exit_status()
            if status is None or (self.flying and p is self.sitl and status == 0):
                continue
            when = "during the mission" if self.flying else "during start-up"
            raise ProcessExitedError(p.name, status, p.tail(), when)

    def watch(self, conn: Any) -> None:
        """Check the children from inside every blocking wait on this pymavlink
        connection: its idle hook runs whenever a wait finds no message, its message
        hook (at most every POLL_S) while messages flow."""
        def on_message(_conn: Any, _msg: Any) -> None:
            now = time.monotonic()
            if now >= self._next_check_s:
                self._next_check_s = now + POLL_S
                self.check_alive()

        conn.idle_hooks.append(lambda _conn: self.check_alive())
        conn.message_hooks.append(on_message)

    @contextmanager
    def dead_process_first(self) -> Iterator[None]:
        """Link errors inside (a GCS timeout, the autopilot's socket reset) that a dead
        process explains are raised as that process's ProcessExitedError."""
        try:
            yield
        except (GcsError, OSError):
            deadline = time.monotonic() + REAP_WAIT_S
            while True:
                self.check_alive()
                if time.monotonic() >= deadline:
                    raise
                time.sleep(POLL_S / 5)


def start_stack(group: ProcessGroup, log_dir: Path, sitl_extra: list[str], *,
                realtime: bool, speed: float, autopilot_extra: list[str] = (),
                instance: int | None = None) -> Stack:
    """Start both on a free simulator port; logs in log_dir (sitl.out, autopilot.out and
    each program's own log folder). `instance` N is passed to both programs (system id
    1 + N); the ports given here override the ones it would choose, so boats rehearsed
    at once never meet on a port, nor on a ground station's 5760 / 14550. Telemetry is
    off unless sitl_extra/autopilot_extra give it (rehearsal.recording.program_options)."""
    sim_port = free_port("udp")
    if not any(a.startswith("--telemetry") or a == "--no-telemetry" for a in sitl_extra):
        # telemetry only when the caller gives its endpoint (rehearsal.recording): a
        # stack never takes the default bus port 7447 of a live run by accident
        sitl_extra, autopilot_extra = [*sitl_extra, "--no-telemetry"], [
            *autopilot_extra, "--no-telemetry"]
    mode = ["--speed", repr(speed)] if realtime else ["--lockstep"]
    inst = [] if instance is None else ["--instance", str(instance)]
    sitl = group.start("roboboat-sitl", [
        *_command("sitl.cli"), *inst, "--sim-port", str(sim_port), "--log-dir",
        str(log_dir / "sitl"), *mode, *sitl_extra], log_dir / "sitl.out")
    ap_dir = log_dir / "autopilot"
    autopilot = group.start("roboboat-autopilot", [
        *_command("autopilot.cli"), *inst, "--sim-port", str(sim_port), "--tcp-port", "0",
        "--no-udp-out", "--log-dir", str(ap_dir), "--params-file",
        str(ap_dir / "params.persist.toml"), "--ftp-root", str(ap_dir / "ftp"),
        *autopilot_extra], log_dir / "autopilot.out")
    return Stack(group, sitl, autopilot, sim_port, 0, log_dir)


def wait_ready(stack: Stack, timeout_s: float = STARTUP_TIMEOUT_S) -> int:
    """The autopilot's TCP port, from its READY line."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        stack.check_alive()
        for line in stack.autopilot.log_path.read_text(errors="replace").splitlines():
            match = READY_LINE.match(line)
            if match:
                stack.tcp_port = int(match.group(1))
                return stack.tcp_port
        time.sleep(POLL_S)
    raise RehearsalError(f"roboboat-autopilot printed no READY line within {timeout_s:g} s:"
                         f"\n{stack.autopilot.tail()}")


def _is_vehicle(msg: Any) -> bool:
    return msg.type != M.MAV_TYPE_GCS and msg.autopilot != M.MAV_AUTOPILOT_INVALID


def connect_gcs(stack: Stack, timeout_s: float = STARTUP_TIMEOUT_S) -> Link:
    """Wait for READY, connect to the autopilot's TCP server and wait for its first
    heartbeat; the returned link checks the children in every wait (Stack.watch).

    gcs_scripts.connection.connect does the same but offers no hook before its
    heartbeat wait, which must fail fast too."""
    deadline = time.monotonic() + timeout_s
    url = f"tcp:{LOOPBACK}:{wait_ready(stack, timeout_s)}"
    try:
        conn = mavutil.mavlink_connection(url, source_system=GCS_SYSID,
                                          source_component=GCS_COMPID,
                                          dialect="ardupilotmega", autoreconnect=False)
    except (OSError, ValueError) as exc:
        stack.check_alive()
        raise RehearsalError(f"cannot open {url}: {exc}") from exc
    stack.watch(conn)
    try:
        with stack.dead_process_first():
            next_beat = 0.0
            while time.monotonic() < deadline:
                if time.monotonic() >= next_beat:
                    conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                    next_beat = time.monotonic() + GCS_BEAT_S
                msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
                if msg is not None and _is_vehicle(msg):
                    return Link(conn, msg.get_srcSystem(), msg.get_srcComponent())
    except BaseException:
        conn.close()
        raise
    conn.close()
    raise RehearsalError(f"no vehicle heartbeat on {url} within {timeout_s:g} s")
