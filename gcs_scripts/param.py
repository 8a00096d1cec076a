"""Get, set, list, save or load the vehicle's parameters (MAVLink parameter protocol).

    python -m gcs_scripts.param get NAME
    python -m gcs_scripts.param set NAME VALUE     (a refused value exits 1 with the reason)
    python -m gcs_scripts.param list [--out FILE]  (NAME VALUE lines, sorted)
    python -m gcs_scripts.param save FILE [--format mavproxy|qgc]
    python -m gcs_scripts.param load FILE

A PARAM_SET is always answered with PARAM_VALUE: the new value, or the old one if the
vehicle refused (out of range); a refusal is reported with the vehicle's STATUSTEXT.
`save` writes MAVProxy's `param save` format, or QGroundControl's for `.params` files or
`--format qgc` (gcs_scripts.param_files). `load` reads either: names this vehicle knows
are set, the others (an ArduRover file's, say) and refused values are listed, not fatal.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path

from gcs_scripts.connection import GcsError, Link, M, add_connection_args, run_on_vehicle
from gcs_scripts.param_files import (
    ParamFile,
    format_for,
    mavproxy_text,
    qgc_text,
    read_param_file,
)
from gcs_scripts.param_files import f32 as _f32

REPLY_TIMEOUT_S = 1.0
RETRIES = 3


class ParamRefusedError(GcsError):
    """The vehicle answered a PARAM_SET with its old value (out of range); says why."""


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
        raise ParamRefusedError(f"param {name} = {value:g} refused, vehicle keeps {got:g} ({why})")
    raise GcsError(f"param {name}: no PARAM_VALUE after {RETRIES} tries"
                   + _latest_text(link))


def list_params(link: Link, timeout_s: float = 10.0) -> dict[str, float]:
    """All parameters' values, by name."""
    return {name: value for name, (value, _t) in read_all(link, timeout_s).items()}


def read_all(link: Link, timeout_s: float = 10.0) -> dict[str, tuple[float, int]]:
    """All parameters: name -> (value, MAV_PARAM_TYPE); missing indices are re-read one
    by one."""
    link.conn.mav.param_request_list_send(link.target_system, link.target_component)
    values: dict[int, tuple[str, tuple[float, int]]] = {}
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
                                        (float(msg.param_value), int(msg.param_type)))
    return dict(sorted(values.values()))


def firmware_version(link: Link) -> str:
    """"MAJOR.MINOR.PATCH" from AUTOPILOT_VERSION, or "" when the vehicle does not say."""
    link.conn.mav.command_long_send(link.target_system, link.target_component,
                                    M.MAV_CMD_REQUEST_MESSAGE, 0,
                                    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    msg = link.recv("AUTOPILOT_VERSION", REPLY_TIMEOUT_S)
    if msg is None:
        return ""
    v = int(msg.flight_sw_version)
    return f"{v >> 24 & 0xFF}.{v >> 16 & 0xFF}.{v >> 8 & 0xFF}"


def save_params(link: Link, path: Path | str, fmt: str | None = None) -> int:
    """Write every parameter to `path` (format by name unless given); returns the count."""
    params = read_all(link)
    fmt = fmt or format_for(path)
    if fmt == "qgc":
        text = qgc_text(params, sysid=link.target_system, compid=link.target_component,
                        version=firmware_version(link))
    else:
        text = mavproxy_text(params)
    Path(path).write_text(text, encoding="utf-8")
    return len(params)


@dataclass
class LoadReport:
    """What `load_params` did with each line of a file."""

    path: str
    format: str
    changed: list[tuple[str, float, float]] = field(default_factory=list)  # name, old, new
    unchanged: int = 0
    unknown: list[str] = field(default_factory=list)  # not parameters of this vehicle
    refused: list[str] = field(default_factory=list)  # the vehicle's reasons
    type_mismatch: list[str] = field(default_factory=list)  # QGC files only

    def lines(self) -> list[str]:
        out = [f"loaded {self.path} ({self.format}): {len(self.changed)} changed, "
               f"{self.unchanged} unchanged"]
        out += [f"changed {n} from {old:g} to {new:g}" for n, old, new in self.changed]
        if self.unknown:
            out.append(f"not parameters of this vehicle ({len(self.unknown)}): "
                       + ", ".join(self.unknown))
        if self.type_mismatch:
            out.append("skipped, type differs from the vehicle's: "
                       + ", ".join(self.type_mismatch))
        out += [f"refused: {why}" for why in self.refused]
        return out


def load_params(link: Link, source: Path | str | ParamFile) -> LoadReport:
    """Set the file's parameters this vehicle has; list the rest (not an error).

    A QGC file saved from another system id is refused whole, as QGroundControl does.
    `source`: a path, or the file already read (so a bad file fails before connecting)."""
    pf = source if isinstance(source, ParamFile) else read_param_file(source)
    vehicle = read_all(link)
    report = LoadReport(pf.path, pf.format)
    if pf.format == "qgc":
        for p in pf.params:
            if p.sysid != link.target_system:
                raise GcsError(f"{pf.path}:{p.line}: saved from system id {p.sysid}, this "
                               f"vehicle is {link.target_system}; nothing loaded")
    for p in pf.params:
        if p.name not in vehicle:
            report.unknown.append(p.name)
            continue
        old, ptype = vehicle[p.name]
        if p.param_type is not None and p.param_type != ptype:
            report.type_mismatch.append(f"{p.name} (file {p.param_type}, vehicle {ptype})")
            continue
        if _f32(p.value) == _f32(old):
            report.unchanged += 1
            continue
        try:
            report.changed.append((p.name, old, set_param(link, p.name, p.value)))
        except ParamRefusedError as exc:
            report.refused.append(str(exc))
    return report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="param", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="action", required=True)
    g = sub.add_parser("get", help="read one parameter")
    g.add_argument("name")
    s = sub.add_parser("set", help="set one parameter")
    s.add_argument("name")
    s.add_argument("value", type=float)
    ls = sub.add_parser("list", help="read them all")
    ls.add_argument("--out", help="also write NAME VALUE lines to this file")
    sv = sub.add_parser("save", help="write them all to a file")
    sv.add_argument("file")
    sv.add_argument("--format", choices=("mavproxy", "qgc"), default=None,
                    help="default: qgc for .params files, else mavproxy")
    ld = sub.add_parser("load", help="set the parameters a file lists")
    ld.add_argument("file")
    for p in (g, s, ls, sv, ld):
        add_connection_args(p)
    args = ap.parse_args(argv)
    loading = None
    if args.action == "load":  # a bad file is refused before any connection is tried
        try:
            loading = read_param_file(args.file)
        except ValueError as exc:
            print(f"param: error: {exc}", file=sys.stderr)
            return 1

    def action(link: Link) -> str:
        if args.action == "get":
            return f"{args.name} {get_param(link, args.name):g}"
        if args.action == "set":
            return f"{args.name} {set_param(link, args.name, args.value):g}"
        if args.action == "save":
            n = save_params(link, args.file, args.format)
            return f"saved {n} parameters to {args.file}"
        if args.action == "load":
            return "\n".join(load_params(link, loading).lines())
        text = "\n".join(f"{k} {v:g}" for k, v in list_params(link).items())
        if args.out:
            Path(args.out).write_text(text + "\n", encoding="utf-8")
        return text

    return run_on_vehicle("param", args, action)


if __name__ == "__main__":
    sys.exit(main())
