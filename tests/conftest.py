"""Shared fixtures, the vehicle stubs, and the test groups.

Groups (markers, registered in pyproject.toml):
- `process`: the test starts processes (roboboat-sitl, roboboat-autopilot, the vehicle
  stubs, the gcs_scripts tools), talks to them over real sockets, or drives a third-party
  client (MAVProxy, MAVSDK). Run alone with `python -m pytest -m process`.
- `slow`: in-process, but seconds per test (full closed-loop runs of the thesis
  scenarios).
- everything else is in-process and fast. `python -m pytest -m "not process"` runs all
  in-process tests; `-m "not process and not slow"` is the quick loop.

The grouping cannot rot: an unmarked test that starts a Python (or roboboat-*, MAVProxy)
process fails here at run time, and tests/test_layout.py checks the source statically.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

os.environ["MAVLINK20"] = "1"
# One numba thread count for the whole session, fixed before anything imports numba:
# sitl.cli sets 1 for its process, and numba refuses a different value once its pool
# runs, so a test session importing sitl.cli must agree whatever the test order.
os.environ["NUMBA_NUM_THREADS"] = "1"
from pymavlink import mavutil

from tests.ftp_vehicle_stub import FtpStub
from tests.mavlink_vehicle_stub import VehicleStub

REPO = Path(__file__).resolve().parents[1]
MISSIONS = REPO / "missions"
#: where a stub or real vehicle is when the test module defines no HOME (ArduPilot SITL's)
DEFAULT_HOME = (47.3977419, 8.5455938, 488.0)
PROCESS_MARK = "process"
# programs whose start makes a test a `process` test (other programs, e.g. a font
# cache helper a library runs once, are not the test's doing)
_PROCESS_PROGRAMS = ("python", "roboboat-", "mavproxy")


# --- the guard ---------------------------------------------------------------------------
def _starts_a_test_process(args: Any) -> bool:
    """Whether Popen(args) starts Python, a roboboat-* program or MAVProxy."""
    if isinstance(args, str | bytes | os.PathLike):
        words = os.fsdecode(args).split()  # a shell command line
        program = words[0] if words else ""
    else:
        program = os.fsdecode(args[0]) if args else ""
    return program == sys.executable or os.path.basename(program).startswith(_PROCESS_PROGRAMS)


@contextlib.contextmanager
def _processes_refused(item: pytest.Item) -> Iterator[None]:
    """While an unmarked test (or its fixtures) runs, starting a process fails it."""
    if item.get_closest_marker(PROCESS_MARK) is not None:
        yield
        return
    original = subprocess.Popen.__init__

    def refuse(self: subprocess.Popen, args: Any, *rest: Any, **kwargs: Any) -> None:
        if not isinstance(args, str | bytes | os.PathLike):
            args = list(args)
        if _starts_a_test_process(args):
            pytest.fail(f"{item.nodeid} starts a process ({args!r}) but is not marked "
                        f"@pytest.mark.{PROCESS_MARK} (see tests/conftest.py)", pytrace=False)
        original(self, args, *rest, **kwargs)

    subprocess.Popen.__init__ = refuse  # type: ignore[method-assign]
    try:
        yield
    finally:
        subprocess.Popen.__init__ = original  # type: ignore[method-assign]


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_setup(item: pytest.Item) -> Iterator[None]:
    with _processes_refused(item):
        yield


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item: pytest.Item) -> Iterator[None]:
    with _processes_refused(item):
        yield


# --- vehicles ------------------------------------------------------------------------------
class RealVehicle:
    """The product itself: roboboat-sitl (lockstep, at `home`, no GPS noise, so the
    autopilot's home is `home` exactly) + roboboat-autopilot, reached over TCP."""

    def __init__(self, tmp: Path, home: tuple[float, float, float] = DEFAULT_HOME) -> None:
        from tests.test_autopilot_process import Stack

        self.stack = Stack(tmp, sitl_args=["--home", ",".join(repr(v) for v in home)])

    def __enter__(self) -> RealVehicle:
        self.stack.start()
        self.stack.wait_prearm_ok()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stack.stop()

    def connect(self, source_system: int = 245, source_component: int = 190):
        """A GCS-side pymavlink connection that has seen the vehicle's heartbeat."""
        conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{self.stack.tcp_port}",
                                          source_system=source_system,
                                          source_component=source_component,
                                          dialect="ardupilotmega")
        assert conn.wait_heartbeat(timeout=5) is not None
        return conn


def _home(request: pytest.FixtureRequest) -> tuple[float, float, float]:
    return getattr(request.module, "HOME", DEFAULT_HOME)


@pytest.fixture(scope="module")
def vehicle_stub(request: pytest.FixtureRequest,
                 tmp_path_factory: pytest.TempPathFactory) -> Iterator[VehicleStub]:
    """tests/mavlink_vehicle_stub.py (the real mission and parameter protocols) in its
    own process, at the test module's HOME, with a fresh persisted-parameters file."""
    with VehicleStub(tmp_path_factory.mktemp("stub") / "params.toml", _home(request)) as stub:
        yield stub


@pytest.fixture(scope="module")
def ftp_stub(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[FtpStub, Path]]:
    """tests/ftp_vehicle_stub.py (the real FTP server) in its own process: (stub, root)."""
    root = tmp_path_factory.mktemp("ftp_root")
    with FtpStub(root) as stub:
        yield stub, root


@pytest.fixture(scope="module", params=["stub", "autopilot"])
def protocol_vehicle(request: pytest.FixtureRequest,
                     tmp_path_factory: pytest.TempPathFactory
                     ) -> Iterator[VehicleStub | RealVehicle]:
    """The GCS-facing protocols as the test stub hosts them and as the real
    roboboat-autopilot (with roboboat-sitl in lockstep) serves them: a test using this
    runs against both."""
    tmp = tmp_path_factory.mktemp(request.param)
    vehicle = (VehicleStub(tmp / "params.toml", _home(request)) if request.param == "stub"
               else RealVehicle(tmp, _home(request)))
    with vehicle as v:
        yield v


# --- data files ----------------------------------------------------------------------------
@pytest.fixture
def mission_copy(tmp_path: Path) -> Path:
    """missions/thesis and missions/tracks copied to tmp_path, so a test can break one
    file and a scenario's relative track path still resolves."""
    shutil.copytree(MISSIONS / "thesis", tmp_path / "thesis")
    shutil.copytree(MISSIONS / "tracks", tmp_path / "tracks")
    return tmp_path


@pytest.fixture(autouse=True)
def _rehearsals_publish_on_a_free_port(monkeypatch: pytest.MonkeyPatch) -> None:
    """A rehearsal's default telemetry endpoint is 7447 + 10 N when free; two test workers
    could both find it free. Tests give every rehearsal a free port instead (tests that
    check the default port call rehearsal.recording themselves)."""
    from rehearsal import rehearse as rehearse_module
    from rehearsal.processes import free_port

    monkeypatch.setattr(rehearse_module, "endpoint_for_run",
                        lambda _instance: f"tcp/127.0.0.1:{free_port('tcp')}")
