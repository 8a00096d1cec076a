"""Download the vehicle's mission and write it as a QGroundControl `.plan` or a
`QGC WPL 110` file (chosen by the output's extension: .plan, else WPL).

    python -m gcs_scripts.download_mission OUT.plan|OUT.waypoints [--connect URL]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gcs_scripts.connection import Link, add_connection_args, run_on_vehicle
from gcs_scripts.mission_files import write_plan, write_wpl
from gcs_scripts.mission_transfer import download_items


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="download_mission", description=__doc__.split("\n\n")[0])
    ap.add_argument("out", help="output file: .plan (QGroundControl) or .waypoints/.txt")
    add_connection_args(ap)
    args = ap.parse_args(argv)
    out = Path(args.out)
    if not out.parent.is_dir():
        ap.error(f"{out}: directory {out.parent} does not exist")

    def action(link: Link) -> str:
        items = download_items(link)
        if not items:
            raise ValueError("the vehicle returned no items (not even home)")
        (write_plan if out.suffix.lower() == ".plan" else write_wpl)(out, items)
        return f"{len(items)} items (incl. home) -> {out}"

    return run_on_vehicle("download_mission", args, action)


if __name__ == "__main__":
    sys.exit(main())
