"""`roboboat-autopilot`: the onboard autopilot process (docs/links.md).

    roboboat-autopilot [--instance N] [--sim-port 4560] [--tcp-port 5760]
                       [--out udp:HOST:PORT ...] [--no-udp-out] [--params-file FILE]
                       [--log-dir DIR] [--ftp-root DIR]

Started with no arguments it talks to `roboboat-sitl` on 127.0.0.1:4560 and serves
ground stations on UDP 127.0.0.1:14550 (out) and TCP 127.0.0.1:5760, as ArduPilot SITL
does. `--instance N` moves every port by 10 N and makes the system id 1 + N (ArduPilot's
-I), so several boats run on one machine; explicit port options still win, and a
SYSID_THISMAV in the parameters file wins over 1 + N.
One thread, one select() over every socket with a short timeout: the process
answers GCS traffic while the simulator link is idle or gone, and a fast lockstep run
never starves the ground stations (nor floods them: streams run on the wall clock).
Sim frames are answered as soon as they arrive (the control path uses sim time only).
SIGINT/SIGTERM stop cleanly (logs flushed). Prints one `READY ...` line on stdout
when all sockets are open (tests and the rehearsal wait for it).
"""

from __future__ import annotations

import argparse
import select
import signal
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from autopilot.core.params import (
    ParamFileError,
    ParamRangeError,
    ParamStore,
    ParamTableError,
)
from autopilot.mavlink.gcs_link import GcsLink, parse_endpoint
from autopilot.mavlink.server import VehicleServer
from autopilot.mavlink.streams import SERIAL_EXTRA_OUT, SERIAL_UDP_OUT
from autopilot.sim_client import SimClient
from autopilot.sim_params import SimParamRelay, sim_param_specs
from autopilot.telemetry_out import AutopilotTelemetry
from autopilot.telemetry_out import start as start_telemetry
from autopilot.vehicle.control_log import ControlLog
from links import gcs as gcs_link
from links import sim as sim_link
from telemetry.options import TelemetryOptionError
from telemetry.options import add_options as add_telemetry_options
from telemetry.options import options_from_args as telemetry_from_args

SELECT_TIMEOUT_S = 0.005  # longest wait: GCS replies and timers are never later
TICK_PERIOD_S = 0.01  # protocol timers / streams check period [wall s]
LOG_FLUSH_PERIOD_S = 1.0
SIM_ALIVE_TIMEOUT_S = 1.5  # lockstep waiting re-sends the t = 0 frame at 10 Hz


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="roboboat-autopilot", description=__doc__.splitlines()[0])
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


@dataclass(frozen=True)
class Endpoints:
    """Where this instance talks: sim link port, TCP server, UDP outs with their SRn_."""

    sim_port: int
    tcp_port: int | None
    udp_outs: list[tuple[str, int]]
    udp_serials: list[int]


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
    n, outs = args.instance, ends.udp_outs
    try:
        params = ParamStore.from_table(persist_path=args.params_file,
                                       defaults={"SYSID_THISMAV": gcs_link.sysid_for(n)},
                                       extra_specs=sim_param_specs())
    except (ParamTableError, ParamFileError, ParamRangeError) as exc:
        print(f"roboboat-autopilot: {exc}", file=sys.stderr)
        return 2
    for warning in params.load_warnings:
        print(f"roboboat-autopilot: warning: {warning}", file=sys.stderr)
    sysid = int(params["SYSID_THISMAV"])
    tmp = None
    if args.ftp_root is None:
        tmp = tempfile.TemporaryDirectory(prefix="roboboat-ftp-")
    ftp_root = Path(args.ftp_root or tmp.name)  # type: ignore[union-attr]
    log = ControlLog(args.log_dir) if args.log_dir else None
    server = VehicleServer(params, sysid=sysid, log=log, ftp_root=ftp_root)
    try:
        gcs = GcsLink(outs, ends.tcp_port, sysid=sysid, udp_serials=ends.udp_serials,
                      new_streams=server.new_link_streams)
    except OSError as exc:
        print(f"roboboat-autopilot: {exc}", file=sys.stderr)
        if log is not None:
            log.close()
        if tmp is not None:
            tmp.cleanup()
        return 2
    sim = SimClient(args.sim_host, ends.sim_port, sysid=sysid)
    relay = SimParamRelay(params, sim, server.vehicle.statustext)
    tel = start_telemetry(telemetry_opt, server.vehicle, sysid, n)
    if tel is not None:
        server.event_hooks.append(tel.events)

    stop: list[str] = []
    signal.signal(signal.SIGTERM, lambda s, _f: stop.append(signal.Signals(s).name))
    signal.signal(signal.SIGINT, lambda s, _f: stop.append(signal.Signals(s).name))
    print(f"READY tcp={gcs.tcp_port} sim={args.sim_host}:{ends.sim_port} "
          f"udp_out={','.join(f'{h}:{p}' for h, p in outs) or '-'} "
          f"ftp={'on' if server.ftp is not None else 'off'} sysid={sysid}", flush=True)
    try:
        run_loop(server, sim, gcs, log, stop, relay, tel)
    finally:
        if tel is not None:
            tel.pub.close()
        if log is not None:
            log.close()
        gcs.close()
        sim.close()
        if tmp is not None:
            tmp.cleanup()
    print(f"roboboat-autopilot: stopped ({stop[0] if stop else 'end'}); "
          f"frames {sim.frames_received}, malformed GCS packets {gcs.bad_packets}",
          file=sys.stderr)
    return 0


def run_loop(server: VehicleServer, sim: SimClient, gcs: GcsLink, log: ControlLog | None,
             stop: list[str], relay: SimParamRelay | None = None,
             tel: AutopilotTelemetry | None = None) -> None:
    """select() over all sockets; frames first (lockstep latency), then GCS, then timers."""
    next_tick = next_flush = 0.0
    vehicle = server.vehicle
    while not stop:
        rlist = [sim.sock, *gcs.read_sockets()]
        try:
            readable, _, _ = select.select(rlist, gcs.write_sockets(), [], SELECT_TIMEOUT_S)
        except InterruptedError:
            continue
        now = time.monotonic()
        if sim.sock in readable:
            for frame in sim.receive(now):
                vehicle.sim_alive = True
                pwm = vehicle.on_frame(frame)
                if pwm is not None:
                    sim.send_actuators(frame.time_usec, pwm, vehicle.outputs_live)
                    if tel is not None:  # after the answer: never delays the sitl
                        tel.frame(frame.time_usec)
        for msg, ep in gcs.receive(readable):
            gcs.send(ep, server.handle(msg, now, ep.streams))
        if now >= next_tick:
            next_tick = now + TICK_PERIOD_S
            vehicle.sim_alive = sim.alive(now, SIM_ALIVE_TIMEOUT_S)
            server.comm_errors = gcs.bad_packets
            sim.tick(now)
            if relay is not None:
                relay.tick(now)
            gcs.broadcast(server.tick(now))
            send_streams(server, gcs, now)
        events = server.take_broadcasts()
        if events:
            gcs.broadcast(events)
        gcs.flush()
        if log is not None and now >= next_flush:
            next_flush = now + LOG_FLUSH_PERIOD_S
            log.flush()


def send_streams(server: VehicleServer, gcs: GcsLink, now: float) -> None:
    """Each link's due messages (its streams, the parameter list it asked for); a
    message due on several links is built once."""
    built: dict[int, object] = {}
    own = server.link_messages(now)
    for ep in gcs.links():
        batch = own.get(ep.streams, [])
        for msg_id in ep.streams.due(now):
            if msg_id not in built:
                built[msg_id] = server.stream_message(msg_id, now)
            if built[msg_id] is not None:
                batch.append(built[msg_id])
        if batch:
            gcs.send(ep, batch)


if __name__ == "__main__":
    sys.exit(main())
