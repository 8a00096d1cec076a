"""Start the uploaded plan: MAV_CMD_MISSION_START (the vehicle must be armed in AUTO),
retried until its COMMAND_ACK; optionally set AUTO and arm first.

    python -m gcs_scripts.start [--auto] [--arm] [--connect URL]
"""

from __future__ import annotations

import argparse
import sys

from gcs_scripts.connection import Link, add_connection_args, run_on_vehicle


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="start", description=__doc__.split("\n\n")[0])
    ap.add_argument("--auto", action="store_true", help="set mode AUTO first")
    ap.add_argument("--arm", action="store_true", help="arm first (after --auto)")
    add_connection_args(ap)
    args = ap.parse_args(argv)

    def action(link: Link) -> str:
        if args.auto:
            link.set_mode("AUTO")
        if args.arm:
            link.arm(True)
        link.mission_start()
        return "mission started"

    return run_on_vehicle("start", args, action)


if __name__ == "__main__":
    sys.exit(main())
