"""Several boats on one machine (docs/links.md#programs, docs/rehearsal.md#fleets):
`--instance N` moves every port by 10 N and makes the system id 1 + N, as ArduPilot's
-I; two boats fly missions at once without cross-talk; gcs_scripts.fleet shows a line
per boat; roboboat-rehearse takes a fleet file and reports per boat.

Process tests pass explicit free ports (which win over the instance's), so they never
take 5760 / 14550 from a ground station on this machine.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest

from autopilot.cli import build_parser as autopilot_parser
from autopilot.cli import endpoints
from gcs_scripts.connection import M, connect
from gcs_scripts.fleet import LOST_S, BoatStatus
from gcs_scripts.fleet import mode_names as fleet_mode_names
from gcs_scripts.mission_transfer import upload_items
from rehearsal.fleet import FleetFileError, boat_argv, load_fleet
from rehearsal.processes import ProcessGroup
from rehearsal.rehearse import rehearse
from rehearsal.stack import start_stack, wait_ready
from sitl.options import OptionError, options_from_args
from tests.mavlink_vehicle_stub import REPO
from tests.test_gcs_scripts import local_mission

TRACKS = REPO / "missions" / "tracks"
SITL_HOME = (46.45, 6.6, 372.0)  # roboboat-sitl's default --home


# --- ports and system ids ------------------------------------------------------------------
def test_instance_n_moves_every_autopilot_port_by_10n_and_explicit_ports_win():
    e = endpoints(autopilot_parser().parse_args(["--instance", "2"]))
    assert (e.sim_port, e.tcp_port, e.udp_outs, e.udp_serials) == (
        4580, 5780, [("127.0.0.1", 14570)], [1])
    e = endpoints(autopilot_parser().parse_args(
        ["--instance", "2", "--sim-port", "9000", "--tcp-port", "0", "--no-udp-out",
         "--out", "udp:10.0.0.2:14600"]))
    assert (e.sim_port, e.tcp_port, e.udp_outs, e.udp_serials) == (
        9000, 0, [("10.0.0.2", 14600)], [2])
    assert endpoints(autopilot_parser().parse_args([])).tcp_port == 5760
    with pytest.raises(ValueError, match=r"--instance 255: must be in 0\.\.254"):
        endpoints(autopilot_parser().parse_args(["--instance", "255"]))


def test_instance_n_moves_the_sitl_port_and_an_explicit_port_wins(monkeypatch):
    # sitl.cli sets NUMBA_NUM_THREADS when imported; keep it out of later tests' numba
    # (monkeypatch.delenv of an absent name records nothing to undo, so set it first:
    # teardown then restores the environment as it was)
    monkeypatch.setenv("NUMBA_NUM_THREADS", "1")
    monkeypatch.delenv("NUMBA_NUM_THREADS")
    from sitl.cli import build_parser as sitl_parser

    def opts(*argv: str):
        return options_from_args(sitl_parser().parse_args(list(argv)))

    assert (opts().sim_port, opts("--instance", "3").sim_port) == (4560, 4590)
    assert opts("--instance", "3", "--sim-port", "7000").sim_port == 7000
    with pytest.raises(OptionError, match="--instance -1"):
        opts("--instance", "-1")


def test_the_fleet_line_shows_mode_state_position_speed_battery_and_item():
    boat = BoatStatus("tcp:127.0.0.1:5770", 2)
    armed = M.MAV_MODE_FLAG_SAFETY_ARMED | M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    for msg in (M.MAVLink_heartbeat_message(11, 3, armed, 10, 4, 3),
                M.MAVLink_global_position_int_message(0, 464500123, 66000456, 0, 0, 0, 0, 0, 0),
                M.MAVLink_vfr_hud_message(1.02, 1.02, 90, 10, 372.0, 0.0),
                M.MAVLink_battery_status_message(0, 0, 0, 2500, [16000] + [65535] * 9, 100,
                                                 480, 2000, 97, 0, 1, [0] * 4, 0, 0),
                M.MAVLink_mission_current_message(3, 5, M.MISSION_STATE_ACTIVE, 0)):
        boat.update(msg, 10.0, fleet_mode_names())
    assert boat.line(10.5).split() == ["2", "AUTO", "armed", "46.4500123", "6.6000456",
                                       "1.02", "m/s", "97", "%", "3/5"]
    assert boat.line(10.0 + LOST_S + 0.1).split()[2] == "lost"
    assert BoatStatus("u", 3).line(0.0).split() == ["3", "-", "-", "-", "-", "-", "-", "-"]


# --- fleet files ---------------------------------------------------------------------------
def write_fleet(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "fleet.toml"
    path.write_text(body)
    return path


LINE = (TRACKS / "track5_line.toml").as_posix()
CIRCLE = (TRACKS / "track4_circle.toml").as_posix()


def test_a_fleet_file_gives_each_boat_its_instance_name_and_options(tmp_path):
    boats = load_fleet(write_fleet(tmp_path, f'''
        [[boat]]
        mission = "{LINE}"
        [[boat]]
        mission = "{CIRCLE}"
        name = "bravo"
        instance = 5
        seed = 2
        duration = 3.5
        sim = "--current 0.2,45"
        sensors = "rtk"
        '''))
    assert [(b.name, b.instance) for b in boats] == [("boat0", 0), ("bravo", 5)]
    argv = boat_argv(boats[1], tmp_path / "out", ["--no-figures"])
    assert argv[1:] == ["-m", "rehearsal.rehearse", CIRCLE, "--out",
                        str(tmp_path / "out" / "bravo"), "--instance", "5", "--no-figures",
                        "--seed", "2", "--duration", "3.5", "--sim=--current 0.2,45",
                        "--sensors", "rtk"]


@pytest.mark.parametrize(("body", "message"), [
    ('[[boat]]\nmision = "x"\n', "unknown key 'boat[0].mision' (did you mean 'mission'?)"),
    ("title = 1\n", "unknown top-level key 'title'"),
    (f'[[boat]]\nmission = "{LINE}"\n[[boat]]\nmission = "{LINE}"\ninstance = 0\n',
     "boat[1]: instance 0 is used by boat [0] too"),
    (f'[[boat]]\nmission = "{LINE}"\nname = "a"\n[[boat]]\nmission = "{LINE}"\n'
     'name = "a"\n', "boat[1]: name 'a' is used by boat [0] too"),
    ('[[boat]]\nmission = "nowhere.toml"\n', "field 'boat[0].mission':"),
    (f'[[boat]]\nmission = "{LINE}"\nname = "../up"\n', "is not a folder name"),
    (f'[[boat]]\nmission = "{LINE}"\ninstance = 300\n', "300 is outside [0, 254]"),
    (f'[[boat]]\nmission = "{LINE}"\nduration = 0\n', "must be > 0.0 s"),
    (f'[[boat]]\nmission = "{LINE}"\nsensors = "gps"\n', "unknown sensor profile 'gps'"),
])
def test_a_bad_fleet_file_is_refused_naming_the_file_and_field(tmp_path, body, message):
    path = write_fleet(tmp_path, body)
    with pytest.raises(FleetFileError) as err:
        load_fleet(path)
    assert str(err.value).startswith(str(path)) and message in str(err.value), str(err.value)


# --- two boats at once ---------------------------------------------------------------------
MISSIONS_ENU_M = [[(8.0, 0.0), (8.0, 6.0), (0.0, 6.0)], [(-6.0, 0.0), (-6.0, -6.0)]]


def final_local_position(link, timeout_s: float = 60.0) -> tuple[float, float]:
    """Wait for the mission to complete; the boat's ENU position then."""
    done = link.recv("MISSION_CURRENT", timeout_s,
                     lambda m: m.mission_state == M.MISSION_STATE_COMPLETE)
    assert done is not None, "mission did not complete"
    pos = link.recv("LOCAL_POSITION_NED", 5.0)
    return pos.y, pos.x


@pytest.mark.process
def test_two_boats_fly_missions_at_once_each_on_its_own_ports_and_system_id(tmp_path):
    with ProcessGroup() as group:
        stacks = [start_stack(group, tmp_path / f"boat{n}", ["--no-noise"], realtime=False,
                              speed=1.0, instance=n) for n in (0, 1)]
        ports = [wait_ready(s) for s in stacks]
        assert len({*ports, *(s.sim_port for s in stacks)}) == 4  # no port shared
        links = [connect(f"tcp:127.0.0.1:{p}", 30.0) for p in ports]
        try:
            assert [link.target_system for link in links] == [1, 2]  # 1 + N
            # a command for boat 2 sent on boat 1's link is not boat 1's business
            links[0].conn.mav.command_long_send(2, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1,
                                                0, 0, 0, 0, 0, 0)
            assert links[0].recv("COMMAND_ACK", 0.5) is None
            for link, points in zip(links, MISSIONS_ENU_M, strict=True):
                upload_items(link, local_mission(points, home=SITL_HOME))
                assert link.wait_ready_to_arm(20.0)
            for link in links:
                link.set_mode("AUTO")
                link.arm()
            fleet = subprocess.run(
                [sys.executable, "-m", "gcs_scripts.fleet", "--period", "0.5", "--count", "3",
                 *(a for p in ports for a in ("--connect", f"tcp:127.0.0.1:{p}"))],
                cwd=REPO, capture_output=True, text=True, timeout=30)
            ends = [final_local_position(link) for link in links]
            for link, n in zip(links, (1, 2), strict=True):  # all each link heard
                heard = {m.get_srcSystem() for m in [link.conn.recv_match(blocking=True,
                                                                          timeout=0.2)
                                                     for _ in range(20)] if m is not None}
                assert heard == {n}
        finally:
            for link in links:
                link.close()
    assert fleet.returncode == 0, fleet.stderr
    last = fleet.stdout.splitlines()[-3:]  # the last update: header + one line per boat
    assert last[0].split()[:3] == ["sysid", "mode", "state"]
    rows = [line.split() for line in last[1:]]
    assert [r[0] for r in rows] == ["1", "2"]
    assert all(r[1] == "AUTO" and r[2] == "armed" and "%" in r for r in rows), last
    assert all(r[-1].endswith(f"/{len(p) + 1}") for r, p in zip(rows, MISSIONS_ENU_M,
                                                                 strict=True)), last
    for (x, y), points in zip(ends, MISSIONS_ENU_M, strict=True):  # each at its own end
        assert math.hypot(x - points[-1][0], y - points[-1][1]) < 1.0, (x, y)


@pytest.mark.process
def test_a_fleet_file_rehearses_two_boats_at_once_and_each_matches_its_solo_run(tmp_path):
    fleet = write_fleet(tmp_path, f'''
        [[boat]]
        mission = "{LINE}"
        name = "alpha"
        duration = 3.0
        [[boat]]
        mission = "{CIRCLE}"
        name = "bravo"
        duration = 3.0
        ''')
    out = tmp_path / "fleet"
    run = subprocess.run([sys.executable, "-m", "rehearsal.rehearse", str(fleet), "--out",
                          str(out), "--no-figures"], cwd=REPO, capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    rows = {r["name"]: r for r in json.loads((out / "fleet.json").read_text())["boats"]}
    assert [(rows[n]["instance"], rows[n]["sysid"]) for n in ("alpha", "bravo")] == [
        (0, 1), (1, 2)]
    for name in ("alpha", "bravo"):  # each flew its own track (on the GNSS EKF)
        metrics = json.loads((out / name / "metrics.json").read_text())
        assert metrics["sim_time_s"] == pytest.approx(3.0, abs=0.011)
        assert metrics["e_xy_m"]["mean"] < 0.5
    assert "| bravo | 1 | 2 | track4_circle.toml |" in (out / "fleet.md").read_text()
    assert run.stdout.splitlines()[-1] == "fleet: 2 of 2 boats rehearsed"
    # a boat flown beside another flies exactly as it does alone (lockstep, one seed)
    t0 = time.monotonic()
    solo = rehearse(CIRCLE, tmp_path / "solo", duration_s=3.0, figures=False)
    assert time.monotonic() - t0 < 60
    fleet_m = json.loads((out / "bravo" / "metrics.json").read_text())
    for key in ("e_xy_m", "e_psi_deg", "samples"):
        assert fleet_m[key] == solo.metrics[key], key
