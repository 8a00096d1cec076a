"""What an operator asks of the vehicle besides modes and arming: the ground station's
liveness and sticks, GUIDED targets, and the commands of docs/links.md#commands
(DO_CHANGE_SPEED, CONDITION_YAW, DO_SET_ROI, DO_PAUSE_CONTINUE, DO_SET_HOME,
DO_FENCE_ENABLE, DO_MOTOR_TEST). Each returns the reason for a refusal (also said to
the operator) or None; the active mode's behaviour does the work.

A mixin of `autopilot.vehicle.vehicle.Vehicle` (it uses the vehicle's state, origin,
home, mission, behaviours and events).
"""

from __future__ import annotations

import math

from autopilot.core.frames import local_enu_to_geodetic, ned_heading_to_enu_yaw, wrap_pi
from autopilot.planning.transit import HeadingChoice
from autopilot.vehicle.behaviours.base import Behaviour
from autopilot.vehicle.events import HomeSet
from autopilot.vehicle.manual import sticks_from_manual_control
from autopilot.vehicle.motor_test import MOTOR_TEST_TIMEOUT_MAX_S, MotorTest
from autopilot.vehicle.motor_test import refusal as motor_test_refusal
from links.gcs import Mode, Severity


class OperatorCommands:
    """The operator's commands (module doc)."""

    def gcs_seen(self, now_wall_s: float) -> None:
        """The owning ground station (SYSID_MYGCS) was heard: its HEARTBEAT or
        MANUAL_CONTROL (ArduPilot's sysid_mygcs_seen)."""
        self.gcs_last_seen_wall_s = now_wall_s

    def manual_control(self, y: int, z: int, r: int, now_wall_s: float) -> None:
        """MANUAL_CONTROL's axes (manual.py: y steering, z throttle, r lateral)."""
        self.pilot.set(sticks_from_manual_control(y, z, r), now_wall_s)

    def tick(self, now_wall_s: float) -> None:
        """The owner's wall clock (joystick and GUIDED setpoint timeouts and the GCS
        failsafe use it)."""
        self._now_wall_s = now_wall_s
        self.gcs_failsafe_check(now_wall_s)

    # ------------------------------------------------------------------ commands
    def _needs_behaviour(self, what: str) -> tuple[Behaviour | None, str | None]:
        b = self._mode_behaviour()
        if b is None or self.state is None:
            return None, f"{what}: not in a mode that can (mode {self.mode.name})"
        return b, None

    def _refused(self, why: str | None) -> str | None:
        if why is not None:
            self.statustext(Severity.WARNING, why)
        return why

    def guided_go_to(self, target_m: tuple[float, float], speed_mps: float | None = None,
                     yaw_rad: float | None = None) -> str | None:
        """GUIDED position target (local ENU metres; yaw rad ENU, None: along the way)."""
        if self.mode != Mode.GUIDED or self.state is None:
            return self._refused("Guided target refused: not in GUIDED" if self.state else
                                 "Guided target refused: no position")
        self.behaviour.go_to(self, target_m, speed_mps, yaw_rad)
        return None

    def guided_velocity(self, vx_mps: float, vy_mps: float, yaw_rad: float | None,
                        yaw_rate_radps: float | None) -> str | None:
        """GUIDED velocity (ENU) and/or heading (rad ENU) or yaw rate (rad/s, CCW)."""
        if self.mode != Mode.GUIDED or self.state is None:
            return "not in GUIDED"
        self.behaviour.velocity(self, vx_mps, vy_mps, yaw_rad, yaw_rate_radps)
        return None

    def change_speed(self, speed_mps: float) -> str | None:
        """DO_CHANGE_SPEED: the speed of the leg being flown."""
        b, why = self._needs_behaviour("Change speed")
        return self._refused(why or b.set_speed(self, speed_mps))

    def condition_yaw(self, angle_deg: float, rate_dps: float, direction: float,
                      relative: bool) -> str | None:
        """CONDITION_YAW as a command: turn to (or by) an angle at a rate (0: the default)."""
        b, why = self._needs_behaviour("CONDITION_YAW")
        if why is not None:
            return self._refused(why)
        psi = self.state[2]
        if relative:
            sign = -1.0 if direction == -1.0 else 1.0  # clockwise unless -1
            yaw = psi - sign * math.radians(angle_deg)
        else:
            yaw = psi + wrap_pi(ned_heading_to_enu_yaw(math.radians(angle_deg)) - psi)
        rate = math.radians(rate_dps) if rate_dps > 0.0 else None
        return self._refused(b.set_heading(self, HeadingChoice(yaw_rad=yaw, turn_rate_radps=rate)))

    def set_roi(self, lat_deg: float | None, lon_deg: float | None) -> str | None:
        """DO_SET_ROI_LOCATION (a point: the bow points at it) or DO_SET_ROI_NONE (None)."""
        b, why = self._needs_behaviour("ROI")
        if why is not None:
            return self._refused(why)
        roi = None if lat_deg is None else self.local_m(lat_deg, lon_deg)
        return self._refused(b.set_heading(self, HeadingChoice(roi_m=roi)))

    def pause(self) -> str | None:
        """DO_PAUSE_CONTINUE 0: stop at the stopping point, keeping the mode."""
        b, why = self._needs_behaviour("Pause")
        return self._refused(why or b.pause(self))

    def resume(self) -> str | None:
        """DO_PAUSE_CONTINUE 1: carry on."""
        b, why = self._needs_behaviour("Continue")
        return self._refused(why or b.resume(self))

    def set_home_here(self) -> str | None:
        """DO_SET_HOME param1 = 1: home is where the boat is."""
        if self.state is None or self.origin is None:
            return self._refused("Set home refused: no position")
        lat, lon, _ = local_enu_to_geodetic(self.state[0], self.state[1], 0.0, self.origin)
        return self.set_home_geodetic(lat, lon)

    def set_home_geodetic(self, lat_deg: float, lon_deg: float,
                          alt_m: float | None = None) -> str | None:
        """DO_SET_HOME at a location (RTL goes there; the local frame stays)."""
        if self.origin is None:
            return self._refused("Set home refused: no position yet")
        alt = alt_m if alt_m is not None else (self.home[2] if self.home else self.origin[2])
        self.home = (lat_deg, lon_deg, alt)
        self.mission.set_home(round(lat_deg * 1e7), round(lon_deg * 1e7), alt)
        self.statustext(Severity.INFO, f"Home {lat_deg:.7f} {lon_deg:.7f}")
        self._events.append(HomeSet(self.sim_time_s, *self.home))
        return None

    def set_home_from_mission(self, value: tuple) -> None:
        """A mission's DO_SET_HOME: () the boat's position, else (lat, lon)."""
        if value:
            self.set_home_geodetic(*value)
        else:
            self.set_home_here()

    def fence_enable(self, enable: int, seq: int | None = None) -> str | None:
        """DO_FENCE_ENABLE: 0 off, 1 on (2, floor only, means on for a boat)."""
        if enable not in (0, 1, 2):
            return self._refused(f"Fence enable {enable}: must be 0, 1 or 2")
        self.fence_enabled = enable != 0
        self.statustext(Severity.INFO, f"Fence {'enabled' if self.fence_enabled else 'disabled'}")
        return None

    def start_motor_test(self, thruster: float, throttle_type: float, value: float,
                         duration_s: float) -> str | None:
        """DO_MOTOR_TEST (motor_test.py)."""
        why = motor_test_refusal(thruster, throttle_type, value, self.armed)
        if why is not None:
            self.statustext(Severity.CRITICAL, f"Motor Test: {why}")
            return why
        until = self.sim_time_s + min(max(duration_s, 0.0), MOTOR_TEST_TIMEOUT_MAX_S)
        if self.motor_test is not None and self.motor_test.thruster == int(thruster):
            self.motor_test.until_s, self.motor_test.value = until, value
            return None
        self.motor_test = MotorTest(int(thruster), int(throttle_type), value, until)
        self._answering = True
        self.statustext(Severity.INFO, f"Motor Test: thruster {int(thruster)} for "
                                       f"{until - self.sim_time_s:g} s")
        return None
