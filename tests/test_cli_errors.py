"""Bad input on the command lines: a clear message that names the file or option at
fault, a non-zero exit, no traceback and nothing written (found by a newcomer's sweep of
every console script)."""

from __future__ import annotations

from pathlib import Path

import pytest

from autopilot.cli import main as autopilot_main
from rehearsal.offline import main as offline_main
from rehearsal.processes import free_port
from rehearsal.rehearse import main as rehearse_main
from rehearsal.thesis_table import main as thesis_table_main
from viewer.cli import main as view_main

REPO = Path(__file__).resolve().parents[1]
SIM8 = str(REPO / "missions" / "thesis" / "sim8.toml")
TRACK = str(REPO / "missions" / "tracks" / "track2_lemniscate.toml")


def _refused(main, argv: list[str], capsys) -> tuple[int, str]:
    """(exit status, stderr) of main(argv); argparse's own errors exit via SystemExit."""
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err


@pytest.mark.parametrize(("argv", "message"), [
    ([SIM8, "--duration", "0"], "--duration: '0': must be > 0"),
    ([SIM8, "--duration", "-5"], "--duration: '-5': must be a finite number >= 0"),
    ([TRACK], "track2_lemniscate.toml: a track file, not a scenario"),
])
def test_roboboat_offline_names_the_bad_option_or_file(argv, message, tmp_path, capsys):
    code, err = _refused(offline_main, [*argv, "--out", str(tmp_path / "out")], capsys)
    assert code == 2 and message in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("argv", "message"), [
    (["--dir", "/nonexistent"], "/nonexistent/sim1.toml: cannot read"),
    (["--jobs", "0"], "--jobs: '0': must be >= 1"),
])
def test_roboboat_thesis_table_names_the_bad_option_or_folder(argv, message, tmp_path,
                                                               capsys):
    code, err = _refused(thesis_table_main, [*argv, "--out", str(tmp_path / "out")], capsys)
    assert code == 2 and message in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("argv", "code", "message"), [
    (["README.md"], 1, "README.md: not a mission file: expected a QGC .plan"),
    ([SIM8, "--timeout", "0"], 2, "--timeout 0.0: must be > 0 s of wall clock"),
])
def test_roboboat_rehearse_names_the_bad_option_or_file(argv, code, message, tmp_path,
                                                         capsys):
    argv = [str(REPO / a) if a == "README.md" else a for a in argv]
    got, err = _refused(rehearse_main, [*argv, "--out", str(tmp_path / "out")], capsys)
    assert got == code and message in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("option", ["--tcp-port", "--sim-port"])
def test_roboboat_autopilot_refuses_a_port_outside_16_bits(option, capsys):
    code, err = _refused(autopilot_main, [option, "99999"], capsys)
    assert code == 2 and f"{option} 99999: must be in 0..65535" in err


@pytest.mark.parametrize(("tool", "argv", "code", "message"), [
    ("mode", ["BOGUS"], 2, "unknown mode 'BOGUS' (known: ACRO, AUTO"),
    ("param", ["load", "/nonexistent.parm"], 1, "/nonexistent.parm: cannot read"),
    ("upload_mission", [str(REPO / "README.md")], 1, "README.md: not a mission file"),
])
def test_ground_station_tools_refuse_bad_arguments_before_connecting(tool, argv, code,
                                                                      message, capsys):
    """Nothing listens at the URL given: the tool must have refused before trying it."""
    module = __import__(f"gcs_scripts.{tool}", fromlist=["main"])
    url = f"tcp:127.0.0.1:{free_port('tcp')}"
    got, err = _refused(module.main, [*argv, "--connect", url], capsys)
    assert got == code and message in err
    assert "Connection" not in err  # no connection was tried


@pytest.mark.parametrize(("argv", "message"), [
    (["--telemetry-config", "/nonexistent.json5"],
     "--telemetry-config /nonexistent.json5: no such file"),
    (["--connect", "notanendpoint"],
     "--connect 'notanendpoint': expected a Zenoh endpoint such as tcp/127.0.0.1:7447"),
])
def test_roboboat_view_names_a_bad_telemetry_option(argv, message, tmp_path, capsys):
    code, err = _refused(view_main, [*argv, "--save", str(tmp_path / "x.rrd")], capsys)
    assert code == 2 and message in err
    assert not (tmp_path / "x.rrd").exists()
