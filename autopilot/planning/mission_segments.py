"""A waypoint mission as ArduRover runs it, flown as smooth time-parameterised plans.

ArduRover runs one navigation item at a time and the do/condition items between them
(docs/ardurover.md#mission-commands: do-items after navigation item k act when
k completes; a condition holds back the do-items after it, until the next navigation
item; docs/ardurover.md#mission-commands). A time-parameterised reference cannot be
re-planned at every item without stopping at each, so the items are grouped:

- a run of navigation items the boat passes through (NAV_WAYPOINT, SPLINE_WAYPOINT,
  LOITER_TIME, NAV_DELAY, RETURN_TO_LAUNCH) is ONE trajectory, corners blended,
  stopping where the item says so (a hold, a loiter, the RTL point, the end);
- a plan ends, and the next starts from where it stopped, at NAV_LOITER_TURNS (the
  circle is a plan of its own: go to the circle, then fly the turns) and where a
  region of interest is set or cleared (the heading law changes);
- NAV_LOITER_UNLIM ends the mission's planning: the boat keeps station there for ever;
- a CONDITION_DELAY / CONDITION_DISTANCE becomes a watch on its leg; when it holds,
  the do-items it held back act and the rest is re-planned from that moment.

Items this boat cannot run (takeoff, land, servo, relay, camera, gimbal, ...) are
skipped when the mission reaches them, with ArduPilot's "Skipping invalid cmd #<id>".

Item semantics (MAVLink MAV_CMD definitions, ArduRover's use):
- NAV_WAYPOINT / SPLINE_WAYPOINT: lat/lon -> local ENU; param1 hold [s], reached
  once the hold is over (ArduRover's verify_nav_wp); NAV_WAYPOINT param2 acceptance
  radius [m] (0: WP_RADIUS), param4 yaw [deg clockwise from north] (NaN: unset).
- NAV_LOITER_TIME: go there (lat = lon = 0: where the boat is), keep station param1 s;
  NAV_LOITER_UNLIM: go there and keep station; NAV_DELAY: keep station param1 s.
- NAV_LOITER_TURNS: param1 turns round lat/lon at radius |param3| m (at least 0.5 m,
  ArduRover's minimum), clockwise for param3 >= 0, counter-clockwise below.
- NAV_RETURN_TO_LAUNCH: to the nearest of home and the rally points, at RTL_SPEED.
- DO_CHANGE_SPEED param2 > 0: the speed of the following legs. CONDITION_YAW: param1
  angle (absolute clockwise from north; param4 = 1 relative, param3 = -1
  counter-clockwise), held from the waypoint it follows on. DO_SET_ROI_LOCATION /
  DO_SET_ROI (a location): the bow points at it; DO_SET_ROI_NONE (or DO_SET_ROI at
  0, 0): back to the previous heading law. DO_SET_HOME: param1 = 1 the boat's
  position, else lat/lon. DO_FENCE_ENABLE: param1. DO_JUMP is unrolled (repeat -1
  capped at MAX_UNROLLED_ITEMS).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

from autopilot.core.frames import ned_heading_to_enu_yaw, planar_local_m, wrap_pi
from autopilot.core.trajectory import (
    CourseHeading,
    FixedHeading,
    HeadingLaw,
    RoiHeading,
    Trajectory,
)
from autopilot.planning.mission_executor import (
    MAX_UNROLLED_ITEMS,
    ConditionWatch,
    ItemAction,
    MissionItem,
    MissionSettings,
    MissionState,
    NavTarget,
    Plan,
    PlanError,
)
from autopilot.planning.paths import SAME_POINT_M, STILL_S, CirclePath, StationPath, chain
from autopilot.planning.waypoints import Waypoint, WaypointError, waypoint_trajectory
from links.gcs import Cmd

#: The highest MAV_CMD number of the navigation range (MAV_CMD_NAV_LAST), and the
#: navigation commands numbered above it (ArduPilot's AP_Mission::is_nav_cmd).
NAV_LAST = 95
NAV_ABOVE_LAST = frozenset({213, 42702, 42703})  # NAV_SET_YAW_SPEED, SCRIPT_TIME, ATTITUDE_TIME
#: Navigation items this boat runs.
RUN_NAV = frozenset({Cmd.NAV_WAYPOINT, Cmd.NAV_SPLINE_WAYPOINT, Cmd.NAV_LOITER_UNLIM,
                     Cmd.NAV_LOITER_TIME, Cmd.NAV_LOITER_TURNS, Cmd.NAV_RETURN_TO_LAUNCH,
                     Cmd.NAV_DELAY})
#: Do and condition items this boat runs (DO_JUMP is unrolled before).
RUN_DO = frozenset({Cmd.CONDITION_DELAY, Cmd.CONDITION_DISTANCE, Cmd.CONDITION_YAW,
                    Cmd.DO_CHANGE_SPEED, Cmd.DO_SET_HOME, Cmd.DO_SET_ROI_LOCATION,
                    Cmd.DO_SET_ROI_NONE, Cmd.DO_SET_ROI, Cmd.DO_FENCE_ENABLE, Cmd.DO_JUMP})
RUNS = RUN_NAV | RUN_DO
GATES = frozenset({Cmd.CONDITION_DELAY, Cmd.CONDITION_DISTANCE})
ROI_COMMANDS = frozenset({Cmd.DO_SET_ROI_LOCATION, Cmd.DO_SET_ROI_NONE, Cmd.DO_SET_ROI})
#: LOITER_TURNS' smallest radius [m] (ArduRover's AR_CIRCLE_RADIUS_MIN).
CIRCLE_RADIUS_MIN_M = 0.5


def is_nav(command: int) -> bool:
    """A navigation item (one the mission waits on), as ArduPilot classifies it."""
    return command <= NAV_LAST or command in NAV_ABOVE_LAST


def execution_order(items: Sequence[MissionItem], start_seq: int) -> list[int]:
    """Indices of the items in execution order from start_seq, DO_JUMPs unrolled."""
    out: list[int] = []
    jumps_left: dict[int, int] = {}
    k = max(start_seq, 1)
    while k < len(items) and len(out) < MAX_UNROLLED_ITEMS:
        item = items[k]
        if item.command == Cmd.DO_JUMP:
            left = jumps_left.setdefault(k, int(item.param2))
            if left != 0:
                jumps_left[k] = left - 1 if left > 0 else -1
                k = int(item.param1)
                continue
            k += 1
            continue
        out.append(k)
        k += 1
    return out


def roi_of(item: MissionItem, local) -> tuple[float, float] | None:
    """The region of interest an ROI item sets (None: cleared)."""
    if item.command == Cmd.DO_SET_ROI_NONE or (item.x == 0 and item.y == 0):
        return None
    return local(item)


def yaw_of(item: MissionItem, last_yaw_rad: float) -> float:
    """CONDITION_YAW's heading [rad ENU], unwrapped near last_yaw_rad."""
    angle = math.radians(item.param1)
    if item.param4 == 1.0:  # relative: clockwise positive unless direction -1
        direction = -1.0 if item.param3 == -1.0 else 1.0
        yaw = last_yaw_rad - direction * angle
    else:
        yaw = ned_heading_to_enu_yaw(angle)
    return last_yaw_rad + wrap_pi(yaw - last_yaw_rad)


class _Builder:
    """Accumulates one plan's waypoints, leg speeds, targets, actions and watches."""

    def __init__(self, start_m: tuple[float, float], start_psi_rad: float,
                 state: MissionState, settings: MissionSettings) -> None:
        self.settings = settings
        self.start_psi = start_psi_rad
        self.state = state
        # x, y, yaw, hold, stop
        self.wps: list[list] = [[start_m[0], start_m[1], state.yaw_rad, 0.0, False]]
        self.speeds: list[float] = []
        self.last_yaw = state.yaw_rad if state.yaw_rad is not None else start_psi_rad
        self.radius = math.inf
        # (seq, waypoint index, hold offset, radius, order pos, leg state)
        self.events: list[tuple[int, int, float, float, int, MissionState]] = []
        self.actions: list[tuple[int, int, str, tuple]] = []  # after event, seq, kind, value
        self.watches: list[tuple[int, int, float, tuple[int, ...]]] = []

    @property
    def here(self) -> tuple[float, float]:
        return self.wps[-1][0], self.wps[-1][1]

    def add_point(self, seq: int, pos: int, x: float, y: float, yaw: float | None,
                  hold_s: float, radius_m: float, stop: bool = False,
                  speed_mps: float | None = None) -> None:
        leg_state = self.state
        last = self.wps[-1]
        if math.hypot(x - last[0], y - last[1]) >= SAME_POINT_M:
            self.wps.append([x, y, None, 0.0, False])
            self.speeds.append(speed_mps or self.state.speed_mps)
        wp = self.wps[-1]
        yaw = yaw if yaw is not None else self.state.yaw_rad
        if yaw is not None:
            wp[2] = yaw
            self.last_yaw = yaw
        wp[3] += hold_s
        wp[4] = wp[4] or stop
        self.radius = min(self.radius, radius_m)
        self.events.append((seq, len(self.wps) - 1, wp[3], radius_m, pos, leg_state))

    def add_hold(self, seq: int, pos: int, hold_s: float) -> None:
        wp = self.wps[-1]
        wp[3] += hold_s
        self.events.append((seq, len(self.wps) - 1, wp[3], self.settings.default_radius_m,
                            pos, self.state))

    def set_yaw(self, item: MissionItem) -> None:
        yaw = yaw_of(item, self.last_yaw)
        self.state = dataclasses.replace(self.state, yaw_rad=yaw)
        self.last_yaw = yaw
        self.wps[-1][2] = yaw

    def action(self, seq: int, kind: str, value: tuple = ()) -> None:
        self.actions.append((len(self.events) - 1, seq, kind, value))

    def heading_law(self) -> HeadingLaw | None:
        """The law of the whole plan when it is not the waypoints' own (ROI); None: the
        waypoint builder decides (yaw schedule with yaws, else LOS)."""
        return RoiHeading(*self.state.roi_m) if self.state.roi_m is not None else None

    def finish(self, kind_completes: bool, next_pos: int | None, start_speed_mps: float,
               extra_watch: ConditionWatch | None = None) -> Plan:
        wps, s = self.wps, self.settings
        if any(w[2] is not None for w in wps) and wps[0][2] is None:
            wps[0][2] = self.start_psi  # hold the vessel's own heading until the first yaw
        roi = self.heading_law()
        if len(wps) < 2:
            psi = wps[0][2] if wps[0][2] is not None else self.start_psi
            traj = Trajectory(StationPath(wps[0][0], wps[0][1], max(wps[0][3], STILL_S)),
                              roi or FixedHeading(psi), name="mission",
                              waypoint_times_s=(0.0,))
        else:
            try:
                traj = waypoint_trajectory(
                    [Waypoint(w[0], w[1], w[2] if roi is None else None, w[3], w[4])
                     for w in wps], self.speeds,
                    acceptance_radius_m=min(self.radius, 1e6), accel_max_mps2=s.accel_mps2,
                    t_lat_s=s.t_lat_s, name="mission", start_speed_mps=start_speed_mps)
            except WaypointError as exc:
                raise PlanError(f"mission waypoints: {exc}") from exc
            if roi is not None:
                traj = dataclasses.replace(traj, heading=roi)
        times = traj.waypoint_times_s
        targets = tuple(NavTarget(seq, times[k] + hold, wps[k][0], wps[k][1], radius, pos, st)
                        for seq, k, hold, radius, pos, st in self.events)

        def at(event: int) -> float:
            return targets[event].t_s if event >= 0 else 0.0

        actions = tuple(ItemAction(at(e), seq, kind, value) for e, seq, kind, value in self.actions)
        watches = [ConditionWatch(t, cmd, value, at(t - 1), deferred)
                   for t, cmd, value, deferred in self.watches if t < len(targets)]
        if extra_watch is not None and targets:
            watches.insert(0, extra_watch)
        return Plan(traj, targets, "mission", kind_completes, actions, tuple(watches),
                    next_pos, self.state)


class MissionRunner:
    """A stored mission's execution order and the plans it is flown as.

    Positions (`pos`) index the execution order (DO_JUMPs unrolled). Plans start where
    the boat is: `first` at the mission start, `after` where the previous plan stopped,
    `resume` at a target (a pause, a re-plan), `fire` when a condition watch holds."""

    def __init__(self, items: Sequence[MissionItem], home_m: tuple[float, float],
                 origin: tuple[float, float, float], settings: MissionSettings,
                 start_seq: int = 1, rally_m: Sequence[tuple[float, float]] = ()) -> None:
        self.items = items
        self.origin = origin
        self.settings = settings
        self.rally_m = tuple(rally_m)
        self.order = execution_order(items, start_seq)
        if not any(is_nav(items[i].command) and items[i].command in RUN_NAV
                   for i in self.order):
            raise PlanError("mission has no navigation item this boat runs (NAV_WAYPOINT, "
                            "LOITER, RTL, DELAY)")
        self.state0 = MissionState(settings.cruise_speed_mps, home_m=home_m)

    # --- geometry ----------------------------------------------------------------
    def local(self, item: MissionItem) -> tuple[float, float]:
        return planar_local_m(item.lat_deg, item.lon_deg, self.origin)

    def rtl_point(self, from_m: tuple[float, float], home_m: tuple[float, float]
                  ) -> tuple[float, float]:
        """The nearest of home and the rally points (ArduRover's RTL destination)."""
        return min((home_m, *self.rally_m),
                   key=lambda p: math.hypot(p[0] - from_m[0], p[1] - from_m[1]))

    # --- plans ---------------------------------------------------------------------
    def first(self, start_m: tuple[float, float], start_psi_rad: float) -> Plan:
        return self.segment(0, start_m, start_psi_rad, 0.0, self.state0)

    def after(self, plan: Plan, start_m: tuple[float, float], start_psi_rad: float
              ) -> Plan | None:
        """The plan that follows `plan` (None: the mission is complete)."""
        if plan.next_pos is None:
            return None
        return self.segment(plan.next_pos, start_m, start_psi_rad, 0.0,
                            plan.state or self.state0)

    def resume(self, target: NavTarget, start_m: tuple[float, float], start_psi_rad: float,
               start_speed_mps: float = 0.0, state: MissionState | None = None) -> Plan:
        """Fly on to `target` from where the boat is, in the state its leg was flown in
        (or `state`: a commanded speed, heading or ROI)."""
        return self.segment(target.order_pos, start_m, start_psi_rad, start_speed_mps,
                            state or target.state or self.state0)

    def fire(self, watch: ConditionWatch, target: NavTarget, start_m: tuple[float, float],
             start_psi_rad: float, start_speed_mps: float) -> Plan:
        """The watch holds: its do-items act now (a nested condition starts a new watch
        on the same leg) and the rest is re-planned from here."""
        state = target.state or self.state0
        actions: list[ItemAction] = []
        rest: ConditionWatch | None = None
        last_yaw = state.yaw_rad if state.yaw_rad is not None else start_psi_rad
        for k, pos in enumerate(watch.deferred):
            item = self.items[self.order[pos]]
            c = item.command
            if c in GATES:
                rest = ConditionWatch(0, c, item.param1, 0.0, watch.deferred[k + 1:])
                break
            if c == Cmd.DO_CHANGE_SPEED:
                if item.param2 > 0.0:
                    state = dataclasses.replace(state, speed_mps=item.param2)
            elif c in ROI_COMMANDS:
                state = dataclasses.replace(state, roi_m=roi_of(item, self.local))
            elif c == Cmd.CONDITION_YAW:
                last_yaw = yaw_of(item, last_yaw)
                state = dataclasses.replace(state, yaw_rad=last_yaw)
            elif c == Cmd.DO_SET_HOME:
                home_m, value = self._home(item, start_m)
                state = dataclasses.replace(state, home_m=home_m)
                actions.append(ItemAction(0.0, item.seq, "home", value))
            elif c == Cmd.DO_FENCE_ENABLE:
                actions.append(ItemAction(0.0, item.seq, "fence", (int(item.param1),)))
            else:
                actions.append(ItemAction(0.0, item.seq, "skip", (c,)))
        plan = self.segment(target.order_pos, start_m, start_psi_rad, start_speed_mps, state,
                            rest if rest is not None and rest.deferred else None)
        return dataclasses.replace(plan, actions=(*actions, *plan.actions))

    def _home(self, item: MissionItem, here_m: tuple[float, float]
              ) -> tuple[tuple[float, float], tuple]:
        if item.param1 == 1.0:
            return here_m, ()
        return self.local(item), (item.lat_deg, item.lon_deg)

    def segment(self, pos: int, start_m: tuple[float, float], start_psi_rad: float,
                start_speed_mps: float, state: MissionState,
                extra_watch: ConditionWatch | None = None) -> Plan:
        """The plan that starts at execution-order position `pos` (module doc)."""
        s = self.settings
        b = _Builder(start_m, start_psi_rad, state, s)
        order, items = self.order, self.items
        next_pos: int | None = None
        completes = True
        p = pos
        while p < len(order):
            item = items[order[p]]
            c = item.command
            if c in (Cmd.NAV_WAYPOINT, Cmd.NAV_SPLINE_WAYPOINT, Cmd.NAV_LOITER_TIME,
                     Cmd.NAV_LOITER_UNLIM):
                at_boat = c != Cmd.NAV_WAYPOINT and c != Cmd.NAV_SPLINE_WAYPOINT \
                    and item.x == 0 and item.y == 0
                x, y = b.here if at_boat else self.local(item)
                yaw = None
                if c == Cmd.NAV_WAYPOINT and math.isfinite(item.param4):
                    yaw = ned_heading_to_enu_yaw(math.radians(item.param4))
                    yaw = b.last_yaw + wrap_pi(yaw - b.last_yaw)
                radius = item.param2 if c == Cmd.NAV_WAYPOINT and item.param2 > 0 else (
                    s.default_radius_m)
                hold = max(item.param1, 0.0) if c != Cmd.NAV_LOITER_UNLIM else 0.0
                b.add_point(item.seq, p, x, y, yaw, hold, radius)
                if c == Cmd.NAV_LOITER_UNLIM:
                    completes = False
                    break
            elif c == Cmd.NAV_LOITER_TURNS:
                if b.events:
                    next_pos = p
                    break
                plan = self._circle(p, item, start_m, start_psi_rad, start_speed_mps, b.state)
                early = tuple(ItemAction(0.0, seq, kind, value)
                              for _e, seq, kind, value in b.actions)  # before any target
                return dataclasses.replace(plan, actions=early)
            elif c == Cmd.NAV_RETURN_TO_LAUNCH:
                x, y = self.rtl_point(b.here, b.state.home_m)
                b.add_point(item.seq, p, x, y, None, 0.0, s.default_radius_m, stop=True,
                            speed_mps=s.rtl_speed)
            elif c == Cmd.NAV_DELAY:
                b.add_hold(item.seq, p, max(item.param1, 0.0))
            elif c in GATES:
                q, deferred = p + 1, []
                while q < len(order) and not is_nav(items[order[q]].command):
                    deferred.append(q)
                    q += 1
                if deferred:
                    b.watches.append((len(b.events), c, float(item.param1), tuple(deferred)))
                p = q
                continue
            elif c == Cmd.CONDITION_YAW:
                b.set_yaw(item)
            elif c == Cmd.DO_CHANGE_SPEED:
                if item.param2 > 0.0:
                    b.state = dataclasses.replace(b.state, speed_mps=item.param2)
            elif c in ROI_COMMANDS:
                roi = roi_of(item, self.local)
                if roi != b.state.roi_m:
                    if b.events:  # the heading law changes: this plan stops here
                        b.wps[-1][4] = True
                        next_pos = p
                        break
                    b.state = dataclasses.replace(b.state, roi_m=roi)
            elif c == Cmd.DO_SET_HOME:
                home_m, value = self._home(item, b.here)
                b.state = dataclasses.replace(b.state, home_m=home_m)
                b.action(item.seq, "home", value)
            elif c == Cmd.DO_FENCE_ENABLE:
                b.action(item.seq, "fence", (int(item.param1),))
            else:
                b.action(item.seq, "skip", (c,))
            p += 1
        return b.finish(completes, next_pos, start_speed_mps, extra_watch)

    def _circle(self, pos: int, item: MissionItem, start_m: tuple[float, float],
                start_psi_rad: float, start_speed_mps: float, state: MissionState) -> Plan:
        """NAV_LOITER_TURNS: to the nearest point of the circle, then the turns."""
        s = self.settings
        cx, cy = start_m if item.x == 0 and item.y == 0 else self.local(item)
        radius = max(abs(item.param3), CIRCLE_RADIUS_MIN_M)
        direction = 1.0 if item.param3 < 0.0 else -1.0  # ENU: +1 counter-clockwise
        dx, dy = start_m[0] - cx, start_m[1] - cy
        phi0 = math.atan2(dy, dx) if math.hypot(dx, dy) > SAME_POINT_M else start_psi_rad
        circle = CirclePath(cx, cy, radius, phi0, direction, max(int(item.param1), 0),
                            state.speed_mps, s.accel_mps2)
        entry = circle.point(phi0)
        parts = []
        if math.hypot(entry[0] - start_m[0], entry[1] - start_m[1]) >= SAME_POINT_M:
            parts.append(waypoint_trajectory(
                [start_m, entry], state.speed_mps, acceptance_radius_m=s.default_radius_m,
                accel_max_mps2=s.accel_mps2, t_lat_s=s.t_lat_s,
                start_speed_mps=start_speed_mps).path)
        parts.append(circle)
        path = chain(parts)
        if state.roi_m is not None:
            heading: HeadingLaw = RoiHeading(*state.roi_m)
        elif state.yaw_rad is not None:
            heading = FixedHeading(state.yaw_rad)
        else:
            heading = CourseHeading()  # LOS would look across a tight circle
        traj = Trajectory(path, heading, name="mission",
                          waypoint_times_s=(0.0, path.duration_s))
        end = path.evaluate(path.duration_s)
        target = NavTarget(item.seq, path.duration_s, end.x_m, end.y_m, s.default_radius_m,
                           pos, state)
        next_pos = pos + 1 if pos + 1 < len(self.order) else None
        return Plan(traj, (target,), "mission", True, (), (), next_pos, state)


def mission_plan(items: Sequence[MissionItem], home: tuple[float, float, float],
                 start_m: tuple[float, float], start_psi_rad: float,
                 settings: MissionSettings, start_seq: int = 1,
                 origin: tuple[float, float, float] | None = None,
                 rally_m: Sequence[tuple[float, float]] = ()) -> Plan:
    """The first plan of a stored mission (item 0 = home) from the vessel's position.

    Waypoints are converted into the local frame whose geodetic origin is `origin` (the
    frame the state is expressed in; home when None); RTL goes to home in that frame.
    Raises PlanError when the mission has no navigation item or its waypoints cannot
    form a trajectory (the message names the item)."""
    origin = home if origin is None else origin
    runner = MissionRunner(items, planar_local_m(home[0], home[1], origin), origin, settings,
                           start_seq, rally_m)
    return runner.first(start_m, start_psi_rad)
