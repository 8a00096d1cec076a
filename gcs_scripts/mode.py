"""Set the vehicle's mode (ArduRover names or numbers: MANUAL 0, AUTO 10, ...) with
MAV_CMD_DO_SET_MODE, retried until its COMMAND_ACK, then confirmed by the heartbeat.

    python -m gcs_scripts.mode AUTO [--connect URL]
"""

from __future__ import annotations

import argparse
import sys

from gcs_scripts.connection import GcsError, add_connection_args, mode_number, run_on_vehicle


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="mode", description=__doc__.split("\n\n")[0])
    ap.add_argument("mode", help="mode name (MANUAL, AUTO, ...) or custom mode number")
    add_connection_args(ap)
    args = ap.parse_args(argv)
    try:  # a bad name is the user's mistake, said before any connection is tried
        number = mode_number(args.mode)
    except GcsError as exc:
        ap.error(str(exc))
    return run_on_vehicle("mode", args,
                          lambda link: f"mode {args.mode.upper()} ({link.set_mode(number)})")


if __name__ == "__main__":
    sys.exit(main())
