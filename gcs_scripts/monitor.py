"""Follow a running mission until it completes: MISSION_CURRENT (seq, total,
mission_state) and MISSION_ITEM_REACHED drive a progress bar; STATUSTEXT is printed.

    python -m gcs_scripts.monitor [--timeout S] [--connect URL]

Exit status 0 when MISSION_CURRENT reports COMPLETE, 1 on timeout or a lost link.
COMPLETE only counts once the mission was seen running (ACTIVE, or an item reached),
so a vehicle still showing the end of an earlier run is not mistaken for done.
The vehicle's clock (time_boot_ms; simulator time in a SITL) is shown next to the bar.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from tqdm import tqdm

from gcs_scripts.connection import (
    GcsError,
    Link,
    M,
    StatusText,
    add_connection_args,
    connect_from_args,
    print_statustext,
    run_tool,
)

CLOCK_MESSAGES = ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ATTITUDE", "SYSTEM_TIME")
LINK_LOST_S = 5.0
#: The POSITION stream rate the monitor asks for [Hz]: its clock (an ArduRover vehicle
#: streams 1 Hz by default, too coarse to end a 5x real-time run on time).
CLOCK_HZ = 10


@dataclass
class MonitorResult:
    completed: bool
    reached: list[int] = field(default_factory=list)
    total: int | None = None
    vehicle_time_s: float | None = None
    wall_time_s: float = 0.0


def monitor(link: Link, timeout_s: float, *, progress: bool = True,
            stop: Callable[[], bool] | None = None, stop_on_complete: bool = True,
            duration_s: float | None = None,
            on_message: Callable[[object], None] | None = None) -> MonitorResult:
    """Block until the mission completes (`stop_on_complete`), `stop()` returns True,
    the timeout expires, or the link goes silent (GcsError). Returns what was seen;
    a timeout is not an error here (the caller decides). With `duration_s` (a plan of
    known length) the bar counts the vehicle's seconds instead of items."""
    res = MonitorResult(completed=False)
    link.conn.mav.request_data_stream_send(link.target_system, link.target_component,
                                           M.MAV_DATA_STREAM_POSITION, CLOCK_HZ, 1)
    t0 = time.monotonic()
    running = False
    by_time = duration_s is not None
    bar = tqdm(total=duration_s if by_time else 1, unit="s" if by_time else "item",
               desc="mission", disable=not progress, leave=True, dynamic_ncols=True,
               bar_format=("{l_bar}{bar}| {n:.1f}/{total:.1f} s [{elapsed}<{remaining}]"
                           if by_time else None))
    previous_cb = link.on_statustext

    def show(st: StatusText) -> None:
        bar.clear()
        print_statustext(st)
        bar.refresh()

    link.on_statustext = show if progress else previous_cb
    last_rx = time.monotonic()
    types = ["MISSION_CURRENT", "MISSION_ITEM_REACHED", *CLOCK_MESSAGES]
    try:
        while time.monotonic() - t0 < timeout_s:
            if stop is not None and stop():
                break
            msg = link.recv(types, 0.25)
            now = time.monotonic()
            if msg is None:
                if now - last_rx > LINK_LOST_S:
                    raise GcsError(f"monitor: nothing from the vehicle for {LINK_LOST_S:g} s")
                continue
            last_rx = now
            if on_message is not None:
                on_message(msg)
            kind = msg.get_type()
            if kind == "MISSION_ITEM_REACHED":
                running = True
                if int(msg.seq) not in res.reached:
                    res.reached.append(int(msg.seq))
                    if not by_time:
                        bar.n = max(bar.n, int(msg.seq))
                        bar.refresh()
            elif kind == "MISSION_CURRENT":
                total = int(msg.total)
                if 0 < total < 65535 and res.total != total:
                    res.total = total
                    if not by_time:
                        bar.total = total
                        bar.refresh()
                state = int(getattr(msg, "mission_state", 0))
                running = running or state == M.MISSION_STATE_ACTIVE
                if state == M.MISSION_STATE_COMPLETE and running and not res.completed:
                    res.completed = True
                    bar.n = bar.total
                    bar.refresh()
                    if stop_on_complete:
                        break
            elif hasattr(msg, "time_boot_ms"):
                res.vehicle_time_s = msg.time_boot_ms / 1000.0
                if by_time:
                    bar.n = min(res.vehicle_time_s, duration_s)
                    bar.refresh()
                else:
                    bar.set_postfix_str(f"t={res.vehicle_time_s:.1f} s")
    finally:
        link.on_statustext = previous_cb
        bar.close()
        res.wall_time_s = time.monotonic() - t0
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="monitor", description=__doc__.split("\n\n")[0])
    ap.add_argument("--timeout", type=float, default=3600.0,
                    help="give up after this many wall seconds (default 3600)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_connection_args(ap)
    args = ap.parse_args(argv)

    def body() -> int:
        link = connect_from_args(args)
        try:
            res = monitor(link, args.timeout, progress=not args.no_progress)
        finally:
            link.close()
        reached = ", ".join(map(str, res.reached)) or "none"
        if res.completed:
            print(f"mission complete in {res.wall_time_s:.1f} s; items reached: {reached}")
            return 0
        print(f"mission not complete after {args.timeout:g} s; items reached: {reached}",
              file=sys.stderr)
        return 1

    return run_tool("monitor", body)


if __name__ == "__main__":
    sys.exit(main())
