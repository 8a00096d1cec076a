"""The ground-station surface in-process (docs/links.md#streams, docs/ardurover.md#streams):
per-link stream rates, the one clock, the battery monitor and the telemetry builders.

The same behaviour over real sockets with a QGroundControl-like client, MAVProxy and
two boats: tests/test_gcs_surface.py, test_mavproxy.py, test_instances.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autopilot.core.messages import EscSample, EstimatorStatus
from autopilot.core.params import ParamStore
from autopilot.mavlink.clock import BootClock
from autopilot.mavlink.server import VehicleServer
from autopilot.mavlink.streams import GROUPS, SERIAL_EXTRA_OUT, SERIAL_TCP, SERIAL_UDP_OUT
from tests.test_vehicle import M, decode, frame


@pytest.fixture
def server() -> VehicleServer:
    s = VehicleServer(ParamStore.from_table())
    s.params.set("AHRS_EKF_TYPE", 10)  # the frames' truth: these tests check the encoding
    s.vehicle.sim_alive = True
    return s


def feed(s: VehicleServer, t_s: float, **kw) -> None:
    s.vehicle.on_frame(frame(round(t_s * 1e6), **kw))


def group_of_each(msg_ids) -> dict[str, str | None]:
    names = {v: k for k, v in vars(M).items() if k.startswith("MAV_DATA_STREAM_")}
    where = {}
    for msg_id in msg_ids:
        groups = [g for g, members in GROUPS.items() if msg_id in members]
        where[M.mavlink_map[msg_id].msgname] = (names[groups[0]].removeprefix("MAV_DATA_STREAM_")
                                                if groups else None)
    return where


# --- groups and per-link rates -------------------------------------------------------------
def test_groups_hold_the_messages_ardurover_puts_in_them_and_all_are_built(server):
    served = server.telemetry.served
    assert group_of_each(sorted(served)) == {
        "HEARTBEAT": None, "SYS_STATUS": "EXTENDED_STATUS", "GPS_RAW_INT": "EXTENDED_STATUS",
        "RAW_IMU": "RAW_SENSORS", "ATTITUDE": "EXTRA1", "LOCAL_POSITION_NED": "POSITION",
        "GLOBAL_POSITION_INT": "POSITION", "RC_CHANNELS": "RC_CHANNELS",
        "SERVO_OUTPUT_RAW": "RC_CHANNELS", "VFR_HUD": "EXTRA2",
        "POSITION_TARGET_GLOBAL_INT": "EXTENDED_STATUS", "MISSION_CURRENT": "EXTENDED_STATUS",
        "NAV_CONTROLLER_OUTPUT": "EXTENDED_STATUS", "SYSTEM_TIME": "EXTRA3",
        "BATTERY_STATUS": "EXTRA3", "EKF_STATUS_REPORT": "EXTRA3",
        "ESC_TELEMETRY_1_TO_4": "EXTRA1", "HOME_POSITION": None,
        "AUTOPILOT_VERSION": None, "EXTENDED_SYS_STATE": None,
        "FENCE_STATUS": "EXTENDED_STATUS"}
    assert {m for members in GROUPS.values() for m in members} <= served


def test_a_link_stopping_its_streams_leaves_the_other_links_rates_alone(server):
    a, b = server.new_link_streams(SERIAL_TCP), server.new_link_streams(SERIAL_TCP)
    server.handle(decode(M.MAVLink_request_data_stream_message(
        1, 1, M.MAV_DATA_STREAM_ALL, 0, 0)), 0.0, b)
    stop_ack = server.handle(decode(M.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE, 500_000,
        0, 0, 0, 0, 0)), 0.0, b)
    assert stop_ack[0].result == M.MAV_RESULT_ACCEPTED
    for msg_id in (M.MAVLINK_MSG_ID_VFR_HUD, M.MAVLINK_MSG_ID_BATTERY_STATUS,
                   M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT):
        assert (a.rate_hz(msg_id), b.rate_hz(msg_id)) == (1.0, 0.0)
    assert (a.rate_hz(M.MAVLINK_MSG_ID_ATTITUDE), b.rate_hz(M.MAVLINK_MSG_ID_ATTITUDE)) == (
        1.0, 2.0)
    assert b.rate_hz(M.MAVLINK_MSG_ID_HEARTBEAT) == 1.0  # never stopped
    # on the wall clock: one wall second gives each link its own number of messages
    sent_a = sum(M.MAVLINK_MSG_ID_ATTITUDE in a.due(k * 0.01) for k in range(100))
    sent_b = sum(M.MAVLINK_MSG_ID_ATTITUDE in b.due(k * 0.01) for k in range(100))
    assert (sent_a, sent_b) == (1, 2)
    reply = server.handle(decode(M.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE, 0, 0, 0, 0, 0,
        0)), 0.0, a)
    assert reply[1].interval_us == 1_000_000


def test_a_new_link_starts_at_its_own_srn_parameters(server):
    server.params.set("SR0_EXTRA1", 5)
    server.params.set("SR1_POSITION", 3)
    tcp, udp, extra = (server.new_link_streams(n)
                       for n in (SERIAL_TCP, SERIAL_UDP_OUT, SERIAL_EXTRA_OUT))
    assert [s.rate_hz(M.MAVLINK_MSG_ID_ATTITUDE) for s in (tcp, udp, extra)] == [5, 1, 1]
    assert [s.rate_hz(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED) for s in (tcp, udp, extra)] == [
        1, 3, 1]


def test_message_intervals_follow_ardupilot(server):
    s = server.new_link_streams(SERIAL_TCP)
    home, vfr = M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_VFR_HUD
    assert s.interval_us(home) == -1  # in no group: off until asked for, as on ArduPilot
    assert s.set_interval(home, 1_000_000) and s.interval_us(home) == 1_000_000
    assert s.set_interval(vfr, 100_000) and s.rate_hz(vfr) == pytest.approx(10.0)
    assert s.set_interval(vfr, 0) and s.rate_hz(vfr) == 1.0  # 0: back to its group's rate
    assert s.set_interval(vfr, -1) and s.rate_hz(vfr) == 0.0
    s.set_data_stream(M.MAV_DATA_STREAM_EXTRA2, 4, True)  # a group request wins again
    assert s.rate_hz(vfr) == 4.0
    assert not s.set_interval(9999, 100_000) and s.interval_us(9999) == 0  # not available
    assert not s.set_data_stream(99, 4, True)


def test_set_message_interval_for_every_new_message_is_accepted(server):
    for name in ("VFR_HUD", "SYSTEM_TIME", "RC_CHANNELS", "EKF_STATUS_REPORT",
                 "ESC_TELEMETRY_1_TO_4", "POSITION_TARGET_GLOBAL_INT", "BATTERY_STATUS"):
        msg_id = getattr(M, f"MAVLINK_MSG_ID_{name}")
        ack = server.handle(decode(M.MAVLink_command_long_message(
            1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 200_000, 0, 0, 0, 0, 0)), 0.0)
        assert ack[0].result == M.MAV_RESULT_ACCEPTED, name


# --- the clock -----------------------------------------------------------------------------
def test_boot_clock_never_falls_back_when_a_new_simulator_starts_at_zero():
    sim = {"t": 0.0}
    clock = BootClock(lambda: sim["t"])
    seen = []
    for t in (0.0, 10.0, 45.5, 0.0, 1.0, 1.0, 30.0):
        sim["t"] = t
        seen.append(clock.time_boot_ms())
    assert seen == [0, 10_000, 45_500, 45_500, 46_500, 46_500, 75_500]
    assert clock.unix_usec() == 0  # no real-time clock until a ground station gives one
    clock.set_unix_time(1_700_000_000_000_000)
    sim["t"] = 32.5
    assert clock.unix_usec() == 1_700_000_000_000_000 + 2_500_000


def test_every_time_field_is_the_one_boot_clock(server):
    feed(server, 0.0, esc_current_a=[1, 1, 1, 1])
    feed(server, 12.345, x=1.0, esc_current_a=[1, 1, 1, 1])
    msgs = {m: server.stream_message(m, 0.0) for m in server.telemetry.served}
    boot = {m.get_type(): m.time_boot_ms for m in msgs.values()
            if m is not None and "time_boot_ms" in m.get_fieldnames()}
    usec = {m.get_type(): m.time_usec for m in msgs.values()
            if m is not None and "time_usec" in m.get_fieldnames()}
    assert set(boot) >= {"ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED",
                         "SYSTEM_TIME", "RC_CHANNELS"}
    assert set(boot.values()) == {12_345}
    assert set(usec.values()) == {12_345_000}  # RAW_IMU, GPS_RAW_INT, HOME, SERVO_OUTPUT_RAW
    feed(server, 0.5)  # a new simulator under the running autopilot: carry on from there
    assert server.stream_message(M.MAVLINK_MSG_ID_ATTITUDE, 0.0).time_boot_ms == 12_345
    feed(server, 1.5)
    assert server.stream_message(M.MAVLINK_MSG_ID_ATTITUDE, 0.0).time_boot_ms == 13_345


def test_timesync_requests_are_answered_on_the_vehicle_clock_and_system_time_sets_the_rtc(
        server):
    feed(server, 3.0)
    reply = server.handle(decode(M.MAVLink_timesync_message(0, 123456789)), 0.0)
    assert [(m.get_type(), m.tc1, m.ts1) for m in reply] == [
        ("TIMESYNC", 3_000_000_000, 123456789)]
    assert server.handle(decode(M.MAVLink_timesync_message(5, 1)), 0.0) == []  # a reply
    assert server.stream_message(M.MAVLINK_MSG_ID_SYSTEM_TIME, 0.0).time_unix_usec == 0
    server.handle(decode(M.MAVLink_system_time_message(1_760_000_000_000_000, 0)), 0.0)
    feed(server, 4.0)
    st = server.stream_message(M.MAVLINK_MSG_ID_SYSTEM_TIME, 0.0)
    assert (st.time_unix_usec, st.time_boot_ms) == (1_760_000_001_000_000, 4000)


# --- battery ---------------------------------------------------------------------------------
def esc(current_a, consumed_mah, voltage_v=16.0) -> EscSample:
    return EscSample(voltage_v, np.asarray(current_a, float), np.full(4, 1000.0),
                     np.asarray(consumed_mah, float), np.full(4, 25.0), 7)


def test_remaining_percent_is_batt_capacity_minus_consumed_truncated_as_ardupilot(server):
    v, bat = server.vehicle, server.vehicle.battery
    server.params.set("BATT_CAPACITY", 1000)
    bat.update(esc([0, 0, 0, 0], [0, 0, 0, 0]), 0)
    assert bat.state().remaining_pct is None  # no current measured yet: unknown
    bat.update(esc([2.5] * 4, [100, 50, 50, 50]), 1_000_000)
    assert bat.state().remaining_pct == 75  # (1000 - 250) / 1000
    bat.update(esc([2.5] * 4, [1, 0, 0, 0]), 2_000_000)
    assert bat.state().remaining_pct == 99  # 99.9 % is reported 99, as ArduPilot's uint8
    bat.update(esc([2.5] * 4, [400, 400, 400, 400]), 3_000_000)
    assert bat.state().remaining_pct == 0  # more than the capacity used: 0, not negative
    server.params.set("BATT_CAPACITY", 10)
    assert bat.state().remaining_pct is None  # <= 10 mAh: no percentage
    v.esc = bat._esc
    msg = server.stream_message(M.MAVLINK_MSG_ID_BATTERY_STATUS, 0.0)
    assert (msg.battery_remaining, msg.current_consumed, msg.current_battery) == (-1, 1600, 1000)


def test_consumed_energy_is_the_integral_of_voltage_times_current_over_sim_time(server):
    bat = server.vehicle.battery
    for k in range(361):  # 10 A at 16 V for 360 s, one sample a second
        bat.update(esc([2.5] * 4, [0] * 4), k * 1_000_000)
    assert bat.state().consumed_wh == pytest.approx(16.0, rel=1e-12)
    msg = server.telemetry.battery()
    assert msg.energy_consumed == 576  # hJ: 16 Wh * 36
    assert msg.voltages[0] == 16000 and set(msg.voltages[1:]) == {0xFFFF}
    assert msg.temperature == 2500


def test_batt_monitor_0_sends_no_battery_status(server):
    feed(server, 0.0, esc_current_a=[1, 1, 1, 1])
    assert server.stream_message(M.MAVLINK_MSG_ID_BATTERY_STATUS, 0.0) is not None
    server.params.set("BATT_MONITOR", 0)
    assert server.stream_message(M.MAVLINK_MSG_ID_BATTERY_STATUS, 0.0) is None
    st = server.stream_message(M.MAVLINK_MSG_ID_SYS_STATUS, 0.0)
    assert (st.voltage_battery, st.current_battery, st.battery_remaining) == (0xFFFF, -1, -1)
    assert not st.onboard_control_sensors_present & M.MAV_SYS_STATUS_SENSOR_BATTERY


# --- builders --------------------------------------------------------------------------------
def test_vfr_hud_gives_ground_speed_heading_and_thruster_output(server):
    feed(server, 1.0, x=2.0, y=3.0, psi=0.0, vx=0.6, vy=0.8)  # heading east, 1 m/s
    server.vehicle.last_pwm = np.array([1700.0, 1700.0, 1300.0, 1500.0])
    hud = server.stream_message(M.MAVLINK_MSG_ID_VFR_HUD, 0.0)
    assert hud.groundspeed == pytest.approx(1.0) and hud.airspeed == pytest.approx(1.0)
    assert hud.heading == 90
    assert hud.throttle == 38  # mean |PWM - 1500| = 150 us of 400
    assert hud.alt == pytest.approx(372.0)  # the water surface at home


def test_esc_telemetry_carries_each_thrusters_rpm_voltage_current_and_charge(server):
    server.vehicle._on_esc(EscSample(15.5, np.array([1.0, 2.0, 3.0, 4.0]),
                                     np.array([900.0, 1000, 1100, 1200]),
                                     np.array([10.0, 20, 30, 40]), np.full(4, 25.0), 42), 0, 0.0)
    m = server.stream_message(M.MAVLINK_MSG_ID_ESC_TELEMETRY_1_TO_4, 0.0)
    assert list(m.rpm) == [900, 1000, 1100, 1200]
    assert list(m.current) == [100, 200, 300, 400] and list(m.voltage) == [1550] * 4
    assert list(m.totalcurrent) == [10, 20, 30, 40] and list(m.count) == [42] * 4
    assert list(m.temperature) == [25] * 4


def test_rc_channels_show_a_live_joystick_on_ardurovers_channels(server):
    rc = server.stream_message(M.MAVLINK_MSG_ID_RC_CHANNELS, 0.0)
    assert rc.chancount == 0 and rc.chan1_raw == 0xFFFF and rc.rssi == 255
    server.handle(decode(M.MAVLink_manual_control_message(1, 500, -1000, 400, 250, 0)), 10.0)
    rc = server.stream_message(M.MAVLINK_MSG_ID_RC_CHANNELS, 10.5)
    assert rc.chancount == 4
    # ArduRover's reading: y steering -> 1, z throttle -> 3, r lateral -> 4 (2 unused)
    assert (rc.chan1_raw, rc.chan2_raw, rc.chan3_raw, rc.chan4_raw) == (1000, 1500, 1700, 1625)
    assert server.stream_message(M.MAVLINK_MSG_ID_RC_CHANNELS, 11.6).chancount == 0


def test_ekf_status_report_encodes_the_estimators_status(server, monkeypatch):
    status = EstimatorStatus(flags=0b1011, velocity_variance=0.25, pos_horiz_variance=0.5,
                             pos_vert_variance=0.75, compass_variance=0.125,
                             terrain_alt_variance=0.0, airspeed_variance=0.0625)
    monkeypatch.setattr(server.vehicle, "estimator_status", lambda: status)
    m = server.stream_message(M.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 0.0)
    assert (m.flags, m.velocity_variance, m.pos_horiz_variance, m.pos_vert_variance,
            m.compass_variance, m.airspeed_variance) == (11, 0.25, 0.5, 0.75, 0.125, 0.0625)


def test_capabilities_say_what_is_served(server, tmp_path):
    caps = server.capabilities()
    for bit in ("MAVLINK2", "MISSION_INT", "MISSION_FLOAT", "COMMAND_INT", "PARAM_FLOAT",
                "PARAM_ENCODE_C_CAST", "MISSION_FENCE", "MISSION_RALLY"):
        assert caps & getattr(M, f"MAV_PROTOCOL_CAPABILITY_{bit}"), bit
    # GUIDED acts on both SET_POSITION_TARGET messages: their bits are claimed; no FTP
    # root and no SET_ATTITUDE_TARGET handling: those are not
    for bit in ("SET_POSITION_TARGET_GLOBAL_INT", "SET_POSITION_TARGET_LOCAL_NED"):
        assert caps & getattr(M, f"MAV_PROTOCOL_CAPABILITY_{bit}"), bit
    for bit in ("FTP", "SET_ATTITUDE_TARGET"):
        assert not caps & getattr(M, f"MAV_PROTOCOL_CAPABILITY_{bit}"), bit
    assert VehicleServer(ParamStore.from_table(), ftp_root=tmp_path).capabilities() \
        & M.MAV_PROTOCOL_CAPABILITY_FTP

    class NoGuided(VehicleServer):
        TARGET_MESSAGES = frozenset()

    assert not NoGuided(ParamStore.from_table()).capabilities() \
        & M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    version = server.stream_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0.0)
    assert version.capabilities == caps


def test_request_message_serves_every_built_message(server):
    def request(msg_id: int):
        return server.handle(decode(M.MAVLink_command_long_message(
            1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, msg_id, 0, 0, 0, 0, 0, 0)), 0.0)

    feed(server, 0.0, esc_current_a=[1, 1, 1, 1])
    feed(server, 0.01, esc_current_a=[1, 1, 1, 1])
    results = {}
    for msg_id in server.telemetry.served:
        replies = request(msg_id)
        results[msg_id] = replies[0].result
        if replies[0].result == M.MAV_RESULT_ACCEPTED:
            assert replies[1].get_msgId() == msg_id
    failed = {M.mavlink_map[i].msgname for i, r in results.items() if r != M.MAV_RESULT_ACCEPTED}
    # nothing to report without a running plan, nor without an enabled fence;
    # everything else is answered
    assert failed == {"NAV_CONTROLLER_OUTPUT", "POSITION_TARGET_GLOBAL_INT", "FENCE_STATUS"}
    assert set(results.values()) <= {M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_FAILED}
    available_modes = 435  # QGC asks for it; not in pymavlink 2.4's dialect
    assert request(available_modes)[0].result == M.MAV_RESULT_UNSUPPORTED


def test_instance_default_sysid_applies_unless_the_parameters_file_sets_one(tmp_path):
    assert ParamStore.from_table(defaults={"SYSID_THISMAV": 3})["SYSID_THISMAV"] == 3
    persisted = tmp_path / "p.toml"
    persisted.write_text("SYSID_THISMAV = 7\n")
    assert ParamStore.from_table(persist_path=persisted,
                                 defaults={"SYSID_THISMAV": 3})["SYSID_THISMAV"] == 7
    with pytest.raises(ValueError, match=r"SYSID_THISMAV: default 300 outside range 1\.\.255"):
        ParamStore.from_table(defaults={"SYSID_THISMAV": 300})


def test_frame_class_and_type_say_boat_omnix_and_refuse_other_frames():
    p = ParamStore.from_table()
    assert (p["FRAME_CLASS"], p["FRAME_TYPE"]) == (2, 2)
    with pytest.raises(ValueError, match=r"FRAME_CLASS: 1 outside range 2 \(Boat\)"):
        p.set("FRAME_CLASS", 1)
    assert dataclasses.asdict(p.spec("BATT_CAPACITY"))["unit"] == "mAh"
