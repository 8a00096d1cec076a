"""Upload a mission to the vehicle: a QGroundControl `.plan`, a `QGC WPL 110` file
(`.waypoints` / `.txt`) with the mission protocol, or a track / scenario `.toml` with
MAVLink FTP to /tracks/active.toml (the vehicle flies the last thing uploaded).

    python -m gcs_scripts.upload_mission FILE [--connect tcp:127.0.0.1:5760]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gcs_scripts.connection import Link, add_connection_args, run_on_vehicle
from gcs_scripts.mission_files import read_mission_file
from gcs_scripts.mission_transfer import upload_items
from gcs_scripts.track_files import track_text_for
from links.gcs import ACTIVE_TRACK_PATH


def upload_file(link: Link, path: Path | str) -> str:
    """Upload by file type; returns a one-line summary. Files are read and validated
    before anything is sent, so a bad file never reaches the vehicle."""
    path = Path(path)
    if path.suffix.lower() == ".toml":
        data = track_text_for(path).encode("utf-8")
        link.ftp_put(data, ACTIVE_TRACK_PATH)
        return f"track {path.name} ({len(data)} B) -> FTP {ACTIVE_TRACK_PATH}"
    items = read_mission_file(path)
    n = upload_items(link, items)
    return f"mission {path.name}: {n} items (incl. home) accepted"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="upload_mission", description=__doc__.split("\n\n")[0])
    ap.add_argument("file", help=".plan, .waypoints/.txt (QGC WPL 110), or track .toml")
    add_connection_args(ap)
    args = ap.parse_args(argv)
    if not Path(args.file).is_file():
        ap.error(f"{args.file}: no such file")
    return run_on_vehicle("upload_mission", args, lambda link: upload_file(link, args.file))


if __name__ == "__main__":
    sys.exit(main())
