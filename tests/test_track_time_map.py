"""A re-timed reference as a track file (autopilot.planning.tracks [time_map];
docs/report.md#retime): written from the retimer's nodes, read back by the vehicle's
own reader into the very same reference; a bad table is refused naming its field."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.core.vehicle_model import load_vehicle_model
from autopilot.planning.tracks import TrackFileError, track_from_table
from datafile import parse_toml
from gcs_scripts.track_files import dump_track_toml, retimed_track_text, track_text_for
from rehearsal.offline import retimed_scenario
from rehearsal.scenario import load_scenario
from tests.mavlink_vehicle_stub import REPO

SIM3 = REPO / "missions" / "thesis" / "sim3.toml"


@pytest.fixture(scope="module")
def retimed():
    scn = load_scenario(SIM3)
    model = load_vehicle_model()
    new, res = retimed_scenario(scn, model, scn.supply_voltage_v)
    text = retimed_track_text(track_text_for(SIM3), res.time_map.as_table(), "sim3 re-timed")
    return new.trajectory, res, text


def test_the_track_file_rebuilds_the_retimed_reference_bit_for_bit(retimed):
    traj, res, text = retimed
    back = track_from_table(parse_toml(text, "x", TrackFileError), "x")
    assert back.duration_s == traj.duration_s == res.duration_s > 135.0
    for t in np.linspace(0.0, traj.duration_s, 301):
        assert back.sample(float(t)) == traj.sample(float(t)), t


def _with(text: str, key: str, transform) -> str:
    table = parse_toml(text, "x", TrackFileError)
    table["time_map"][key] = transform(table["time_map"][key])
    return dump_track_toml(table)


@pytest.mark.parametrize(("key", "transform", "problem"), [
    ("tau_s", lambda v: [0.99 * x for x in v], "must end at duration_s = 135 s"),
    ("rate", lambda v: [1.5, *v[1:]], "every rate must lie in (0, 1]"),
    ("rate_dot_per_s", lambda v: v[:-1], "every column needs the"),
    ("t_s", lambda v: [v[0], v[2], v[1], *v[3:]], "must increase strictly"),
])
def test_a_bad_time_map_is_refused_naming_the_field(retimed, key, transform, problem):
    bad = _with(retimed[2], key, transform)
    with pytest.raises(TrackFileError) as exc:
        track_from_table(parse_toml(bad, "active.toml", TrackFileError), "active.toml")
    assert f"time_map.{key}" in str(exc.value) and problem in str(exc.value)


def test_retimed_mission_uploads_the_time_map_and_refuses_waypoints(tmp_path):
    from rehearsal.mission import load_mission
    from rehearsal.retime import retimed_mission

    mission, res = retimed_mission(load_mission(SIM3))
    assert "[time_map]" in mission.track_text
    assert mission.duration_s == res.duration_s > 135.0
    assert mission.scenario.trajectory is mission.trajectory  # the sitl's start pose too
    wpl = tmp_path / "m.waypoints"
    wpl.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t46.45\t6.6\t0\t1\n"
                   "1\t0\t3\t16\t0\t0\t0\t0\t46.4501\t6.6\t0\t1\n")
    with pytest.raises(ValueError, match="--retime needs a track or a scenario"):
        retimed_mission(load_mission(wpl))
