"""MAVLink FTP server (autopilot/ftp_server.py) against pymavlink's own MAVFTP client,
over real UDP, with the server in another process (tests/ftp_vehicle_stub.py)."""

from __future__ import annotations

import io
import logging
import os
import random
import struct
import time
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavftp

from autopilot.mavlink.ftp_server import OP_ACK, OP_NAK, OP_TERMINATE_SESSION, crc32_ardupilot

pytestmark = pytest.mark.process  # starts processes (tests/conftest.py)

logging.getLogger().setLevel(logging.WARNING)
TRACK = Path(__file__).resolve().parents[1] / "missions" / "tracks" / "track3_ellipse.toml"


class Recorder:
    """Message hook: every FTP reply header and STATUSTEXT the client link receives."""

    def __init__(self, conn) -> None:
        self.ftp: list[tuple[int, int, bytes]] = []  # (opcode, req_opcode, data)
        self.statustext: list[str] = []
        conn.message_hooks.append(self)

    def __call__(self, _conn, msg) -> None:
        if msg.get_type() == "FILE_TRANSFER_PROTOCOL":
            raw = bytes(msg.payload)
            opcode, size, req_opcode = raw[3], raw[4], raw[5]
            self.ftp.append((opcode, req_opcode, raw[12:12 + size]))
        elif msg.get_type() == "STATUSTEXT":
            self.statustext.append(msg.text)

    def terminate_replies(self) -> list[tuple[int, bytes]]:
        return [(op, data) for op, req, data in self.ftp if req == OP_TERMINATE_SESSION]


@pytest.fixture(scope="module")
def vehicle(ftp_stub):
    """(root, a pymavlink link) to the FTP stub of tests/conftest.py."""
    stub, root = ftp_stub
    conn = stub.connect()
    yield root, conn
    conn.close()


def client(conn) -> mavftp.MAVFTP:
    """pymavlink's client; simple commands (mkdir, rm, crc) only return after
    `idle_detection_time` of silence (3.7 s by default), shortened for a loopback link."""
    settings = mavftp.MAVFTPSettings([
        ("debug", int, 0), ("pkt_loss_tx", int, 0), ("pkt_loss_rx", int, 0),
        ("max_backlog", int, 5), ("burst_read_size", int, 80), ("write_size", int, 80),
        ("write_qsize", int, 5), ("idle_detection_time", float, 0.5),
        ("read_retry_time", float, 0.3), ("retry_time", float, 0.2)])
    return mavftp.MAVFTP(conn, conn.target_system, conn.target_component, settings)


def put(conn, data: bytes, remote: str) -> mavftp.MAVFTPReturn:
    ftp = client(conn)
    ret = ftp.cmd_put(["local", remote], fh=io.BytesIO(data))
    if ret.error_code != mavftp.FtpError.Success:
        return ret
    return ftp.process_ftp_reply("put", timeout=20)


def get(conn, remote: str, local: Path) -> mavftp.MAVFTPReturn:
    ftp = client(conn)
    ftp.cmd_get([remote, str(local)])
    return ftp.process_ftp_reply("get", timeout=20)


@pytest.mark.parametrize("size_b", [1, 239, 10_240])
def test_put_then_get_returns_the_same_bytes(vehicle, tmp_path, size_b):
    root, conn = vehicle
    data = random.Random(size_b).randbytes(size_b)
    assert put(conn, data, f"/blob_{size_b}.bin").error_code == mavftp.FtpError.Success
    # committed at TerminateSession, which the client sends after the last ACK without
    # waiting for an answer (autopilot/mavlink/ftp_server.py): the file appears shortly
    written = root / f"blob_{size_b}.bin"
    deadline = time.monotonic() + 2.0
    while not written.exists() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert written.read_bytes() == data
    local = tmp_path / "back.bin"
    assert get(conn, f"/blob_{size_b}.bin", local).error_code == mavftp.FtpError.Success
    assert local.read_bytes() == data, f"{size_b} B file not byte-exact after get"


def test_list_shows_files_with_sizes_and_directories(vehicle):
    root, conn = vehicle
    (root / "logs").mkdir(exist_ok=True)
    (root / "a.txt").write_bytes(b"12345")
    ftp = client(conn)
    ret = ftp.cmd_list(["/"])
    assert ret.error_code == mavftp.FtpError.Success
    listing = {e.name: (e.is_dir, e.size_b) for e in ret.directory_listing}
    assert listing["a.txt"] == (False, 5)
    assert listing["logs"] == (True, 0)
    missing = ftp.cmd_list(["/no_such_dir"])
    assert missing.error_code == mavftp.FtpError.FileNotFound


def test_mkdir_remove_and_crc32(vehicle):
    root, conn = vehicle
    ftp = client(conn)
    assert ftp.cmd_mkdir(["/newdir"]).error_code == mavftp.FtpError.Success
    assert (root / "newdir").is_dir()
    assert ftp.cmd_mkdir(["/newdir"]).error_code == mavftp.FtpError.FileExists
    data = b"roboboat" * 100
    assert put(conn, data, "/newdir/f.bin").error_code == mavftp.FtpError.Success
    rec = Recorder(conn)
    ftp = client(conn)
    assert ftp.cmd_crc(["/newdir/f.bin"]).error_code == mavftp.FtpError.Success
    crc_replies = [d for op, req, d in rec.ftp if req == 14 and op == OP_ACK]
    (crc,) = struct.unpack("<I", crc_replies[-1])

    def bitwise_crc(buf: bytes) -> int:  # ArduPilot crc_crc32(0, buf): no inversions
        c = 0
        for b in buf:
            c ^= b
            for _ in range(8):
                c = (c >> 1) ^ (0xEDB88320 if c & 1 else 0)
        return c

    assert crc == bitwise_crc(data) == crc32_ardupilot(data)
    assert ftp.cmd_rm(["/newdir/f.bin"]).error_code == mavftp.FtpError.Success
    assert not (root / "newdir" / "f.bin").exists()
    assert ftp.cmd_rm(["/newdir/f.bin"]).error_code == mavftp.FtpError.FileNotFound


def test_refused_track_file_keeps_the_old_content(vehicle):
    root, conn = vehicle
    good = TRACK.read_bytes()
    assert put(conn, good, "/tracks/active.toml").error_code == mavftp.FtpError.Success
    assert (root / "tracks" / "active.toml").read_bytes() == good
    bad = good.replace(b"duration_s = 300.0", b"duration_s = -5.0")
    assert bad != good
    rec = Recorder(conn)
    put(conn, bad, "/tracks/active.toml")
    conn.recv_match(type="STATUSTEXT", blocking=True, timeout=2)
    replies = rec.terminate_replies()
    assert replies and replies[-1][0] == OP_NAK, "the refused write must be NAKed"
    assert replies[-1][1] == bytes([mavftp.FtpError.Fail])
    assert any("refused" in t and "duration_s" in t for t in rec.statustext), rec.statustext
    assert (root / "tracks" / "active.toml").read_bytes() == good


@pytest.mark.parametrize("remote", ["/../escaped.txt", "../../escaped.txt",
                                    "/tracks/../../escaped.txt"])
def test_paths_outside_the_root_are_refused(vehicle, tmp_path, remote):
    root, conn = vehicle
    outside = root.parent / "escaped.txt"
    rec = Recorder(conn)
    ret = put(conn, b"should not land outside", remote)
    assert not outside.exists()
    nak = [d for op, req, d in rec.ftp if op == OP_NAK and req == 6]  # CreateFile
    assert ret.error_code == mavftp.FtpError.FileProtected or nak == [bytes([9])]
    secret = root.parent / "outside_secret.txt"
    secret.write_bytes(b"not yours")
    got = get(conn, "/../outside_secret.txt", tmp_path / "x")
    assert got.error_code == mavftp.FtpError.FileProtected
    assert not (tmp_path / "x").exists()
    assert client(conn).cmd_list(["/.."]).error_code == mavftp.FtpError.FileProtected


def test_a_symlink_out_of_the_root_is_refused(vehicle):
    root, conn = vehicle
    link = root / "link_out"
    if not link.exists():
        link.symlink_to(root.parent, target_is_directory=True)
    put(conn, b"via a symlink", "/link_out/escaped_by_link.txt")
    assert not (root.parent / "escaped_by_link.txt").exists()
