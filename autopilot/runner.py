"""The autopilot process once its options are parsed (`roboboat-autopilot`,
autopilot/cli.py): the parameter store, the vehicle and its MAVLink server, the ground
station and simulator links, the SIM_* relay and the telemetry edge, and the loop.

One thread, one select() over every socket with a short timeout: the process answers
GCS traffic while the simulator link is idle or gone, and a fast lockstep run never
starves the ground stations (nor floods them: streams run on the wall clock). Sim frames
are answered as soon as they arrive (the control path uses sim time only). SIGINT and
SIGTERM stop cleanly (logs flushed). Prints one `READY ...` line on stdout when all
sockets are open (tests and the rehearsal wait for it).
"""

from __future__ import annotations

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
from autopilot.mavlink.gcs_link import GcsLink
from autopilot.mavlink.server import VehicleServer
from autopilot.sim_client import SimClient
from autopilot.sim_params import SimParamRelay, sim_param_specs
from autopilot.telemetry_out import AutopilotTelemetry
from autopilot.telemetry_out import start as start_telemetry
from autopilot.vehicle.control_log import ControlLog
from links import gcs as gcs_link
from telemetry.options import TelemetryOptions

SELECT_TIMEOUT_S = 0.005  # longest wait: GCS replies and timers are never later
TICK_PERIOD_S = 0.01  # protocol timers / streams check period [wall s]
LOG_FLUSH_PERIOD_S = 1.0
SIM_ALIVE_TIMEOUT_S = 1.5  # lockstep waiting re-sends the t = 0 frame at 10 Hz


@dataclass(frozen=True)
class Endpoints:
    """Where this instance talks: sim link port, TCP server, UDP outs with their SRn_."""

    sim_port: int
    tcp_port: int | None
    udp_outs: list[tuple[str, int]]
    udp_serials: list[int]


def run(ends: Endpoints, *, instance: int, sim_host: str, params_file: str | None,
        log_dir: str | None, ftp_root: str | None,
        telemetry_opt: TelemetryOptions) -> int:
    """Start everything, run until SIGINT/SIGTERM; the process's exit status."""
    n, outs = instance, ends.udp_outs
    try:
        params = ParamStore.from_table(persist_path=params_file,
                                       defaults={"SYSID_THISMAV": gcs_link.sysid_for(n)},
                                       extra_specs=sim_param_specs())
    except (ParamTableError, ParamFileError, ParamRangeError) as exc:
        print(f"roboboat-autopilot: {exc}", file=sys.stderr)
        return 2
    for warning in params.load_warnings:
        print(f"roboboat-autopilot: warning: {warning}", file=sys.stderr)
    sysid = int(params["SYSID_THISMAV"])
    tmp = None
    if ftp_root is None:
        tmp = tempfile.TemporaryDirectory(prefix="roboboat-ftp-")
    ftp_root = Path(ftp_root or tmp.name)  # type: ignore[union-attr]
    log = ControlLog(log_dir) if log_dir else None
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
    sim = SimClient(sim_host, ends.sim_port, sysid=sysid)
    relay = SimParamRelay(params, sim, server.vehicle.statustext)
    tel = start_telemetry(telemetry_opt, server.vehicle, sysid, n)
    if tel is not None:
        server.event_hooks.append(tel.events)

    stop: list[str] = []
    signal.signal(signal.SIGTERM, lambda s, _f: stop.append(signal.Signals(s).name))
    signal.signal(signal.SIGINT, lambda s, _f: stop.append(signal.Signals(s).name))
    print(f"READY tcp={gcs.tcp_port} sim={sim_host}:{ends.sim_port} "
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
            echoes = server.take_param_echoes()
            if echoes:  # an accepted PARAM_SET: the other ground stations hear it too
                gcs.broadcast(echoes, skip=ep)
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


