"""Arm (or disarm) the vehicle: MAV_CMD_COMPONENT_ARM_DISARM, retried until its
COMMAND_ACK, then confirmed by the heartbeat; a refusal prints the vehicle's reason.

    python -m gcs_scripts.arm [--disarm] [--force] [--connect URL]
"""

from __future__ import annotations

import argparse
import sys

from gcs_scripts.connection import Link, add_connection_args, run_on_vehicle


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="arm", description=__doc__.split("\n\n")[0])
    ap.add_argument("--disarm", action="store_true", help="disarm instead")
    ap.add_argument("--force", action="store_true", help="skip pre-arm checks (21196)")
    add_connection_args(ap)
    args = ap.parse_args(argv)

    def action(link: Link) -> str:
        link.arm(not args.disarm, force=args.force)
        return "disarmed" if args.disarm else "armed"

    return run_on_vehicle("arm", args, action)


if __name__ == "__main__":
    sys.exit(main())
