"""The ground-station side shared by every gcs_scripts tool: connect, wait for the
vehicle's heartbeat, send commands and wait for their COMMAND_ACK, MAVLink FTP.

Why a shared `Link`: each tool is a few lines of intent on top of it, and the same code
is what `roboboat-rehearse` uses to fly a mission "as a ground station would".

pymavlink's `recv_match` throws away every message that does not match; a message
hook on the connection therefore records each STATUSTEXT (and FTP replies) as it is
parsed, so nothing the vehicle says is lost while waiting for something else (the
vehicle reports refusals and failures with STATUSTEXT).
"""

from __future__ import annotations

import argparse
import io
import logging
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from autopilot.mavlink.mission_store import command_name
from links.gcs import FORCE_ARM_MAGIC

os.environ["MAVLINK20"] = "1"
from pymavlink import mavftp, mavutil

from links import gcs as gcs_link

M = mavutil.mavlink
DEFAULT_URL = f"tcp:{gcs_link.LOOPBACK}:{gcs_link.DEFAULT_TCP_PORT}"
GCS_SYSID = 255
GCS_COMPID = 190
FTP_OP_TERMINATE_SESSION = 1
FTP_OP_NAK = 129


class GcsError(RuntimeError):
    """A ground-station operation failed (no reply, refused, ...); says what and why."""


@dataclass
class StatusText:
    wall_time_s: float
    severity: int
    text: str


def result_name(result: int) -> str:
    entry = M.enums["MAV_RESULT"].get(result)
    return entry.name.removeprefix("MAV_RESULT_") if entry else str(result)


def _ftp_settings(idle_s: float) -> mavftp.MAVFTPSettings:
    """pymavlink's defaults, but with a shorter idle detection: simple FTP commands
    only return after that much silence, and the vehicle is usually on loopback."""
    return mavftp.MAVFTPSettings([
        ("debug", int, 0), ("pkt_loss_tx", int, 0), ("pkt_loss_rx", int, 0),
        ("max_backlog", int, 5), ("burst_read_size", int, 239), ("write_size", int, 239),
        ("write_qsize", int, 5), ("idle_detection_time", float, idle_s),
        ("read_retry_time", float, idle_s / 2), ("retry_time", float, 0.25)])


@dataclass
class Link:
    """A pymavlink connection that has seen the vehicle's heartbeat."""

    conn: Any
    target_system: int
    target_component: int
    statustext: list[StatusText] = field(default_factory=list)
    on_statustext: Callable[[StatusText], None] | None = None
    _ftp_replies: list[tuple[int, int, bytes]] = field(default_factory=list)
    _next_beat_s: float = 0.0
    #: a GCS gone quiet (a rehearsal's scripted GCS loss): no heartbeats while set
    silent: bool = False

    def __post_init__(self) -> None:
        self.conn.message_hooks.append(self._hook)

    def _hook(self, _conn: Any, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "STATUSTEXT" and msg.get_srcSystem() == self.target_system:
            st = StatusText(time.monotonic(), int(msg.severity), str(msg.text))
            self.statustext.append(st)
            if self.on_statustext is not None:
                self.on_statustext(st)
        elif kind == "FILE_TRANSFER_PROTOCOL":
            raw = bytes(msg.payload)
            self._ftp_replies.append((raw[3], raw[5], raw[12:12 + raw[4]]))

    # --- receiving ---------------------------------------------------------------------
    def recv(self, types: str | Sequence[str], timeout_s: float,
             predicate: Callable[[Any], bool] | None = None) -> Any | None:
        """The next message of `types` from the vehicle satisfying `predicate`, or None."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            self.keep_alive()
            msg = self.conn.recv_match(type=types, blocking=True, timeout=min(left, 0.2))
            if msg is None or msg.get_srcSystem() != self.target_system:
                continue
            if predicate is None or predicate(msg):
                return msg
        return None

    def keep_alive(self) -> None:
        """Our GCS heartbeat at 1 Hz while we wait: a vehicle with a GCS-loss failsafe
        must not think we left."""
        now = time.monotonic()
        if now >= self._next_beat_s and not self.silent:
            self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._next_beat_s = now + 1.0

    # --- commands ----------------------------------------------------------------------
    def command_long(self, command: int, params: Sequence[float] = (), *,
                     timeout_s: float = 1.0, retries: int = 3) -> int:
        """Send COMMAND_LONG, re-sent (confirmation + 1) until its COMMAND_ACK arrives;
        returns the MAV_RESULT. Raises GcsError when no ACK came after all tries."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        for confirmation in range(retries + 1):
            self.conn.mav.command_long_send(self.target_system, self.target_component,
                                            command, confirmation, *p)
            ack = self.recv("COMMAND_ACK", timeout_s, lambda m: m.command == command)
            if ack is not None:
                return int(ack.result)
        raise GcsError(f"{command_name(command)}: no COMMAND_ACK after {retries + 1} tries "
                       f"({timeout_s:g} s each)")

    def command_int(self, command: int, params: Sequence[float], x: int, y: int, z: float,
                    frame: int = M.MAV_FRAME_GLOBAL_INT, *, timeout_s: float = 1.0,
                    retries: int = 3) -> int:
        """COMMAND_INT (a location as int32 1e-7 degrees, as QGroundControl sends one),
        re-sent until its COMMAND_ACK; returns the MAV_RESULT."""
        p = [float(v) for v in params] + [0.0] * (4 - len(params))
        for _ in range(retries + 1):
            self.conn.mav.command_int_send(self.target_system, self.target_component, frame,
                                           command, 0, 0, *p[:4], int(x), int(y), float(z))
            ack = self.recv("COMMAND_ACK", timeout_s, lambda m: m.command == command)
            if ack is not None:
                return int(ack.result)
        raise GcsError(f"{command_name(command)}: no COMMAND_ACK after {retries + 1} tries "
                       f"({timeout_s:g} s each)")

    def refused(self, command: int, result: int, since: int) -> GcsError:
        """The error for a refused command, quoting the vehicle's STATUSTEXT since then."""
        self.recv("STATUSTEXT", 0.2)  # the reason usually follows the ACK
        why = "; ".join(s.text for s in self.statustext[since:])
        return GcsError(f"{command_name(command)} refused: {result_name(result)}"
                        + (f" ({why})" if why else ""))

    def wait_statustext(self, prefix: str, timeout_s: float, since: int | None = None) -> str:
        """The first STATUSTEXT starting with prefix after index `since` of
        self.statustext (default: from now); GcsError after timeout_s."""
        since = len(self.statustext) if since is None else since
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for st in self.statustext[since:]:
                if st.text.startswith(prefix):
                    return st.text
            self.recv("STATUSTEXT", 0.2)
        raise GcsError(f"no STATUSTEXT {prefix!r} within {timeout_s:g} s")

    def command_ok(self, command: int, params: Sequence[float] = (), **kw: Any) -> None:
        """command_long that must be ACCEPTED; the error quotes the vehicle's reason."""
        since = len(self.statustext)
        result = self.command_long(command, params, **kw)
        if result != M.MAV_RESULT_ACCEPTED:
            raise self.refused(command, result, since)

    def wait_heartbeat_where(self, predicate: Callable[[Any], bool], timeout_s: float) -> Any:
        return self.recv("HEARTBEAT", timeout_s, lambda m: m.get_srcComponent()
                         == self.target_component and predicate(m))

    def wait_ready_to_arm(self, timeout_s: float = 10.0) -> bool:
        """Wait for SYS_STATUS to report the pre-arm check healthy (ArduPilot's
        MAV_SYS_STATUS_PREARM_CHECK bit), e.g. while the vehicle waits for its first
        sensor data. True when healthy; True at once for a vehicle without that bit."""
        bit = M.MAV_SYS_STATUS_PREARM_CHECK

        def ready(m: Any) -> bool:
            return not (m.onboard_control_sensors_present & bit) or bool(
                m.onboard_control_sensors_health & bit)

        return self.recv("SYS_STATUS", timeout_s, ready) is not None

    def arm(self, arm: bool = True, force: bool = False, timeout_s: float = 3.0) -> None:
        """Arm (or disarm) and wait for the heartbeat to show it."""
        self.command_ok(M.MAV_CMD_COMPONENT_ARM_DISARM, (1.0 if arm else 0.0,
                                                         float(FORCE_ARM_MAGIC) if force else 0.0))
        flag = M.MAV_MODE_FLAG_SAFETY_ARMED
        if self.wait_heartbeat_where(lambda m: bool(m.base_mode & flag) == arm,
                                     timeout_s) is None:
            raise GcsError(f"{'arm' if arm else 'disarm'} ACCEPTED but the heartbeat still "
                           f"says {'disarmed' if arm else 'armed'} after {timeout_s:g} s")

    def mode_number(self, mode: str | int) -> int:
        return mode_number(mode)

    def set_mode(self, mode: str | int, timeout_s: float = 3.0) -> int:
        """DO_SET_MODE (ArduRover numbers) and wait for the heartbeat's custom_mode."""
        number = self.mode_number(mode)
        self.command_ok(M.MAV_CMD_DO_SET_MODE, (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number))
        if self.wait_heartbeat_where(lambda m: m.custom_mode == number, timeout_s) is None:
            raise GcsError(f"mode {mode} ACCEPTED but not in the heartbeat after "
                           f"{timeout_s:g} s")
        return number

    def mission_start(self) -> None:
        self.command_ok(M.MAV_CMD_MISSION_START, (0, 0))

    # --- FTP ---------------------------------------------------------------------------
    def _ftp(self, idle_s: float = 1.0) -> mavftp.MAVFTP:
        return mavftp.MAVFTP(self.conn, self.target_system, self.target_component,
                             _ftp_settings(idle_s))

    def ftp_put(self, data: bytes, remote_path: str, timeout_s: float = 30.0) -> None:
        """Write `data` to `remote_path` with MAVLink FTP (pymavlink.mavftp).

        pymavlink reports a put as done once every block is ACKed; the vehicle only
        accepts the file when the session is closed, and says no by NAKing the
        TerminateSession (plus a STATUSTEXT). Both are watched here, so a refused
        file raises GcsError with the vehicle's reason."""
        since_text = len(self.statustext)
        since_ftp = len(self._ftp_replies)
        ftp = self._ftp()
        ret = ftp.cmd_put(["<memory>", remote_path], fh=io.BytesIO(data))
        if ret.error_code == mavftp.FtpError.Success:
            ret = ftp.process_ftp_reply("put", timeout=timeout_s)
        if ret.error_code != mavftp.FtpError.Success:
            raise GcsError(f"FTP put {remote_path}: {ret.error_code.name}")
        refused = [d for op, req, d in self._ftp_replies[since_ftp:]
                   if op == FTP_OP_NAK and req == FTP_OP_TERMINATE_SESSION]
        if refused:
            if len(self.statustext) == since_text:
                self.recv("STATUSTEXT", 1.0)
            why = "; ".join(s.text for s in self.statustext[since_text:]) or "no reason given"
            raise GcsError(f"FTP put {remote_path} refused by the vehicle: {why}")

    def ftp_get(self, remote_path: str, timeout_s: float = 30.0) -> bytes:
        got: list[bytes] = []
        ftp = self._ftp()
        ftp.cmd_get([remote_path, "-"], callback=lambda fh: got.append(fh.read()))
        ret = ftp.process_ftp_reply("get", timeout=timeout_s)
        if ret.error_code != mavftp.FtpError.Success or not got:
            raise GcsError(f"FTP get {remote_path}: {ret.error_code.name}")
        return got[0]

    def close(self) -> None:
        self.conn.close()


def connect(url: str = DEFAULT_URL, timeout_s: float = 10.0, *,
            source_system: int = GCS_SYSID, source_component: int = GCS_COMPID,
            target_system: int | None = None,
            on_statustext: Callable[[StatusText], None] | None = None) -> Link:
    """Open `url` (pymavlink syntax: tcp:HOST:PORT, udpin:HOST:PORT, udpout:...) and wait
    for a heartbeat from an autopilot (not a GCS, not the simulator), sending our own
    GCS heartbeat meanwhile so a udpout vehicle learns where we are."""
    try:
        conn = mavutil.mavlink_connection(url, source_system=source_system,
                                          source_component=source_component,
                                          dialect="ardupilotmega", autoreconnect=False)
    except (OSError, ValueError) as exc:
        raise GcsError(f"cannot open {url}: {exc}") from exc
    deadline = time.monotonic() + timeout_s
    next_beat = 0.0
    while time.monotonic() < deadline:
        if time.monotonic() >= next_beat:
            conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            next_beat = time.monotonic() + 0.5
        msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
        if (msg is not None and msg.type != M.MAV_TYPE_GCS
                and msg.autopilot != M.MAV_AUTOPILOT_INVALID
                and (target_system is None or msg.get_srcSystem() == target_system)):
            return Link(conn, msg.get_srcSystem(), msg.get_srcComponent(),
                        on_statustext=on_statustext)
    conn.close()
    raise GcsError(f"no vehicle heartbeat on {url} within {timeout_s:g} s")


# --- command-line plumbing shared by the tools ----------------------------------------
def add_connection_args(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--connect", default=DEFAULT_URL,
                    help=f"vehicle link, pymavlink syntax (default {DEFAULT_URL})")
    ap.add_argument("--heartbeat-timeout", type=float, default=10.0,
                    help="seconds to wait for the vehicle's heartbeat (default 10)")
    ap.add_argument("--source-system", type=int, default=GCS_SYSID,
                    help=f"our MAVLink system id (default {GCS_SYSID})")


def print_statustext(st: StatusText) -> None:
    sev = M.enums["MAV_SEVERITY"][st.severity].name.removeprefix("MAV_SEVERITY_") \
        if st.severity in M.enums["MAV_SEVERITY"] else str(st.severity)
    print(f"vehicle [{sev}]: {st.text}", file=sys.stderr, flush=True)


def connect_from_args(args: argparse.Namespace,
                      on_statustext: Callable[[StatusText], None] | None = print_statustext
                      ) -> Link:
    return connect(args.connect, args.heartbeat_timeout, source_system=args.source_system,
                   on_statustext=on_statustext)


def mode_number(mode: str | int) -> int:
    """ArduRover's custom mode number of a name (any case) or a number; GcsError names
    the modes there are."""
    mapping = mavutil.mode_mapping_byname(M.MAV_TYPE_SURFACE_BOAT)
    if isinstance(mode, int) or str(mode).isdigit():
        return int(mode)
    name = str(mode).upper()
    if name not in mapping:
        raise GcsError(f"unknown mode {mode!r} (known: {', '.join(sorted(mapping))})")
    return int(mapping[name])


def run_on_vehicle(prog: str, args: argparse.Namespace, action: Callable[[Link], str]) -> int:
    """The whole life of a simple tool: connect, `action(link)` (returns the line to
    print), close, with run_tool's error handling."""
    def body() -> int:
        link = connect_from_args(args)
        try:
            print(action(link))
        finally:
            link.close()
        return 0

    return run_tool(prog, body)


def run_tool(prog: str, body: Callable[[], int | None]) -> int:
    """Run a tool's body; GcsError / ValueError (bad files) become one clear line and
    exit status 1, Ctrl-C exit status 130."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(body() or 0)
    except (GcsError, ValueError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
