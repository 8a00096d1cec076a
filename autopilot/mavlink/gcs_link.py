"""Ground-station side transport: UDP out endpoints and a TCP server, never blocking.

Endpoints (docs/links.md#gcs-link): UDP out to 127.0.0.1:14550 (where
QGroundControl and MAVProxy listen), extra `--out udp:HOST:PORT` endpoints, and a TCP
server (127.0.0.1:5760 by default) accepting any number of clients. Every datagram /
TCP client has its own parser; a reply goes back to the endpoint the request came
from, events go to all. Each link (a UDP out, a TCP client) carries its own stream
rates (`Endpoint.streams`, made by the owner's `new_streams(serial)` when the link
appears; datagrams from another address on a UDP out's socket share that link's).
Nothing here blocks: sockets are non-blocking,
a TCP client that stops reading gets its backlog capped (telemetry is droppable).
Malformed packets (bad CRC, junk bytes) are dropped and counted (`bad_packets`, which
SYS_STATUS reports as errors_comm).
"""

from __future__ import annotations

import os
import socket
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink

M = mavlink
_RECV_BYTES = 65535
TCP_BACKLOG_CAP_BYTES = 1 << 20

@dataclass(eq=False)
class Endpoint:
    """Where a message came from / a reply goes: a UDP peer or a TCP client."""

    kind: str  # "udp" or "tcp"
    sock: socket.socket
    addr: tuple[str, int]
    parser: mavlink.MAVLink = field(repr=False)
    outbuf: bytearray = field(default_factory=bytearray, repr=False)
    closed: bool = False
    #: the n of SRn_ (0 TCP client, 1 UDP out, 2 extra --out) and this link's stream rates
    serial: int = 0
    streams: Any = field(default=None, repr=False)


def _parser() -> mavlink.MAVLink:
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    return p


def parse_endpoint(text: str) -> tuple[str, int]:
    """'udp:HOST:PORT' (or 'HOST:PORT') -> (host, port); ValueError names the text."""
    body = text.removeprefix("udp:")
    host, sep, port = body.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--out {text!r}: expected udp:HOST:PORT")
    return host, int(port)


class GcsLink:
    """All GCS endpoints; `receive()` yields (message, endpoint), `send`/`broadcast`."""

    def __init__(self, udp_outs: list[tuple[str, int]], tcp_port: int | None,
                 sysid: int = 1, compid: int = 1, tcp_host: str = "127.0.0.1", *,
                 udp_serials: list[int] | None = None,
                 new_streams: Callable[[int], Any] | None = None):
        """udp_serials: the SRn_ index of each UDP out (default 1 for all); new_streams:
        makes a new link's stream rates from its serial (None: links carry none)."""
        self.packer = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.bad_packets = 0
        self._new_streams = new_streams
        self._udp: list[Endpoint] = []
        self._udp_peers: dict[tuple[int, tuple[str, int]], Endpoint] = {}
        serials = udp_serials if udp_serials is not None else [1] * len(udp_outs)
        for (host, port), serial in zip(udp_outs, serials, strict=True):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("0.0.0.0" if host not in ("127.0.0.1", "localhost") else "127.0.0.1", 0))
            s.setblocking(False)
            ep = Endpoint("udp", s, (socket.gethostbyname(host), port), _parser(),
                          serial=serial, streams=self._streams_for(serial))
            self._udp.append(ep)
            self._udp_peers[(s.fileno(), ep.addr)] = ep
        self._server: socket.socket | None = None
        self._tcp: list[Endpoint] = []
        if tcp_port is not None:
            srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                srv.bind((tcp_host, tcp_port))
            except OSError as exc:
                srv.close()
                raise OSError(f"TCP server {tcp_host}:{tcp_port}: {exc.strerror}") from exc
            srv.listen(8)
            srv.setblocking(False)
            self._server = srv

    def _streams_for(self, serial: int) -> Any:
        return self._new_streams(serial) if self._new_streams is not None else None

    def links(self) -> list[Endpoint]:
        """The endpoints streams go to: every UDP out and TCP client."""
        return self._udp + self._tcp

    @property
    def tcp_port(self) -> int | None:
        return None if self._server is None else self._server.getsockname()[1]

    @property
    def tcp_clients(self) -> int:
        return len(self._tcp)

    def read_sockets(self) -> list[socket.socket]:
        socks = [ep.sock for ep in self._udp] + [ep.sock for ep in self._tcp]
        return socks + ([self._server] if self._server is not None else [])

    def write_sockets(self) -> list[socket.socket]:
        return [ep.sock for ep in self._tcp if ep.outbuf]

    # --- receive --------------------------------------------------------------------
    def receive(self, readable: list) -> list[tuple[object, Endpoint]]:
        out: list[tuple[object, Endpoint]] = []
        ready = set(readable)
        if self._server is not None and self._server in ready:
            self._accept()
        for ep in self._udp:
            if ep.sock in ready:
                self._read_udp(ep, out)
        for ep in list(self._tcp):
            if ep.sock in ready:
                self._read_tcp(ep, out)
        return out

    def _accept(self) -> None:
        while True:
            try:
                conn, addr = self._server.accept()  # type: ignore[union-attr]
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._tcp.append(Endpoint("tcp", conn, addr, _parser(), serial=0,
                                      streams=self._streams_for(0)))

    def _parse(self, ep: Endpoint, data: bytes, out: list) -> None:
        try:
            msgs = ep.parser.parse_buffer(data) or []
        except mavlink.MAVError:
            self.bad_packets += 1
            return
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                self.bad_packets += 1
            else:
                out.append((msg, ep))

    def _read_udp(self, base: Endpoint, out: list) -> None:
        while True:
            try:
                data, addr = base.sock.recvfrom(_RECV_BYTES)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return  # ICMP unreachable from a previous send: nobody listens there
            key = (base.sock.fileno(), addr)
            ep = self._udp_peers.get(key)
            if ep is None:  # another address on this link's socket: the link's rates
                ep = Endpoint("udp", base.sock, addr, _parser(), serial=base.serial,
                              streams=base.streams)
                self._udp_peers[key] = ep
            self._parse(ep, data, out)

    def _read_tcp(self, ep: Endpoint, out: list) -> None:
        try:
            data = ep.sock.recv(_RECV_BYTES)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop(ep)
            return
        self._parse(ep, data, out)

    def _drop(self, ep: Endpoint) -> None:
        ep.closed = True
        if ep in self._tcp:
            self._tcp.remove(ep)
        ep.sock.close()

    # --- send -----------------------------------------------------------------------
    def _write(self, ep: Endpoint, data: bytes) -> None:
        if ep.closed:
            return
        if ep.kind == "udp":
            try:
                ep.sock.sendto(data, ep.addr)
            except OSError:
                pass  # nobody listening (yet): datagrams are droppable
            return
        if len(ep.outbuf) + len(data) > TCP_BACKLOG_CAP_BYTES:
            return  # the client stopped reading: drop rather than block or grow
        ep.outbuf += data
        self._flush(ep)

    def _flush(self, ep: Endpoint) -> None:
        try:
            n = ep.sock.send(ep.outbuf)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self._drop(ep)
            return
        del ep.outbuf[:n]

    def flush(self) -> None:
        for ep in list(self._tcp):
            if ep.outbuf:
                self._flush(ep)

    def send(self, ep: Endpoint, msgs: list) -> None:
        for msg in msgs:
            self._write(ep, msg.pack(self.packer))

    def broadcast(self, msgs: list, skip: Endpoint | None = None) -> None:
        """To every --out and TCP client; `skip`: not to that endpoint (the sender a reply
        already went to)."""
        targets = [ep for ep in self._udp + self._tcp if ep is not skip]
        for msg in msgs:
            data = msg.pack(self.packer)
            for ep in targets:
                self._write(ep, data)

    def close(self) -> None:
        for ep in self._udp + self._tcp:
            ep.sock.close()
        if self._server is not None:
            self._server.close()
