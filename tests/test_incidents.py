"""Incident tables in mission files, in process (docs/injection.md#incidents): validated
with the file and field named, never uploaded to the vehicle, and played on a link as a
ground station would (PARAM_SET; silence means no heartbeat at all)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from datafile import parse_toml
from gcs_scripts.connection import Link
from gcs_scripts.track_files import track_text_for
from rehearsal.incident_player import IncidentPlayer
from rehearsal.incidents import IncidentError, load_incidents
from rehearsal.mission import load_mission

REPO = Path(__file__).resolve().parents[1]
INCIDENTS = REPO / "missions" / "incidents"
READY = ("gcs_lost", "squall", "thruster1_lost", "battery_sag", "fence_breach")


def incidents_of(text: str):
    return load_incidents(parse_toml(text, "m.toml"), "m.toml")


@pytest.mark.parametrize("name", READY)
def test_every_ready_rehearsal_loads(name):
    m = load_mission(INCIDENTS / f"{name}.toml")
    assert m.kind == "scenario" and (m.incidents or m.setup.fence_m)


def test_the_ready_files_say_what_they_do():
    squall = load_mission(INCIDENTS / "squall.toml").incidents[0]
    assert (squall.t_s, squall.sets, squall.duration_s) == (
        60.0, {"SIM_WIND_SPD": 8.0, "SIM_WIND_DIR": 315.0}, 30.0)
    lost = load_mission(INCIDENTS / "thruster1_lost.toml")
    assert lost.incidents[0].fail_thruster == 1 and lost.scenario.failed_thrusters == ()
    fence = load_mission(INCIDENTS / "fence_breach.toml").setup
    assert len(fence.fence_m) == 4 and fence.rally_m == ((-40.0, 0.0),)


@pytest.mark.parametrize(("text", "message"), [
    ("[[incident]]\nset = { SIM_WIND_SPD = 8 }\n", r"incident\[0\].*exactly one of t_s"),
    ("[[incident]]\nt_s = 1\nat_item = 2\nfail_thruster = 1\n", r"exactly one of t_s"),
    ("[[incident]]\nt_s = 1\nset = { SIM_WIND_SPED = 8 }\n",
     r"incident\[0\]\.set\.SIM_WIND_SPED.*SIM_WIND_SPD"),
    ("[[incident]]\nt_s = 1\nset = { SIM_WIND_SPD = 40 }\n",
     r"incident\[0\]\.set\.SIM_WIND_SPD.*0\.\.30 m/s"),
    ("[[incident]]\nt_s = 1\nfail_thruster = 5\n", r"incident\[0\]\.fail_thruster"),
    ("[[incident]]\nt_s = 10\nset = { SIM_WIND_SPD = 8 }\nuntil_t_s = 5\n",
     r"incident\[0\]\.until_t_s.*later"),
    ("[[incident]]\nt_s = 10\n", r"nothing happens"),
    ("[[incident]]\nt_s = 10\ngcs_silence_s = 5\nduration_s = 3\n", r"duration_s"),
    ("[[incident]]\nt = 10\nfail_thruster = 1\n", r"incident\[0\]\.t.*t_s"),
    ("[[incident]]\nt_s = 1\nfail_thruster = 1\n[[incident]]\nt_s = -1\nfail_thruster = 2\n",
     r"incident\[1\]\.t_s"),
    ("[setup]\nfence_m = [[0, 0], [1, 1]]\n", r"setup\.fence_m.*at least 3"),
])
def test_a_bad_incident_names_the_file_and_the_field(text, message):
    with pytest.raises(IncidentError, match=message) as err:
        incidents_of(text)
    assert "m.toml" in str(err.value)


def test_the_vehicle_never_sees_the_incident_tables(tmp_path):
    track = (REPO / "missions" / "tracks" / "track5_line.toml").read_text()
    f = tmp_path / "line_with_incident.toml"
    f.write_text(track + "\n[[incident]]\nt_s = 5\nfail_thruster = 2\n"
                 "\n[setup]\nparams = { FS_GCS_ENABLE = 1 }\n")
    m = load_mission(f)
    assert m.kind == "track" and m.incidents[0].fail_thruster == 2
    uploaded = parse_toml(track_text_for(f), "uploaded")
    assert "incident" not in uploaded and "setup" not in uploaded
    assert uploaded["shape"] == "line"
    text = track_text_for(INCIDENTS / "squall.toml")  # a scenario: its track only
    assert "incident" not in parse_toml(text, "uploaded")


# --- the player ------------------------------------------------------------------------
class FakeMav:
    def __init__(self) -> None:
        self.sets: list[tuple[str, float]] = []
        self.beats = 0

    def param_set_send(self, _sys, _comp, name: bytes, value: float, _type) -> None:
        self.sets.append((name.decode(), value))

    def heartbeat_send(self, *_a) -> None:
        self.beats += 1


def fake_link() -> Link:
    conn = SimpleNamespace(mav=FakeMav(), message_hooks=[])
    return Link(conn, 1, 1)


def clock(t_s: float):
    return SimpleNamespace(get_type=lambda: "ATTITUDE", time_boot_ms=int(t_s * 1000))


def test_the_player_sets_restores_and_records(tmp_path):
    incs, _ = incidents_of("[[incident]]\nt_s = 10\nset = { SIM_WIND_SPD = 8 }\n"
                           "duration_s = 30\n[[incident]]\nt_s = 20\nfail_thruster = 3\n")
    link = fake_link()
    p = IncidentPlayer(link, incs, {"SIM_WIND_SPD": 2.7, "SIM_ENGINE_FAIL": 1.0})
    for t in (5.0, 9.99, 10.0, 15.0, 20.5, 39.9, 40.2):
        p.on_message(clock(100.0 + t), 100.0 + t, 100.0)  # armed at vehicle t = 100 s
    mav = link.conn.mav
    assert mav.sets == [("SIM_WIND_SPD", 8.0), ("SIM_ENGINE_FAIL", 5.0),
                        ("SIM_ENGINE_MUL", 0.0), ("SIM_WIND_SPD", 2.7)]
    assert [(r["t_s"], r["phase"]) for r in p.records] == [
        (10.0, "started"), (20.5, "started"), (40.2, "restored")]
    assert p.records[0]["vehicle_t_s"] == 110.0 and p.done


def test_at_item_waits_for_mission_current():
    incs, _ = incidents_of("[[incident]]\nat_item = 3\nset = { SIM_TIDE_SPEED = 0.5 }\n")
    link = fake_link()
    p = IncidentPlayer(link, incs, {})
    for seq in (1, 2):
        p.on_message(SimpleNamespace(get_type=lambda: "MISSION_CURRENT", seq=seq), 50.0, 0.0)
    assert link.conn.mav.sets == []
    p.on_message(SimpleNamespace(get_type=lambda: "MISSION_CURRENT", seq=3), 61.0, 0.0)
    assert link.conn.mav.sets == [("SIM_TIDE_SPEED", 0.5)]


def test_gcs_silence_sends_nothing_at_all_until_it_is_over(monkeypatch):
    incs, _ = incidents_of("[[incident]]\nt_s = 1\ngcs_silence_s = 2\n"
                           "[[incident]]\nt_s = 1.5\nset = { SIM_WIND_SPD = 6 }\n")
    link = fake_link()
    wall = [1000.0]
    monkeypatch.setattr("rehearsal.incident_player.time.monotonic", lambda: wall[0])
    monkeypatch.setattr("gcs_scripts.connection.time.monotonic", lambda: wall[0])
    p = IncidentPlayer(link, incs, {})
    p.on_message(clock(1.0), 1.0, 0.0)
    assert link.silent
    wall[0] += 1.0
    p.on_message(clock(1.6), 1.6, 0.0)
    link.keep_alive()
    assert link.conn.mav.sets == [] and link.conn.mav.beats == 0  # deferred, no heartbeat
    wall[0] += 1.5
    p.on_message(clock(2.0), 2.0, 0.0)
    link.keep_alive()
    assert not link.silent and link.conn.mav.beats == 1
    assert link.conn.mav.sets == [("SIM_WIND_SPD", 6.0)]
    assert [r["phase"] for r in p.records] == ["started", "started", "restored"]
    assert p.records[2]["what"] == "GCS silent 2 s"
