"""The rehearsal's telemetry and its recording (docs/telemetry.md#rehearsal): where the
two programs meet on Zenoh, and `roboboat-view --save` writing DIR/rehearsal.rrd.

The sink is the same program a person runs to watch; it runs as a child of its own (not
in the stack's ProcessGroup): it is not part of the run, so its failure or death never
changes the run, only the recording. It is started after both programs are up and
before arming (sim time stands at 0 until then), and stopped after both have stopped,
once the samples in flight have arrived.
"""

from __future__ import annotations

import re
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from links import telemetry as keys
from rehearsal.processes import ManagedProcess, free_port

RECORDING_NAME = "rehearsal.rrd"
READY_TIMEOUT_S = 20.0
STOP_TIMEOUT_S = 10.0
_READY = re.compile(r"^READY\b", re.M)


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((keys.LOOPBACK, port))
        except OSError:
            return False
    return True


def endpoint_for_run(instance: int | None) -> str:
    """tcp/127.0.0.1:7447 + 10 N when free (so `roboboat-view` finds the run without
    options), else a free port (two rehearsals at once never meet on the bus)."""
    port = keys.port_for(instance or 0)
    if not _port_free(port):
        port = free_port("tcp")
    return f"tcp/{keys.LOOPBACK}:{port}"


def program_options(endpoint: str | None) -> tuple[list[str], list[str]]:
    """(sitl options, autopilot options): the sitl listens, the autopilot connects; no
    endpoint: telemetry off in both."""
    if endpoint is None:
        return ["--no-telemetry"], ["--no-telemetry"]
    return ["--telemetry-listen", endpoint], ["--telemetry-connect", endpoint]


@dataclass
class Recorder:
    """`roboboat-view --save` of one boat."""

    proc: ManagedProcess
    path: Path

    def wait_ready(self, timeout_s: float = READY_TIMEOUT_S) -> bool:
        """True once the sink heard both programs; False (a warning) if it did not."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if _READY.search(self.proc.log_path.read_text(errors="replace")):
                return True
            if not self.proc.running():
                break
            time.sleep(0.05)
        print(f"roboboat-rehearse: warning: the recorder did not start; no {self.path.name}"
              f"\n{self.proc.tail()}", file=sys.stderr)
        self.proc.kill()
        return False

    def stop(self) -> int:
        return self.proc.stop(STOP_TIMEOUT_S)


def start_recorder(folder: Path, endpoint: str, sysid: int) -> Recorder:
    path = folder / RECORDING_NAME
    proc = ManagedProcess("roboboat-view", [
        sys.executable, "-m", "viewer.cli", "--connect", endpoint, "--sysid", str(sysid),
        "--save", str(path), "--ready"], folder / "logs" / "view.out")
    return Recorder(proc, path)
