"""The failsafes (docs/failsafes.md): pure logic (timings, action table, fence geometry
and margin, battery thresholds and timer), then each failsafe flown on the in-process
simulator (tests/closed_loop.py) against the physical number it promises."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import pytest

from autopilot.planning.fence import (
    CMD_CIRCLE_EXCLUSION,
    CMD_CIRCLE_INCLUSION,
    CMD_POLYGON_EXCLUSION,
    CMD_POLYGON_INCLUSION,
    Circle,
    FenceAreas,
    FenceError,
    Polygon,
    areas_from_items,
)
from autopilot.planning.rally import rtl_destination
from autopilot.vehicle.events import FailsafeChanged
from autopilot.vehicle.failsafe.actions import Action, modes_to_try
from autopilot.vehicle.failsafe.battery import BatteryFailsafe, BatteryLimits, Level
from autopilot.vehicle.failsafe.fence import CIRCLE, POLYGON, FenceConfig, FenceMonitor, fence_names
from autopilot.vehicle.failsafe.trigger import Change, FailsafeTrigger, gcs_lost
from links.gcs import Mode
from tests.closed_loop import Boat, M, enu_to_latlon, home_item, wp

SQUARE = ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0))


# --- actions ---------------------------------------------------------------------------
def test_action_table_is_rovers_fall_through_order():
    assert modes_to_try(Action.NONE) == ()
    assert modes_to_try(Action.RTL) == (Mode.RTL, Mode.HOLD)
    assert modes_to_try(Action.HOLD) == (Mode.HOLD,)
    assert modes_to_try(Action.SMART_RTL) == (Mode.SMART_RTL, Mode.RTL, Mode.HOLD)
    assert modes_to_try(Action.SMART_RTL_HOLD) == (Mode.SMART_RTL, Mode.HOLD)
    assert modes_to_try(Action.TERMINATE) == ()
    assert modes_to_try(Action.LOITER_HOLD) == (Mode.LOITER, Mode.HOLD)
    with pytest.raises(ValueError):
        modes_to_try(7)


# --- GCS trigger timing ----------------------------------------------------------------
def test_gcs_is_never_lost_before_it_was_seen_and_lost_at_the_timeout():
    assert not gcs_lost(None, 1e6, 5.0)
    assert not gcs_lost(10.0, 14.99, 5.0)
    assert gcs_lost(10.0, 15.0, 5.0)


def test_trigger_fires_only_after_fs_timeout_and_clears_only_once_fired():
    tr = FailsafeTrigger()
    assert tr.update(True, 100.0, 1.5, True) is None  # the condition starts
    assert tr.update(True, 101.5, 1.5, True) is None  # not yet: strictly longer
    assert tr.update(True, 101.51, 1.5, True) is Change.FIRED
    assert tr.update(True, 105.0, 1.5, True) is None  # fires once
    assert tr.update(False, 106.0, 1.5, True) is Change.CLEARED
    assert tr.update(False, 107.0, 1.5, True) is None
    assert tr.update(True, 108.0, 1.5, True) is None  # a short blip never fired...
    assert tr.update(False, 108.5, 1.5, True) is None  # ...so nothing to clear


def test_trigger_waits_while_the_mode_forbids_it_then_fires():
    tr = FailsafeTrigger()
    tr.update(True, 0.0, 1.0, False)
    assert tr.update(True, 5.0, 1.0, False) is None  # in RTL, or HOLD without FS_OPTIONS
    assert tr.update(True, 5.01, 1.0, True) is Change.FIRED


# --- battery ---------------------------------------------------------------------------
def limits(**kw) -> BatteryLimits:
    base = dict(capacity_mah=1000.0, low_volt_v=0.0, crt_volt_v=0.0, low_mah=0.0,
                crt_mah=0.0, low_timer_s=10.0, low_action=1, crt_action=2)
    return BatteryLimits(**{**base, **kw})


def test_capacity_low_fires_at_once_when_remaining_drops_below_batt_low_mah():
    fs, lim = BatteryFailsafe(), limits(low_mah=300.0)
    assert fs.update(lim, 14.0, 700.0, True, 0.0) is None  # 300 left: not below
    assert fs.update(lim, 14.0, 700.1, True, 0.01) is Level.LOW
    assert fs.update(lim, 14.0, 900.0, True, 1.0) is None  # latched, fires once


def test_capacity_needs_a_measured_current_and_zero_thresholds_are_off():
    fs = BatteryFailsafe()
    assert fs.update(limits(low_mah=300.0), 14.0, 999.0, False, 0.0) is None
    assert fs.update(limits(), 0.1, 999.0, True, 100.0) is None


def test_voltage_low_fires_only_after_batt_low_timer_below_and_resets_on_recovery():
    fs, lim = BatteryFailsafe(), limits(low_volt_v=14.0, low_timer_s=10.0)
    assert fs.update(lim, 13.9, 0.0, True, 0.0) is None  # timer starts
    assert fs.update(lim, 13.9, 0.0, True, 9.0) is None
    assert fs.update(lim, 14.1, 0.0, True, 9.5) is None  # back above: timer reset
    assert fs.update(lim, 13.9, 0.0, True, 10.0) is None
    assert fs.update(lim, 13.9, 0.0, True, 20.0) is None  # exactly 10 s: not more
    assert fs.update(lim, 13.9, 0.0, True, 20.01) is Level.LOW


def test_batt_low_timer_0_turns_the_voltage_failsafes_off():
    fs, lim = BatteryFailsafe(), limits(low_volt_v=14.0, crt_volt_v=13.0, low_timer_s=0.0)
    for t in range(100):
        assert fs.update(lim, 12.0, 0.0, True, float(t)) is None


def test_critical_beats_low_and_the_level_only_rises():
    fs, lim = BatteryFailsafe(), limits(low_mah=300.0, crt_mah=100.0)
    assert fs.update(lim, 14.0, 950.0, True, 0.0) is Level.CRITICAL  # both: critical
    assert fs.level == Level.CRITICAL
    fs2 = BatteryFailsafe()
    assert fs2.update(lim, 14.0, 750.0, True, 0.0) is Level.LOW
    assert fs2.update(lim, 14.0, 950.0, True, 1.0) is Level.CRITICAL  # escalates


# --- fence geometry --------------------------------------------------------------------
def test_polygon_signed_distance_is_to_the_nearest_edge_negative_inside():
    sq = Polygon(SQUARE, True)
    assert sq.signed_distance_m((5.0, 5.0)) == pytest.approx(-5.0)
    assert sq.signed_distance_m((9.0, 5.0)) == pytest.approx(-1.0)
    assert sq.signed_distance_m((12.0, 5.0)) == pytest.approx(2.0)
    assert sq.signed_distance_m((13.0, 14.0)) == pytest.approx(5.0)  # corner: 3-4-5


def test_breach_depth_inclusion_exclusion_polygons_and_circles():
    areas = FenceAreas((Polygon(SQUARE, True), Polygon(((4, 4), (6, 4), (6, 6), (4, 6)), False)),
                       (Circle((5.0, 5.0), 20.0, True), Circle((8.0, 2.0), 1.0, False)))
    assert areas.breach_depth_m((2.0, 5.0)) == pytest.approx(-2.0)  # inside: 2 m to go
    assert areas.breach_depth_m((11.5, 5.0)) == pytest.approx(1.5)  # out of the square
    assert areas.breach_depth_m((5.0, 5.5)) == pytest.approx(0.5)  # in the hole, 0.5 m deep
    assert areas.breach_depth_m((8.0, 2.5)) == pytest.approx(0.5)  # inside the no-go circle
    assert FenceAreas().breach_depth_m((1e6, 0.0)) == -math.inf


def item(seq, command, p1, x_m, y_m):
    lat, lon = enu_to_latlon(x_m, y_m)
    return SimpleNamespace(seq=seq, command=command, param1=p1, lat_deg=lat, lon_deg=lon)


def to_local(lat, lon):
    import pymap3d

    from tests.closed_loop import HOME
    e, n, _ = pymap3d.geodetic2enu(lat, lon, HOME[2], *HOME)
    return float(e), float(n)


def test_fence_items_become_areas_and_a_short_polygon_is_refused_naming_the_item():
    items = [item(i, CMD_POLYGON_INCLUSION, 4, *v) for i, v in enumerate(SQUARE)]
    items += [item(4, CMD_CIRCLE_EXCLUSION, 2.0, 5.0, 5.0),
              item(5, CMD_CIRCLE_INCLUSION, 30.0, 0.0, 0.0),
              item(6, CMD_POLYGON_EXCLUSION, 3, 1, 1), item(7, CMD_POLYGON_EXCLUSION, 3, 2, 1),
              item(8, CMD_POLYGON_EXCLUSION, 3, 2, 2)]
    areas = areas_from_items(items, to_local)
    assert [p.inclusion for p in areas.polygons] == [True, False]
    assert areas.polygons[0].vertices[2] == pytest.approx((10.0, 10.0), abs=1e-3)
    assert [(c.radius_m, c.inclusion) for c in areas.circles] == [(2.0, False), (30.0, True)]
    with pytest.raises(FenceError, match="fence item 0: polygon of 4 vertices"):
        areas_from_items(items[:3], to_local)
    with pytest.raises(FenceError, match="fence item 4: circle radius 0 m"):
        areas_from_items([item(4, CMD_CIRCLE_INCLUSION, 0.0, 0, 0)], to_local)


def test_a_fence_upload_that_does_not_describe_areas_is_refused_whole_naming_the_item():
    from autopilot.mavlink.mission_store import FENCE, MissionItemError, MissionStore
    store = MissionStore()
    good = [dataclasses.replace(wp(i, x, y, command=M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                                   p1=4), mission_type=FENCE) for i, (x, y) in enumerate(SQUARE)]
    store.replace(FENCE, good)
    with pytest.raises(MissionItemError, match="fence item 0: polygon of 4 vertices") as err:
        store.replace(FENCE, good[:3])
    assert err.value.result == M.MAV_MISSION_ERROR
    assert store.items(FENCE) == tuple(good)  # the stored fence is kept


def test_monitor_reports_a_breach_once_counts_it_and_clears_back_inside():
    cfg = FenceConfig(POLYGON, 300.0, 2.0, FenceAreas((Polygon(SQUARE, True),)))
    mon = FenceMonitor()
    assert mon.check(cfg, (5.0, 5.0), (0.0, 0.0), 1.0) == 0
    assert mon.check(cfg, (10.01, 5.0), (0.0, 0.0), 2.0) == POLYGON
    assert mon.check(cfg, (11.0, 5.0), (0.0, 0.0), 3.0) == 0  # the same breach
    assert (mon.breaches, mon.breach_count, mon.breach_time_s) == (POLYGON, 1, 2.0)
    assert mon.depth_m == pytest.approx(1.0)
    assert mon.check(cfg, (9.0, 5.0), (0.0, 0.0), 4.0) == 0 and mon.breaches == 0
    assert mon.check(cfg, (10.5, 5.0), (0.0, 0.0), 5.0) == POLYGON and mon.breach_count == 2


def test_home_circle_breaches_on_its_rim_and_only_configured_present_types_count():
    cfg = FenceConfig(CIRCLE | POLYGON, 30.0, 2.0, FenceAreas())  # no areas uploaded
    assert cfg.present == CIRCLE
    mon = FenceMonitor()
    assert mon.check(cfg, (29.9, 0.0), (0.0, 0.0), 0.0) == 0
    assert mon.check(cfg, (0.0, 30.0), (0.0, 0.0), 0.1) == CIRCLE
    assert FenceConfig(0, 30.0, 2.0, FenceAreas((Polygon(SQUARE, True),))).present == 0
    assert fence_names(CIRCLE | POLYGON) == "Circle and Polygon fences"


def test_a_circle_fence_smaller_than_its_margin_is_refused_at_arming():
    assert FenceConfig(CIRCLE, 30.0, 2.0, FenceAreas()).prearm_problem() is None
    assert FenceConfig(CIRCLE, 1.5, 2.0, FenceAreas()).prearm_problem() == \
        "Circle FENCE_MARGIN is greater than FENCE_RADIUS"


# --- rally -----------------------------------------------------------------------------
def test_rtl_goes_to_the_nearest_rally_point_unless_home_is_nearer_or_it_is_beyond_the_limit():
    home, rally = (0.0, 0.0), [(100.0, 0.0), (30.0, 40.0)]
    assert rtl_destination((40.0, 40.0), home, rally, 0.5, True) == (30.0, 40.0)
    assert rtl_destination((90.0, 0.0), home, rally, 0.5, True) == (100.0, 0.0)
    assert rtl_destination((10.0, 0.0), home, rally, 0.5, True) == home  # home nearer
    assert rtl_destination((10.0, 0.0), home, rally, 0.5, False) == (30.0, 40.0)
    assert rtl_destination((15.0, 20.0), home, rally, 0.5, True) == home  # a tie: home
    far = [(2000.0, 0.0)]
    assert rtl_destination((1400.0, 0.0), home, far, 0.5, True) == home  # 600 m > 0.5 km
    assert rtl_destination((1400.0, 0.0), home, far, 0.0, True) == (2000.0, 0.0)  # no limit
    assert rtl_destination((5.0, 5.0), home, [], 0.5, False) == home


# --- on the in-process simulator -------------------------------------------------------
def heartbeat(b: Boat) -> None:
    b.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))


def failsafe_events(b: Boat) -> list[FailsafeChanged]:
    return b.failsafes


@pytest.fixture
def boat_factory(monkeypatch):
    """Boats whose failsafe events are kept (take_events drains them per frame)."""
    def make(**params) -> Boat:
        b = Boat(params=params)
        b.failsafes = []
        take = b.v.take_events

        def keep():
            events = take()
            b.failsafes += [e for e in events if isinstance(e, FailsafeChanged)]
            return events
        monkeypatch.setattr(b.v, "take_events", keep)
        b.step(5)
        return b
    return make


def guided_east(b: Boat, x_m: float = 100.0) -> None:
    lat, lon = enu_to_latlon(x_m, 0.0)
    assert b.mode(Mode.GUIDED) == M.MAV_RESULT_ACCEPTED
    b.arm()
    assert b.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, lat, lon, 0) == \
        M.MAV_RESULT_ACCEPTED


@pytest.mark.parametrize(("action", "mode"), [(1, Mode.RTL), (2, Mode.HOLD),
                                              (3, Mode.SMART_RTL), (4, Mode.SMART_RTL)])
def test_gcs_failsafe_runs_fs_action_after_fs_gcs_timeout_plus_fs_timeout(boat_factory, action,
                                                                         mode):
    b = boat_factory(FS_GCS_ENABLE=1, FS_GCS_TIMEOUT=2.0, FS_TIMEOUT=1.0, FS_ACTION=action)
    heartbeat(b)
    guided_east(b)
    t_last = b.wall_s
    b.run(2.9)
    assert b.v.mode == Mode.GUIDED and not b.failsafes  # 2 s + 1 s not yet over
    b.run(0.2)
    assert b.v.mode == mode and b.v.failsafe_active()
    assert "GCS Failsafe" in b.texts
    (e,) = b.failsafes
    assert (e.type, e.active, e.action, e.mode) == ("gcs", True, mode.name, mode)
    assert 3.0 < b.wall_s - t_last <= 3.1
    heartbeat(b)
    b.run(0.1)
    assert b.texts[-1] == "GCS Failsafe Cleared" and b.v.mode == mode  # stays
    assert [(e.active, e.action) for e in b.failsafes] == [(True, mode.name), (False, "none")]
    assert not b.v.failsafe_active()


def test_gcs_failsafe_never_fires_before_a_gcs_was_seen_and_continues_auto_with_2(boat_factory):
    b = boat_factory(FS_GCS_ENABLE=1, FS_GCS_TIMEOUT=2.0, FS_TIMEOUT=1.0)
    guided_east(b)
    b.run(10.0)
    assert b.v.mode == Mode.GUIDED and not b.failsafes
    b2 = boat_factory(FS_GCS_ENABLE=2, FS_GCS_TIMEOUT=2.0, FS_TIMEOUT=1.0)
    b2.upload([home_item(), wp(1, 50.0, 0.0)])
    heartbeat(b2)
    assert b2.mode(Mode.AUTO) == M.MAV_RESULT_ACCEPTED
    b2.arm()
    b2.run(4.0)
    assert b2.v.mode == Mode.AUTO and "Failsafe - Continuing Auto Mode" in b2.texts
    assert [e.action for e in b2.failsafes] == ["continue"]


def test_terminate_disarms(boat_factory):
    b = boat_factory(FS_GCS_ENABLE=1, FS_GCS_TIMEOUT=2.0, FS_TIMEOUT=1.0, FS_ACTION=5)
    heartbeat(b)
    guided_east(b)
    b.run(3.5)
    assert not b.v.armed and b.failsafes[0].action == "disarm"


def test_battery_low_mah_returns_the_boat_to_the_nearest_rally_point(boat_factory):
    b = boat_factory(BATT_CAPACITY=30, BATT_LOW_MAH=20, BATT_FS_LOW_ACT=1, WP_SPEED=1.0)
    b.server.store.replace(M.MAV_MISSION_TYPE_RALLY, [dataclasses.replace(
        wp(0, 12.0, 6.0, command=M.MAV_CMD_NAV_RALLY_POINT), mission_type=2)])
    guided_east(b)
    b.run_until(lambda bb: bb.v.mode == Mode.RTL, 120.0)
    bat = b.v.battery.state()
    assert 10.0 < bat.consumed_mah < 10.5  # remaining just below BATT_LOW_MAH
    assert any(t.startswith("Battery 1 is low") and "used 10 mAh" in t for t in b.texts)
    assert [(e.type, e.action) for e in b.failsafes] == [("battery_low", "RTL")]
    assert b.v.failsafe_active()
    b.run_until(lambda bb: "Reached destination" in bb.texts, 120.0)
    assert b.distance_to(12.0, 6.0) < 0.5  # WP_RADIUS of the rally point, not home


def test_inclusion_fence_breach_runs_fence_action_before_the_margin_and_clears(boat_factory):
    b = boat_factory(FENCE_ENABLE=1, FENCE_ACTION=2, FENCE_TYPE=4)  # Hold
    square = [dataclasses.replace(wp(i, x, y, command=M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                                     p1=4), mission_type=1)
              for i, (x, y) in enumerate(((-5.0, -5.0), (8.0, -5.0), (8.0, 5.0), (-5.0, 5.0)))]
    b.server.store.replace(M.MAV_MISSION_TYPE_FENCE, square)
    guided_east(b)
    b.run_until(lambda bb: bb.v.mode == Mode.HOLD, 60.0)
    assert 8.0 < b.truth[0] < 8.02  # checked every 10 ms step at 0.5 m/s
    out = max(b.run(15.0, lambda bb: bb.truth[0]))
    assert out - 8.0 < 2.0  # FENCE_MARGIN: HOLD stops it within v^2 / (2 WP_ACCEL)
    assert b.texts.count("Polygon fence breached 0.0 m") == 1
    assert b.v.failsafe_active()
    fs = b.server.telemetry.fence_status()
    assert (fs.breach_status, fs.breach_count, fs.breach_type) == (1, 1, M.FENCE_BREACH_BOUNDARY)
    sys_status = b.server.telemetry.sys_status()
    assert sys_status.onboard_control_sensors_present & M.MAV_SYS_STATUS_GEOFENCE
    assert not sys_status.onboard_control_sensors_health & M.MAV_SYS_STATUS_GEOFENCE
    # the operator brings it back inside: "Fence Failsafe Cleared", the mode stays
    lat, lon = enu_to_latlon(0.0, 0.0)
    assert b.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, lat, lon, 0) == \
        M.MAV_RESULT_ACCEPTED
    b.run_until(lambda bb: "Fence Failsafe Cleared" in bb.texts, 60.0)
    assert [(e.type, e.active, e.action) for e in b.failsafes] == [
        ("fence", True, "HOLD"), ("fence", False, "none")]
    assert not b.v.failsafe_active()


def test_fence_disabled_by_do_fence_enable_is_not_checked_and_breaching_refuses_arming(
        boat_factory):
    b = boat_factory(FENCE_ENABLE=1, FENCE_TYPE=2, FENCE_RADIUS=30.0)
    assert b.command(M.MAV_CMD_DO_FENCE_ENABLE, 0) == M.MAV_RESULT_ACCEPTED
    b.sim.X[0, 0] = 40.0  # 40 m from home, outside the 30 m circle
    b.run(0.5)
    assert b.v.fence.breaches == 0 and b.server.telemetry.fence_status() is None
    assert b.command(M.MAV_CMD_DO_FENCE_ENABLE, 1) == M.MAV_RESULT_ACCEPTED
    b.run(0.5)
    assert b.v.prearm_problem() == "Vehicle breaching Circle fence"


def test_two_thrusters_lost_the_boat_says_it_cannot_track_and_holds(boat_factory):
    b = boat_factory(WP_SPEED=1.0)
    guided_east(b)
    b.run(10.0)
    b.sim.set_fault(0, "dead")
    b.run(2.0)
    assert b.v.mode == Mode.GUIDED  # one lost: carries on with three
    b.sim.set_fault(1, "dead")
    b.run_until(lambda bb: bb.v.mode == Mode.HOLD, 5.0)
    assert "Thrusters 1, 2 lost: cannot track, holding" in b.texts
    assert [(e.type, e.action) for e in b.failsafes] == [("thrusters", "continue"),
                                                         ("thrusters", "HOLD")]
    speed0 = math.hypot(*b.truth[3:5])
    b.run(20.0)
    assert math.hypot(*b.truth[3:5]) < 0.5 * speed0  # slowed as best two can


def test_sim_link_loss_is_said_and_recovers():
    b = Boat()
    b.v.take_events()
    b.v.sim_alive = False
    assert b.v.failsafe_active()
    events = b.v.take_events()
    assert any(isinstance(e, FailsafeChanged) and e.type == "sim_link" and e.active
               for e in events)
    b.v.sim_alive = True
    texts = [e.text for e in b.v.take_events() if hasattr(e, "text")]
    assert texts == ["Sim link Failsafe Cleared"] and not b.v.failsafe_active()
