"""`roboboat-autopilot`: the onboard autopilot process (docs/links.md).

    roboboat-autopilot [--instance N] [--sim-port 4560] [--tcp-port 5760]
                       [--out udp:HOST:PORT ...] [--no-udp-out] [--params-file FILE]
                       [--log-dir DIR] [--ftp-root DIR]

Started with no arguments it talks to `roboboat-sitl` on 127.0.0.1:4560 and serves
ground stations on UDP 127.0.0.1:14550 (out) and TCP 127.0.0.1:5760, as ArduPilot SITL
does. `--instance N` moves every port by 10 N and makes the system id 1 + N (ArduPilot's
-I), so several boats run on one machine; explicit port options still win, and a
SYSID_THISMAV in the parameters file wins over 1 + N.
The command line only: the process itself is autopilot/runner.py.
"""

from __future__ import annotations

import argparse
import sys

from autopilot.mavlink.gcs_link import parse_endpoint
from autopilot.mavlink.streams import SERIAL_EXTRA_OUT, SERIAL_UDP_OUT
from autopilot.runner import Endpoints, run
from links import gcs as gcs_link
from links import sim as sim_link
from telemetry.options import TelemetryOptionError
from telemetry.options import add_options as add_telemetry_options
from telemetry.options import options_from_args as telemetry_from_args


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="roboboat-autopilot", description=__doc__.split("\n\n")[0])
    a = ap.add_argument
    a("--instance", type=int, default=0, metavar="N",
      help=f"boat N on this machine: ports + 10 N, system id 1 + N (0..{gcs_link.MAX_INSTANCE})")
    a("--sim-host", default="127.0.0.1", help="simulator address (default 127.0.0.1)")
    a("--sim-port", type=int, default=None,
      help=f"simulator UDP port (default {sim_link.DEFAULT_PORT} + 10 N)")
    a("--tcp-port", type=int, default=None,
      help=f"GCS TCP server port (default {gcs_link.DEFAULT_TCP_PORT} + 10 N; 0: any)")
    a("--no-tcp", action="store_true", help="no TCP server")
    a("--out", action="append", default=[], metavar="udp:HOST:PORT",
      help="extra GCS UDP endpoint (repeatable)")
    a("--no-udp-out", action="store_true",
      help="do not send to udp:127.0.0.1:14550 (+ 10 N)")
    a("--params-file", default=None, help="persist parameters here (TOML, created on change)")
    a("--log-dir", default=None, help="write DIR/control.csv and DIR/statustext.csv")
    a("--ftp-root", default=None, help="MAVLink FTP root (default: a temporary directory)")
    add_telemetry_options(ap, "autopilot")
    return ap


def endpoints(args: argparse.Namespace) -> Endpoints:
    """Ports of instance N (ArduPilot's -I: + 10 N each), explicit options winning;
    ValueError names the bad option."""
    n = args.instance
    if not 0 <= n <= gcs_link.MAX_INSTANCE:
        raise ValueError(f"--instance {n}: must be in 0..{gcs_link.MAX_INSTANCE} "
                         "(system id 1 + N <= 255)")
    outs = [] if args.no_udp_out else [(gcs_link.LOOPBACK, gcs_link.udp_out_port_for(n))]
    serials = [SERIAL_UDP_OUT] * len(outs)
    outs += [parse_endpoint(o) for o in args.out]
    serials += [SERIAL_EXTRA_OUT] * len(args.out)
    for option, port in (("--sim-port", args.sim_port), ("--tcp-port", args.tcp_port)):
        if port is not None and not 0 <= port <= gcs_link.MAX_PORT:
            raise ValueError(f"{option} {port}: must be in 0..{gcs_link.MAX_PORT}")
    tcp = gcs_link.tcp_port_for(n) if args.tcp_port is None else args.tcp_port
    return Endpoints(sim_link.port_for(n) if args.sim_port is None else args.sim_port,
                     None if args.no_tcp else tcp, outs, serials)


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        ends = endpoints(args)
        telemetry_opt = telemetry_from_args(args, "autopilot")
    except (ValueError, TelemetryOptionError) as exc:
        ap.error(str(exc))
    return run(ends, instance=args.instance, sim_host=args.sim_host,
               params_file=args.params_file, log_dir=args.log_dir, ftp_root=args.ftp_root,
               telemetry_opt=telemetry_opt)


if __name__ == "__main__":
    sys.exit(main())
