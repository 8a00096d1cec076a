"""Upload a mission to the vehicle: a QGroundControl `.plan`, a `QGC WPL 110` file
(`.waypoints` / `.txt`) with the mission protocol, or a track / scenario `.toml` with
MAVLink FTP to /tracks/active.toml (the vehicle flies the last thing uploaded).

    python -m gcs_scripts.upload_mission FILE [--connect tcp:127.0.0.1:5760]
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from gcs_scripts.connection import Link, add_connection_args, run_on_vehicle
from gcs_scripts.mission_files import check_mission_suffix, read_mission_file
from gcs_scripts.mission_transfer import upload_items
from gcs_scripts.track_files import track_text_for
from links.gcs import ACTIVE_TRACK_PATH


def read_upload(path: Path | str) -> Callable[[Link], str]:
    """Read and validate a mission file; returns what uploads it (and says so in one
    line). Nothing is sent, nor a connection needed, until the file has passed."""
    path = Path(path)
    check_mission_suffix(path)
    if path.suffix.lower() == ".toml":
        data = track_text_for(path).encode("utf-8")

        def put_track(link: Link) -> str:
            link.ftp_put(data, ACTIVE_TRACK_PATH)
            return f"track {path.name} ({len(data)} B) -> FTP {ACTIVE_TRACK_PATH}"
        return put_track
    items = read_mission_file(path)

    def send_items(link: Link) -> str:
        n = upload_items(link, items)
        return f"mission {path.name}: {n} items (incl. home) accepted"
    return send_items


def upload_file(link: Link, path: Path | str) -> str:
    """Upload by file type; returns a one-line summary (a bad file never reaches the
    vehicle)."""
    return read_upload(path)(link)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="upload_mission", description=__doc__.split("\n\n")[0])
    ap.add_argument("file", help=".plan, .waypoints/.txt (QGC WPL 110), or track .toml")
    add_connection_args(ap)
    args = ap.parse_args(argv)
    if not Path(args.file).is_file():
        ap.error(f"{args.file}: no such file")
    try:  # a bad file is refused before any connection is tried
        send = read_upload(args.file)
    except ValueError as exc:
        print(f"upload_mission: error: {exc}", file=sys.stderr)
        return 1
    return run_on_vehicle("upload_mission", args, send)


if __name__ == "__main__":
    sys.exit(main())
