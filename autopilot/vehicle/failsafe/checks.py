"""The vehicle's failsafes: each watches one cause, says what happened and what it did
(STATUSTEXT), records it as data (FailsafeChanged, events.jsonl kind "failsafe") and
says when the cause clears, staying in the mode it chose (docs/failsafes.md).

- GCS lost: wall clock, from `tick` (trigger.py);
- battery low / critical, fence breach: sim time, every control step (`frame_checks`);
- thrusters: from the ESC monitor's new failures (`thrusters_lost`);
- simulator link: when frames stop and come back (`sim_link_changed`).

A mixin of `autopilot.vehicle.vehicle.Vehicle` (it uses the vehicle's modes, events,
battery monitor, mission store and log).
"""

from __future__ import annotations

from autopilot.planning.fence import FenceAreas, FenceError, areas_from_items
from autopilot.vehicle import settings
from autopilot.vehicle.events import FailsafeChanged
from autopilot.vehicle.failsafe.actions import Action, modes_to_try
from autopilot.vehicle.failsafe.battery import BatteryFailsafe, Level
from autopilot.vehicle.failsafe.fence import (
    GIVE_UP_DISTANCE_M,
    FenceConfig,
    FenceMonitor,
    fence_names,
)
from autopilot.vehicle.failsafe.trigger import Change, FailsafeTrigger, gcs_lost
from autopilot.vehicle.manual import Pilot
from autopilot.vehicle.modes import ModeReason
from links.gcs import MissionType, Mode, Severity

FS_GCS_CONTINUE_IN_AUTO = 2  # FS_GCS_ENABLE: AUTO carries on (FS_GCS_ENABLED_CONTINUE_MISSION)
FS_OPTION_ACTIVE_IN_HOLD = 1  # FS_OPTIONS bit 0
_BATTERY_TYPE = {Level.LOW: "battery_low", Level.CRITICAL: "battery_critical"}


class FailsafeChecks:
    """The failsafes of one vehicle (module doc)."""

    def _reset_failsafes(self) -> None:
        """Power-on state of every failsafe (a reboot clears the latched battery level)."""
        self.gcs_failsafe = FailsafeTrigger()
        self.battery_failsafe = BatteryFailsafe()
        self.fence = FenceMonitor()
        self._fence_reported = False  # a breach was said while armed; its end is said too
        self._fence_items: tuple | None = None
        self._fence_areas: FenceAreas | None = FenceAreas()
        self._fence_origin: tuple | None = None
        self.thrusters_failsafe = False

    # ------------------------------------------------------------------ state
    def failsafe_active(self) -> bool:
        """A failsafe stands (HEARTBEAT system_status CRITICAL, as ArduRover's
        vehicle_system_status says for a triggered failsafe or a failsafed battery)."""
        return (self.gcs_failsafe.triggered or self.battery_failsafe.level > Level.NONE
                or self._fence_reported  # a breach acted on while armed, still standing
                or self.thrusters_failsafe or self.sim_link_lost)

    def fence_is_enabled(self) -> bool:
        """DO_FENCE_ENABLE's word if given since FENCE_ENABLE last changed, else FENCE_ENABLE."""
        if self.fence_enabled is not None:
            return self.fence_enabled
        return bool(int(self.params["FENCE_ENABLE"]))

    def fence_config(self) -> FenceConfig | None:
        """FENCE_* with the uploaded areas in the local frame (None: the fence list does
        not describe areas, or there is no origin yet)."""
        if self.origin is None:
            return None
        items = self.mission.items(MissionType.FENCE)  # replaced whole on each commit
        if items is not self._fence_items or self.origin != self._fence_origin:
            self._fence_items, self._fence_origin = items, self.origin
            try:
                self._fence_areas = areas_from_items(items, self.local_m)
            except FenceError as exc:
                self._fence_areas = None
                self.statustext(Severity.WARNING, f"Fence: {exc}")
        if self._fence_areas is None:
            return None
        return settings.fence_config(self.params, self._fence_areas)

    def fence_prearm_problem(self) -> str | None:
        """AC_Fence's pre-arm checks, while the fence is enabled."""
        if not self.fence_is_enabled():
            return None
        cfg = self.fence_config()
        if cfg is None:
            return "Polygon fence(s) invalid" if self.origin is not None else None
        problem = cfg.prearm_problem()
        if problem is None and self.fence.breaches & cfg.present:
            problem = f"Vehicle breaching {fence_names(self.fence.breaches & cfg.present)}"
        return problem

    # ------------------------------------------------------------------ actions
    def _failsafe_event(self, kind: str, active: bool, action: str) -> None:
        t = self.sim_time_s
        self._events.append(FailsafeChanged(t, kind, active, action, int(self.mode)))
        if self.log is not None:
            self.log.event(t, FailsafeChanged.KIND, type=kind, active=active, action=action,
                           mode=int(self.mode))

    def _take_action(self, action: int) -> str:
        """Run a failsafe action (actions.py); returns what was done."""
        if action == Action.TERMINATE:
            self.disarm()
            return "disarm"
        for mode in modes_to_try(action):
            if self.mode == mode or self.modes.refusal_to_enter(mode) is None:
                self.set_mode(mode, ModeReason.FAILSAFE)
                return mode.name
        return "none"

    # ------------------------------------------------------------------ GCS (wall clock)
    def gcs_failsafe_check(self, now_wall_s: float) -> None:
        """Rover's gcs_failsafe_check + failsafe_trigger (trigger.py)."""
        p = self.params
        enable = int(p["FS_GCS_ENABLE"])
        lost = enable != 0 and gcs_lost(self.gcs_last_seen_wall_s, now_wall_s,
                                        float(p["FS_GCS_TIMEOUT"]))
        may_act = self.mode != Mode.RTL and (
            self.mode != Mode.HOLD or int(p["FS_OPTIONS"]) & FS_OPTION_ACTIVE_IN_HOLD)
        change = self.gcs_failsafe.update(lost, now_wall_s, float(p["FS_TIMEOUT"]),
                                          bool(may_act))
        if change is Change.FIRED:
            self.statustext(Severity.WARNING, "GCS Failsafe")
            self.pilot = Pilot()  # RC overrides cleared: the joystick's last word goes
            if self.mode == Mode.AUTO and enable == FS_GCS_CONTINUE_IN_AUTO:
                self.statustext(Severity.WARNING, "Failsafe - Continuing Auto Mode")
                done = "continue"
            else:
                done = self._take_action(int(p["FS_ACTION"]))
            self._failsafe_event("gcs", True, done)
            self._state_changed()
        elif change is Change.CLEARED:
            self.statustext(Severity.INFO, "GCS Failsafe Cleared")
            self._failsafe_event("gcs", False, "none")
            self._state_changed()

    # ------------------------------------------------------------------ per control step
    def frame_checks(self, t_s: float) -> None:
        """Battery and fence, on every frame (sim time)."""
        self._battery_check(t_s)
        self._fence_check(t_s)

    def _battery_check(self, t_s: float) -> None:
        if not self.armed:
            return
        bat = self.battery.state()
        if bat is None:
            return
        lim = settings.battery_limits(self.params)
        level = self.battery_failsafe.update(lim, bat.voltage_v, bat.consumed_mah,
                                             self.battery.has_current, t_s)
        if level is None:
            return
        self.statustext(Severity.WARNING, f"Battery 1 is {level.name.lower()} "
                                          f"{bat.voltage_v:.2f}V used {bat.consumed_mah:.0f} mAh")
        action = lim.low_action if level == Level.LOW else lim.crt_action
        self._failsafe_event(_BATTERY_TYPE[level], True, self._take_action(action))
        self._state_changed()

    def _fence_check(self, t_s: float) -> None:
        if self.state is None or self.home is None:
            return
        cfg = self.fence_config() if self.fence_is_enabled() else None
        if cfg is None:
            self.fence.clear()
            self._fence_cleared_said()
            return
        here = (self.state[0], self.state[1])
        new = self.fence.check(cfg, here, self.home_m, t_s)
        if self.fence.breaches == 0:
            self._fence_cleared_said()
            return
        if not new or not self.armed:
            return
        depth = self.fence.depth_of(new, cfg, here, self.home_m)
        self.statustext(Severity.CRITICAL, f"{fence_names(new)} breached {depth:.1f} m")
        self._fence_reported = True
        action = int(self.params["FENCE_ACTION"])
        if action == Action.NONE:
            done = "report"
        elif depth <= GIVE_UP_DISTANCE_M:
            done = self._take_action(action)
        else:
            done = self._take_action(Action.HOLD)
        self._failsafe_event("fence", True, done)
        self._state_changed()

    def _fence_cleared_said(self) -> None:
        if self._fence_reported:
            self._fence_reported = False
            self.statustext(Severity.INFO, "Fence Failsafe Cleared")
            self._failsafe_event("fence", False, "none")
            self._state_changed()

    # ------------------------------------------------------------------ thrusters, sim link
    def thrusters_lost(self, new: list[int]) -> None:
        """The ESC monitor found thrusters `new` (0..3) dead: one out keeps the mission
        on three (thesis sim 5); two or more cannot track, so the boat holds as best the
        rest can."""
        failed = sorted(i + 1 for i in self.failed_thrusters())
        if len(failed) >= 2 and not self.thrusters_failsafe:
            self.thrusters_failsafe = True
            self.statustext(Severity.CRITICAL, f"Thrusters {', '.join(map(str, failed))} "
                                               "lost: cannot track, holding")
            self._failsafe_event("thrusters", True, self._take_action(Action.HOLD))
            self._state_changed()
        elif len(failed) == 1:
            self._failsafe_event("thrusters", True, "continue")

    def sim_link_changed(self, alive: bool) -> None:
        """Frames stopped (after some came) or came back (the owner's sim link timeout)."""
        if not alive and self._sim_seen and not self.sim_link_lost:
            self.sim_link_lost = True
            self.statustext(Severity.CRITICAL, "Sim link Failsafe: no sensor frames")
            self._failsafe_event("sim_link", True, "none")
            self._state_changed()
        elif alive:
            self._sim_seen = True
            if self.sim_link_lost:
                self.sim_link_lost = False
                self.statustext(Severity.INFO, "Sim link Failsafe Cleared")
                self._failsafe_event("sim_link", False, "none")
                self._state_changed()
