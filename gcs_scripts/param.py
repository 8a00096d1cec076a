"""Get, set or list the vehicle's parameters (MAVLink parameter protocol).

    python -m gcs_scripts.param get NAME
    python -m gcs_scripts.param set NAME VALUE     (a refused value exits 1 with the reason)
    python -m gcs_scripts.param list [--out FILE]  (NAME VALUE lines, sorted)

A PARAM_SET is always answered with PARAM_VALUE: the new value, or the old one if the
vehicle refused (out of range); a refusal is reported with the vehicle's STATUSTEXT.
"""

from __future__ import annotations

import argparse
import struct
import sys
from pathlib import Path

from gcs_scripts.connection import GcsError, Link, M, add_connection_args, run_on_vehicle

REPLY_TIMEOUT_S = 1.0
RETRIES = 3


def _f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def _about(name: str):
    """PARAM_VALUE of `name`, or the vehicle's "Unknown param NAME" STATUSTEXT."""
    def match(m) -> bool:
        if m.get_type() == "STATUSTEXT":
            return name in str(m.text) and "nknown" in str(m.text)
        return str(m.param_id).split("\x00", 1)[0] == name
    return match


def get_param(link: Link, name: str) -> float:
    for _ in range(RETRIES):
        link.conn.mav.param_request_read_send(link.target_system, link.target_component,
                                              name.encode("ascii"), -1)
        msg = link.recv(["PARAM_VALUE", "STATUSTEXT"], REPLY_TIMEOUT_S, _about(name))
        if msg is not None and msg.get_type() == "STATUSTEXT":
            raise GcsError(f"param {name}: {msg.text}")
        if msg is not None:
            return float(msg.param_value)
    raise GcsError(f"param {name}: no PARAM_VALUE after {RETRIES} tries (unknown name?)"
                   + _latest_text(link))


def _latest_text(link: Link) -> str:
    return f" ({link.statustext[-1].text})" if link.statustext else ""


def set_param(link: Link, name: str, value: float) -> float:
    """Set and confirm; returns the value now on the vehicle. Raises GcsError when the
    vehicle kept another value (refused: out of range), quoting its reason."""
    since = len(link.statustext)
    for _ in range(RETRIES):
        link.conn.mav.param_set_send(link.target_system, link.target_component,
                                     name.encode("ascii"), float(value),
                                     M.MAV_PARAM_TYPE_REAL32)
        msg = link.recv(["PARAM_VALUE", "STATUSTEXT"], REPLY_TIMEOUT_S, _about(name))
        if msg is None:
            continue
        if msg.get_type() == "STATUSTEXT":
            raise GcsError(f"param {name}: {msg.text}")
        got = float(msg.param_value)
        if got == _f32(float(value)) or got == float(value):
            return got
        link.recv("STATUSTEXT", 0.3)
        why = "; ".join(s.text for s in link.statustext[since:]) or "no reason given"
        raise GcsError(f"param {name} = {value:g} refused, vehicle keeps {got:g} ({why})")
    raise GcsError(f"param {name}: no PARAM_VALUE after {RETRIES} tries"
                   + _latest_text(link))


def list_params(link: Link, timeout_s: float = 10.0) -> dict[str, float]:
    """All parameters; missing indices are re-read one by one."""
    link.conn.mav.param_request_list_send(link.target_system, link.target_component)
    values: dict[int, tuple[str, float]] = {}
    count = None
    while count is None or len(values) < count:
        msg = link.recv("PARAM_VALUE", 1.0 if count is None else 0.5)
        if msg is None:
            if count is None:
                raise GcsError("param list: no PARAM_VALUE within 1 s")
            missing = [i for i in range(count) if i not in values]
            for i in missing[:10]:
                link.conn.mav.param_request_read_send(link.target_system,
                                                      link.target_component, b"", i)
            timeout_s -= 0.5
            if timeout_s <= 0:
                raise GcsError(f"param list: {len(missing)} of {count} never arrived")
            continue
        count = int(msg.param_count)
        values[int(msg.param_index)] = (str(msg.param_id).split("\x00", 1)[0],
                                        float(msg.param_value))
    return dict(sorted(values.values()))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="param", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="action", required=True)
    g = sub.add_parser("get", help="read one parameter")
    g.add_argument("name")
    s = sub.add_parser("set", help="set one parameter")
    s.add_argument("name")
    s.add_argument("value", type=float)
    ls = sub.add_parser("list", help="read them all")
    ls.add_argument("--out", help="also write NAME VALUE lines to this file")
    for p in (g, s, ls):
        add_connection_args(p)
    args = ap.parse_args(argv)

    def action(link: Link) -> str:
        if args.action == "get":
            return f"{args.name} {get_param(link, args.name):g}"
        if args.action == "set":
            return f"{args.name} {set_param(link, args.name, args.value):g}"
        text = "\n".join(f"{k} {v:g}" for k, v in list_params(link).items())
        if args.out:
            Path(args.out).write_text(text + "\n", encoding="utf-8")
        return text

    return run_on_vehicle("param", args, action)


if __name__ == "__main__":
    sys.exit(main())
