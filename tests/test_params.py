"""Parameter table, store and protocol (docs/links.md#parameters).

Table/store behaviour is checked in-process; the protocol (marked `process`) over real UDP
against the `tests.mavlink_vehicle_stub` process with pymavlink's client code.
"""

from __future__ import annotations

import math
import os
import struct
import time
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil

from autopilot.core.params import (
    DEFAULT_TABLE_PATH,
    ParamFileError,
    ParamRangeError,
    ParamStore,
    ParamTableError,
    load_param_table,
)
from autopilot.mavlink.param_protocol import ParamProtocol
from autopilot.sim_params import sim_param_specs
from links.sim_params import SIM_PARAMS
from tests.mavlink_vehicle_stub import VehicleStub

M = mavutil.mavlink
HOME = (47.3977419, 8.5455938, 488.0)
REQUIRED = [
    "PID_X_P", "PID_X_I", "PID_X_D", "PID_Y_P", "PID_Y_I", "PID_Y_D",
    "PID_PSI_P", "PID_PSI_I", "PID_PSI_D", "LOS_TLAT", "THR_MAX_N", "THR_MIN_N",
    "AHRS_EKF_TYPE", "THR_DISABLE", "SCHED_LOOP_RATE", "FF_ENABLE", "WP_SPEED",
    "WP_RADIUS", "FS_GCS_TIMEOUT", "FS_GCS_ENABLE", "SYSID_THISMAV", "MIS_MAX_ITEMS",
    # the ground-station surface, ArduRover's names (docs/links.md#parameters)
    "FRAME_CLASS", "FRAME_TYPE", "BATT_MONITOR", "BATT_CAPACITY", "CRUISE_SPEED",
    "SYSID_MYGCS", *(f"SR{n}_{g}" for n in range(3) for g in (
        "RAW_SENS", "EXT_STAT", "RC_CHAN", "POSITION", "EXTRA1", "EXTRA2", "EXTRA3")),
]


def f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


# --- table ---------------------------------------------------------------------------
def test_table_has_required_params_with_16_char_ids_sorted_by_name():
    specs = load_param_table()
    names = [s.name for s in specs]
    assert set(REQUIRED) <= set(names)
    assert all(len(n) <= 16 for n in names)
    assert names == sorted(names)
    thr_max = next(s for s in specs if s.name == "THR_MAX_N")
    assert (thr_max.type, thr_max.default, thr_max.unit) == ("float", 40.0, "N")


def write_table(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "table.toml"
    p.write_text(body)
    return p


GOOD_ROW = ('type = "float"\ndefault = 1.0\nmin = 0.0\nmax = 2.0\nunit = "s"\n'
            'description = "x"\n')


@pytest.mark.parametrize(
    ("body", "names_field"),
    [
        ("[A]\n" + GOOD_ROW.replace("max = 2.0\n", ""), "field 'A.max': missing required field"),
        ("[A]\n" + GOOD_ROW.replace("default = 1.0", "default = 3.0"),
         "field 'A.default': 3.0 is outside 0.0..2.0"),
        ("[A]\n" + GOOD_ROW.replace('"float"', '"double"'),
         "field 'A.type': unknown type 'double' (known: float, int)"),
        ("[A]\n" + GOOD_ROW.replace('type = "float"', 'type = "int"'),
         "field 'A.default': expected an integer, got float 1.0"),
        ("[A]\n" + GOOD_ROW + "colour = 1\n", "unknown key 'A.colour' (expected one of: type,"),
        ("[A]\n" + GOOD_ROW + "descripton = 'y'\n",
         "unknown key 'A.descripton' (did you mean 'description'?)"),
        ("[ABCDEFGHIJKLMNOPQ]\n" + GOOD_ROW,
         "field 'ABCDEFGHIJKLMNOPQ': name has 17 characters"),
        ("[A]\n" + GOOD_ROW.replace("min = 0.0", "min = 5.0"),
         "field 'A.min': 5.0 is greater than max 2.0"),
        ("A = 1\n", "field 'A': expected a table, got integer 1"),
        ("[A\n" + GOOD_ROW, ":1:3: invalid TOML"),
    ],
)
def test_bad_table_error_names_file_param_and_field_once(tmp_path, body, names_field):
    path = write_table(tmp_path, body)
    with pytest.raises(ParamTableError) as err:
        load_param_table(path)
    message = str(err.value)
    assert message.count(str(path)) == 1 and names_field in message, message


# --- store ---------------------------------------------------------------------------
def test_out_of_range_set_refused_with_range_and_old_value_kept(tmp_path):
    store = ParamStore.from_table(persist_path=tmp_path / "p.toml")
    calls = []
    store.add_listener(lambda *a: calls.append(a))
    with pytest.raises(ParamRangeError, match=r"THR_MAX_N: 99 outside range 0\.\.60 N"):
        store.set("THR_MAX_N", 99.0)
    with pytest.raises(ParamRangeError, match="not an integer"):
        store.set("THR_DISABLE", 2.5)
    assert store["THR_MAX_N"] == 40.0 and store["THR_DISABLE"] == 0
    assert calls == [] and not (tmp_path / "p.toml").exists()


def test_set_persists_atomically_and_calls_listeners(tmp_path):
    path = tmp_path / "sub" / "p.toml"
    store = ParamStore.from_table(persist_path=path)
    calls = []
    store.add_listener(lambda *a: calls.append(a))
    assert store.set("LOS_TLAT", 2.5) == 2.5
    assert store.set("THR_DISABLE", 5.0) == 5 and isinstance(store["THR_DISABLE"], int)
    assert calls == [("LOS_TLAT", 5.0, 2.5), ("THR_DISABLE", 0, 5)]
    assert sorted(p.name for p in path.parent.iterdir()) == ["p.toml"]  # no temp files left
    again = ParamStore.from_table(persist_path=path)
    assert again["LOS_TLAT"] == 2.5 and again["THR_DISABLE"] == 5
    assert again.load_warnings == []


def test_float32_echo_of_a_bound_is_accepted_as_the_bound(tmp_path):
    store = ParamStore.from_table()
    # WP_ACCEL min 0.01 is not a float32; a client echoes float32(0.01) < 0.01.
    assert f32(0.01) < 0.01
    assert store.set("WP_ACCEL", f32(0.01)) == 0.01


def test_persisted_file_unknown_or_out_of_range_skipped_and_garbage_refused(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text("GONE_PARAM = 1\nTHR_MAX_N = 500.0\nLOS_TLAT = 3.0\nLOS_TLA = 2.0\n")
    store = ParamStore.from_table(persist_path=path)
    assert store["LOS_TLAT"] == 3.0 and store["THR_MAX_N"] == 40.0
    assert len(store.load_warnings) == 3 and "GONE_PARAM" in store.load_warnings[0]
    assert "LOS_TLA: not in the parameter table, ignored (did you mean 'LOS_TLAT'?)" in (
        store.load_warnings[2])
    path.write_text("LOS_TLAT = = 3\n")
    with pytest.raises(ParamFileError, match=rf"^{path}:1:12: invalid TOML"):
        ParamStore.from_table(persist_path=path)
    path.write_text('LOS_TLAT = "3"\n')
    with pytest.raises(ParamFileError, match=rf"^{path}: field 'LOS_TLAT': expected a number"):
        ParamStore.from_table(persist_path=path)


# --- protocol over UDP ---------------------------------------------------------------
def fetch_list(conn, timeout_s: float = 2.0) -> dict[int, tuple]:
    """PARAM_REQUEST_LIST as a GCS does it: {index: (id, value, type, count, t_arrival)}."""
    conn.mav.param_request_list_send(1, 1)
    got: dict[int, tuple] = {}
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if m is None:
            break
        got[m.param_index] = (m.param_id, m.param_value, m.param_type, m.param_count,
                              time.monotonic())
        if len(got) == m.param_count:
            break
    return got


def read_param(conn, name: str | None = None, index: int = -1):
    conn.mav.param_request_read_send(1, 1, (name or "").encode(), index)
    return conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=2.0)


def set_param(conn, name: str, value: float, mav_type: int = M.MAV_PARAM_TYPE_REAL32):
    conn.mav.param_set_send(1, 1, name.encode(), value, mav_type)
    return conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=2.0)


@pytest.fixture(scope="module")
def vehicle(protocol_vehicle):
    """(vehicle, GCS link): the parameter protocol as the test stub hosts it and as the
    real roboboat-autopilot process (with roboboat-sitl in lockstep) serves it."""
    conn = protocol_vehicle.connect()
    yield protocol_vehicle, conn
    conn.close()


@pytest.mark.process
def test_param_list_complete_constant_count_stable_indices_c_cast(vehicle):
    host, conn = vehicle
    specs = load_param_table(DEFAULT_TABLE_PATH)
    if not isinstance(host, VehicleStub):  # the process also lists the simulator's SIM_*
        specs = sorted(specs + sim_param_specs(), key=lambda s: s.name)
    first = fetch_list(conn)
    second = fetch_list(conn)
    assert sorted(first) == list(range(len(specs)))
    assert {v[3] for v in first.values()} == {len(specs)}  # param_count constant
    assert [first[i][0] for i in range(len(specs))] == [s.name for s in specs]
    assert [second[i][0] for i in range(len(specs))] == [s.name for s in specs]
    for i, s in enumerate(specs):
        pid, value, mav_type, _, _ = first[i]
        expected_type = M.MAV_PARAM_TYPE_INT32 if s.type == "int" else M.MAV_PARAM_TYPE_REAL32
        assert mav_type == expected_type, pid
        if s.name in SIM_PARAMS:
            continue  # what the sitl applies (tests/test_sim_params_process.py)
        assert value == f32(float(s.default)), pid  # ints C-cast: value is the number


@pytest.mark.process
def test_param_list_is_paced_in_chunks_not_one_burst(vehicle):
    _, conn = vehicle
    got = fetch_list(conn)
    times = sorted(v[4] for v in got.values())
    chunks = math.ceil(len(got) / 10)  # ParamProtocol default: 10 per 20 ms
    assert times[-1] - times[0] >= (chunks - 1) * 0.02 * 0.9


@pytest.mark.process
def test_read_by_id_and_by_index_agree(vehicle):
    _, conn = vehicle
    by_id = read_param(conn, "PID_PSI_P")
    assert by_id is not None and by_id.param_id == "PID_PSI_P" and by_id.param_value == 14.0
    by_index = read_param(conn, index=by_id.param_index)
    assert by_index is not None and by_index.param_id == "PID_PSI_P"


@pytest.mark.process
def test_out_of_range_set_answered_with_old_value_and_statustext_range(vehicle):
    _, conn = vehicle
    reply = set_param(conn, "THR_MAX_N", 99.0)
    assert reply is not None and reply.param_id == "THR_MAX_N" and reply.param_value == 40.0
    text = conn.recv_match(type="STATUSTEXT", blocking=True, timeout=2.0)
    assert text is not None and "THR_MAX_N" in text.text and "0..60" in text.text
    assert read_param(conn, "THR_MAX_N").param_value == 40.0


@pytest.mark.process
def test_unknown_param_set_answered_by_statustext(vehicle):
    _, conn = vehicle
    conn.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32)
    text = conn.recv_match(type=["STATUSTEXT", "PARAM_VALUE"], blocking=True, timeout=2.0)
    assert text is not None and text.get_type() == "STATUSTEXT"
    assert "NO_SUCH_PARAM" in text.text


def test_change_made_by_the_loop_is_broadcast_on_next_tick():
    store = ParamStore.from_table()
    proto = ParamProtocol(store)
    assert proto.tick(0.0) == []
    store.set("WP_RADIUS", 2.0)
    (msg,) = proto.tick(0.01)
    assert (msg.param_id, msg.param_value, msg.param_count) == ("WP_RADIUS", 2.0, store.count)
    assert proto.tick(0.02) == []


@pytest.mark.process
def test_valid_set_persists_across_restart_of_the_vehicle_process(tmp_path):
    params_file = tmp_path / "params.toml"
    with VehicleStub(params_file, HOME) as stub:
        conn = stub.connect()
        reply = set_param(conn, "LOS_TLAT", 2.5)
        assert reply is not None and reply.param_value == 2.5
        reply = set_param(conn, "THR_DISABLE", 5.0, M.MAV_PARAM_TYPE_INT32)
        assert reply is not None and reply.param_value == 5.0
        assert reply.param_type == M.MAV_PARAM_TYPE_INT32
        conn.close()
    with VehicleStub(params_file, HOME) as restarted:
        conn2 = restarted.connect()
        assert read_param(conn2, "LOS_TLAT").param_value == 2.5
        assert read_param(conn2, "THR_DISABLE").param_value == 5.0
        listing = fetch_list(conn2)
        assert listing[reply.param_index][0] == "THR_DISABLE"  # same index after restart
        conn2.close()


@pytest.mark.process
def test_valid_set_persists_across_restart_of_the_real_autopilot(tmp_path):
    """roboboat-autopilot --params-file: a set survives a restart, the list keeps its
    order and count, and an out-of-range value sent before the restart never lands."""
    from tests.test_autopilot_process import Stack

    first = Stack(tmp_path, with_sitl=False).start()
    try:
        conn = first.conn
        assert set_param(conn, "LOS_TLAT", 2.5).param_value == 2.5
        assert set_param(conn, "THR_MAX_N", 99.0).param_value == 40.0  # refused, old kept
        before = fetch_list(conn)
    finally:
        first.stop()
    second = Stack(tmp_path, with_sitl=False).start()
    try:
        conn = second.conn
        assert read_param(conn, "LOS_TLAT").param_value == 2.5
        assert read_param(conn, "THR_MAX_N").param_value == 40.0
        after = fetch_list(conn)
        assert [after[i][0] for i in sorted(after)] == [before[i][0] for i in sorted(before)]
        assert {k: v[1] for k, v in after.items()} == {k: v[1] for k, v in before.items()}
    finally:
        second.stop()


def test_named_values_refuse_everything_else_with_the_list(tmp_path):
    store = ParamStore.from_table()
    assert store.set("AHRS_EKF_TYPE", 0) == 0
    with pytest.raises(ParamRangeError,
                       match=r"AHRS_EKF_TYPE: 2 outside range 0 \(.*\), 3 \(.*\), 10 \("):
        store.set("AHRS_EKF_TYPE", 2)
    assert store["AHRS_EKF_TYPE"] == 0  # the old value stays


def test_named_values_in_the_table_are_checked_at_load(tmp_path):
    bad = tmp_path / "t.toml"
    bad.write_text('[X_MODE]\ntype = "int"\ndefault = 2\nmin = 0\nmax = 5\nunit = ""\n'
                   'description = "d"\nvalues = { 0 = "off", 1 = "on" }\n')
    with pytest.raises(ParamTableError, match=r"t.toml: .*X_MODE.default.*not one of the named"):
        load_param_table(bad)
    bad.write_text('[X_MODE]\ntype = "float"\ndefault = 0.0\nmin = 0\nmax = 5\nunit = ""\n'
                   'description = "d"\nvalues = { 0 = "off" }\n')
    with pytest.raises(ParamTableError, match="only int parameters"):
        load_param_table(bad)
