"""Pause: mode HOLD, as QGroundControl's pause button does for a boat. This vehicle
keeps its position and heading in HOLD (an ArduRover boat would drift).

    python -m gcs_scripts.hold [--continue] [--connect URL]

--continue instead sends MAV_CMD_DO_PAUSE_CONTINUE 1 (carry on in the current mode);
without it, a running AUTO mission resumes when the mode is set to AUTO again.
"""

from __future__ import annotations

import argparse
import sys

from gcs_scripts.connection import Link, M, add_connection_args, run_on_vehicle


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hold", description=__doc__.split("\n\n")[0])
    ap.add_argument("--continue", dest="resume", action="store_true",
                    help="DO_PAUSE_CONTINUE 1 instead of mode HOLD: carry on with a plan "
                         "paused in its own mode (DO_PAUSE_CONTINUE 0). It does not leave "
                         "HOLD, which has nothing to continue: set AUTO again for that")
    add_connection_args(ap)
    args = ap.parse_args(argv)

    def action(link: Link) -> str:
        if args.resume:
            link.command_ok(M.MAV_CMD_DO_PAUSE_CONTINUE, (1.0,))
            return "continuing"
        return f"mode HOLD ({link.set_mode('HOLD')})"

    return run_on_vehicle("hold", args, action)


if __name__ == "__main__":
    sys.exit(main())
