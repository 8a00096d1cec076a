"""Spin one thruster while disarmed, the field-day check: MAV_CMD_DO_MOTOR_TEST, then the
vehicle's report of the largest current that thruster drew (a dead one draws none).

    python -m gcs_scripts.motor_test THRUSTER [--pwm US | --percent P] [--seconds S]
                                     [--connect URL]

THRUSTER is 1..4 (front-starboard, front-port, rear-starboard, rear-port). --percent is
of the half-range about neutral, -100 (full reverse) .. 100 (full forward).
"""

from __future__ import annotations

import argparse
import sys

from gcs_scripts.connection import Link, M, add_connection_args, run_on_vehicle


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="motor_test", description=__doc__.split("\n\n")[0])
    ap.add_argument("thruster", type=int, choices=(1, 2, 3, 4), help="thruster 1..4")
    how = ap.add_mutually_exclusive_group()
    how.add_argument("--pwm", type=float, help="pulse [us], 1100..1900")
    how.add_argument("--percent", type=float, help="-100..100 %% (default 20)")
    ap.add_argument("--seconds", type=float, default=2.0, help="duration (default 2, max 30)")
    add_connection_args(ap)
    args = ap.parse_args(argv)
    if args.pwm is not None:
        kind, value = M.MOTOR_TEST_THROTTLE_PWM, args.pwm
    else:
        kind, value = M.MOTOR_TEST_THROTTLE_PERCENT, 20.0 if args.percent is None else args.percent

    def action(link: Link) -> str:
        since = len(link.statustext)
        link.command_ok(M.MAV_CMD_DO_MOTOR_TEST, (args.thruster, kind, value, args.seconds))
        return link.wait_statustext(f"Motor Test: thruster {args.thruster} done",
                                    args.seconds + 30.0, since)

    return run_on_vehicle("motor_test", args, action)


if __name__ == "__main__":
    sys.exit(main())
