"""Return: mode RTL (to the nearest rally point or home, at RTL_SPEED, then loiter) or,
with --smart, SMART_RTL (back along the way it came); optionally wait for the vehicle's
"Reached destination".

    python -m gcs_scripts.rtl [--smart] [--wait S] [--connect URL]
"""

from __future__ import annotations

import argparse
import sys

from gcs_scripts.connection import Link, add_connection_args, run_on_vehicle


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="rtl", description=__doc__.split("\n\n")[0])
    ap.add_argument("--smart", action="store_true", help="SMART_RTL instead of RTL")
    ap.add_argument("--wait", type=float, default=0.0, metavar="S",
                    help="wait up to S seconds for the arrival")
    add_connection_args(ap)
    args = ap.parse_args(argv)
    mode = "SMART_RTL" if args.smart else "RTL"

    def action(link: Link) -> str:
        since = len(link.statustext)
        number = link.set_mode(mode)
        if args.wait > 0.0:
            link.wait_statustext("Reached destination", args.wait, since)
            return f"mode {mode} ({number}): reached destination"
        return f"mode {mode} ({number})"

    return run_on_vehicle("rtl", args, action)


if __name__ == "__main__":
    sys.exit(main())
