"""One live line per boat: mode, armed, position, speed, battery, mission item.

    python -m gcs_scripts.fleet [--instances 0,1 | --connect URL ...] [--period S] [--count N]

Each boat is reached on its own link: `--instances N,...` uses instance N's TCP server
(5760 + 10 N, links.gcs, as `--instance N` gives it), `--connect URL` any pymavlink URL
(repeatable). On a terminal the lines are redrawn in place every period; otherwise each
update is printed as a block. `--count N` stops after N updates (scripts, tests).

    sysid mode     state    latitude     longitude    speed     battery  item
        1 AUTO     armed    46.4500123   6.6000456    1.02 m/s    97 %   3/5

A boat silent for LOST_S shows "lost". Messages come from the vehicle's default streams
(ArduRover's 1 Hz groups, docs/links.md#streams); nothing is requested.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

from gcs_scripts.connection import Link, M, connect, run_tool
from links.gcs import LOOPBACK, MAX_INSTANCE, tcp_port_for

LOST_S = 3.0


def mode_names() -> dict[int, str]:
    """ArduRover's mode names by number, as pymavlink knows them for a boat."""
    return {int(n): name for n, name in
            mavutil.mode_mapping_bynumber(M.MAV_TYPE_SURFACE_BOAT).items()}


@dataclass
class BoatStatus:
    """The latest of what one boat reported."""

    url: str
    sysid: int
    mode: str = "-"
    armed: bool | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    speed_mps: float | None = None
    battery_pct: int | None = None
    item: tuple[int, int] | None = None  # (seq, total)
    last_rx_s: float = 0.0

    def update(self, msg, now_s: float, modes: dict[int, str]) -> None:
        kind = msg.get_type()
        self.last_rx_s = now_s
        if kind == "HEARTBEAT":
            self.mode = modes.get(int(msg.custom_mode), str(msg.custom_mode))
            self.armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "GLOBAL_POSITION_INT":
            self.lat_deg, self.lon_deg = msg.lat * 1e-7, msg.lon * 1e-7
        elif kind == "VFR_HUD":
            self.speed_mps = float(msg.groundspeed)
        elif kind == "BATTERY_STATUS":
            self.battery_pct = None if msg.battery_remaining < 0 else int(msg.battery_remaining)
        elif kind == "MISSION_CURRENT":
            self.item = (int(msg.seq), int(msg.total))

    def line(self, now_s: float) -> str:
        if now_s - self.last_rx_s > LOST_S:
            state = "lost"
        else:
            state = "-" if self.armed is None else ("armed" if self.armed else "disarmed")
        pos = ("-".ljust(12) + " " + "-".ljust(12) if self.lat_deg is None
               else f"{self.lat_deg:<12.7f} {self.lon_deg:<12.7f}")
        speed = "-" if self.speed_mps is None else f"{self.speed_mps:.2f} m/s"
        bat = "-" if self.battery_pct is None else f"{self.battery_pct} %"
        item = "-" if self.item is None else f"{self.item[0]}/{self.item[1]}"
        return (f"{self.sysid:>5} {self.mode:<8} {state:<8} {pos} {speed:<9} {bat:>6}   "
                f"{item}")


HEADER = (f"{'sysid':>5} {'mode':<8} {'state':<8} {'latitude':<12} {'longitude':<12} "
          f"{'speed':<9} {'battery':>7}  item")
_TYPES = ["HEARTBEAT", "GLOBAL_POSITION_INT", "VFR_HUD", "BATTERY_STATUS", "MISSION_CURRENT"]


def poll(links: list[Link], boats: list[BoatStatus], seconds: float,
         modes: dict[int, str]) -> None:
    """Read every link for `seconds`, keeping each boat's latest values."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        got = False
        for link, boat in zip(links, boats, strict=True):
            link.keep_alive()
            while (msg := link.conn.recv_match(type=_TYPES, blocking=False)) is not None:
                if msg.get_srcSystem() == link.target_system and msg.get_srcComponent() \
                        == link.target_component:
                    boat.update(msg, time.monotonic(), modes)
                    got = True
        if not got:
            time.sleep(0.02)


def _instances(text: str) -> list[int]:
    """--instances N,M,...: instance numbers (argparse type)."""
    try:
        numbers = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected N,M,... integers") from None
    if not numbers or any(not 0 <= n <= MAX_INSTANCE for n in numbers):
        raise argparse.ArgumentTypeError(f"{text!r}: instances are 0..{MAX_INSTANCE}")
    return numbers


def _urls(args: argparse.Namespace) -> list[str]:
    urls = list(args.connect or [])
    urls += [f"tcp:{LOOPBACK}:{tcp_port_for(n)}" for n in args.instances or []]
    return urls or [f"tcp:{LOOPBACK}:{tcp_port_for(0)}"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="fleet", description=__doc__.split("\n\n")[0])
    ap.add_argument("--instances", type=_instances, default=None, metavar="N,...",
                    help="boats by instance number (TCP 5760 + 10 N); default 0")
    ap.add_argument("--connect", action="append", metavar="URL",
                    help="a boat's link, pymavlink syntax (repeatable)")
    ap.add_argument("--period", type=float, default=1.0, help="seconds between updates")
    ap.add_argument("--count", type=int, default=0, help="stop after N updates (0: never)")
    ap.add_argument("--heartbeat-timeout", type=float, default=10.0)
    args = ap.parse_args(argv)
    if not args.period > 0:
        ap.error(f"--period {args.period}: must be > 0")

    def body() -> int:
        modes = mode_names()
        links = [connect(u, args.heartbeat_timeout) for u in _urls(args)]
        boats = [BoatStatus(u, link.target_system) for u, link in zip(_urls(args), links,
                                                                        strict=True)]
        for link, boat in zip(links, boats, strict=True):  # what connecting already heard
            for kind in _TYPES:
                msg = link.conn.messages.get(kind)
                if msg is not None and msg.get_srcSystem() == link.target_system:
                    boat.update(msg, time.monotonic(), modes)
        live = sys.stdout.isatty()
        try:
            shown = 0
            while args.count <= 0 or shown < args.count:
                poll(links, boats, args.period, modes)
                now = time.monotonic()
                lines = [HEADER] + [b.line(now) for b in boats]
                if live and shown:
                    sys.stdout.write(f"\x1b[{len(lines)}F")
                sys.stdout.write("".join(f"\x1b[2K{s}\n" if live else f"{s}\n" for s in lines))
                sys.stdout.flush()
                shown += 1
        finally:
            for link in links:
                link.close()
        return 0

    return run_tool("fleet", body)


if __name__ == "__main__":
    sys.exit(main())
