"""Send the boat somewhere in GUIDED: MAV_CMD_DO_REPOSITION as QGroundControl sends it
(COMMAND_INT, MAV_FRAME_GLOBAL_INT, the change-mode flag, so a boat in another mode
switches to GUIDED); optionally wait until it is there (MISSION_ITEM_REACHED 0).

    python -m gcs_scripts.goto LAT LON [--speed M/S] [--yaw DEG] [--wait S] [--connect URL]
    python -m gcs_scripts.goto --from-home EAST NORTH ...   (metres from the vehicle's home)
"""

from __future__ import annotations

import argparse
import math
import sys

import pymap3d

from gcs_scripts.connection import GcsError, Link, M, add_connection_args, run_on_vehicle


def target(link: Link, args: argparse.Namespace) -> tuple[float, float]:
    if args.from_home is None:
        return args.lat, args.lon
    home = link.recv("HOME_POSITION", 0.1)
    if home is None:
        link.command_long(M.MAV_CMD_GET_HOME_POSITION)
        home = link.recv("HOME_POSITION", 3.0)
    if home is None:
        raise GcsError("goto --from-home: the vehicle reports no HOME_POSITION")
    lat, lon, _ = pymap3d.enu2geodetic(args.from_home[0], args.from_home[1], 0.0,
                                       home.latitude * 1e-7, home.longitude * 1e-7, 0.0)
    return float(lat), float(lon)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="goto", description=__doc__.split("\n\n")[0])
    ap.add_argument("lat", type=float, nargs="?", help="latitude [deg]")
    ap.add_argument("lon", type=float, nargs="?", help="longitude [deg]")
    ap.add_argument("--from-home", type=float, nargs=2, metavar=("EAST", "NORTH"),
                    help="the target in metres east and north of home instead")
    ap.add_argument("--speed", type=float, default=-1.0,
                    help="speed [m/s] (default: the vehicle's WP_SPEED)")
    ap.add_argument("--yaw", type=float, default=math.nan,
                    help="heading to hold [deg clockwise from north] (default: bow first)")
    ap.add_argument("--wait", type=float, default=0.0, metavar="S",
                    help="wait up to S seconds for the arrival")
    add_connection_args(ap)
    args = ap.parse_args(argv)
    if (args.lat is None) == (args.from_home is None) or (args.lat is None) != (args.lon is None):
        ap.error("give LAT LON or --from-home EAST NORTH")

    def action(link: Link) -> str:
        lat, lon = target(link, args)
        since = len(link.statustext)
        result = link.command_int(M.MAV_CMD_DO_REPOSITION,
                                  (args.speed, M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0.0,
                                   args.yaw), round(lat * 1e7), round(lon * 1e7), 0.0)
        if result != M.MAV_RESULT_ACCEPTED:
            raise link.refused(M.MAV_CMD_DO_REPOSITION, result, since)
        if args.wait > 0.0:
            if link.recv("MISSION_ITEM_REACHED", args.wait, lambda m: m.seq == 0) is None:
                raise GcsError(f"goto: not there within {args.wait:g} s")
            return f"arrived at {lat:.7f} {lon:.7f}"
        return f"going to {lat:.7f} {lon:.7f}"

    return run_on_vehicle("goto", args, action)


if __name__ == "__main__":
    sys.exit(main())
