"""The vehicle: modes and arming, plans, and the control step both runners drive.

`Vehicle.on_frame(frame)` is the whole per-frame control path. The autopilot process
calls it for each frame from the simulator link; the offline runner calls it with frames
built straight from the simulator. Both therefore fly exactly the same code. It uses
only the frame's sim time on the control path (the wall clock only times out a silent
joystick or GUIDED setpoint, which arrive on it), which is what makes lockstep runs
deterministic. Commands return the reason for a refusal, or None; what the operator
should hear is queued as events (`take_events`), which the MAVLink services encode.
No MAVLink, no sockets here.

Per mode (modes.py decides which mode; docs/ardurover.md#modes):
- MANUAL and ACRO fly the pilot's sticks (manual.py);
- HOLD, LOITER, GUIDED, RTL, SMART_RTL and AUTO are behaviours (behaviours/): each
  gives a reference per frame, and ONE TrackingController tracks whichever is active,
  so PID integrators, feedforward and disturbance observer carry over a mode change.
  A track plan starts with a fresh controller, so a rehearsal reproduces the offline
  runner exactly.
AUTO's plan source and starts live in auto_plans.py, the operator's other commands in
operator_commands.py (mixins of this class).
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from autopilot.control.controller import ControlOutput, TrackingController
from autopilot.control.esc_monitor import EscMonitor
from autopilot.control.rate_loop import RateSpeedLoop
from autopilot.core.frames import local_enu_to_geodetic, planar_local_m
from autopilot.core.messages import EscSample, EstimatorStatus, SensorFrame, VehicleState
from autopilot.core.params import ParamStore
from autopilot.core.trajectory import Trajectory
from autopilot.core.vehicle_model import VehicleModel, load_vehicle_model
from autopilot.navigation.complementary import ComplementaryEstimator
from autopilot.navigation.estimator import NavEstimator
from autopilot.planning.breadcrumbs import Breadcrumbs
from autopilot.planning.mission_executor import MissionSettings
from autopilot.planning.rally import rtl_destination
from autopilot.planning.transit import TransitSettings
from autopilot.vehicle import settings
from autopilot.vehicle.auto_plans import AutoPlans
from autopilot.vehicle.battery import BatteryMonitor
from autopilot.vehicle.behaviours.auto import Auto, Run
from autopilot.vehicle.behaviours.base import Behaviour
from autopilot.vehicle.behaviours.station import Hold, Loiter, LoiterSettings
from autopilot.vehicle.behaviours.transit import Guided, Transit
from autopilot.vehicle.control_log import ControlLog
from autopilot.vehicle.events import (
    Event,
    HomeSet,
    StateChanged,
    StatusText,
    ThrusterFailed,
)
from autopilot.vehicle.failsafe.checks import FailsafeChecks
from autopilot.vehicle.manual import (
    Acro,
    Pilot,
    Sticks,
    allocation_config,
    manual_wrench,
    wrench_pwm,
)
from autopilot.vehicle.modes import ModeMachine, ModeReason, Need
from autopilot.vehicle.motor_test import MotorTest
from autopilot.vehicle.operator_commands import OperatorCommands
from links.gcs import EKF_HEALTHY, Cmd, EkfFlag, MissionType, Mode, Severity
from links.sim import N_THRUSTERS, NEUTRAL_PWM_US

_NEUTRAL = np.full(N_THRUSTERS, NEUTRAL_PWM_US)


class MissionSource(Protocol):
    """The stored mission as the vehicle sees it (the MAVLink mission store is one)."""

    current_seq: int

    def items(self, mission_type: int) -> list: ...

    def set_current(self, seq: int) -> object: ...

    def set_home(self, lat_e7: int, lon_e7: int, alt_m: float) -> None: ...


_NO_ITEMS: tuple = ()


class _NoMission:
    """A vehicle with no mission store (the offline runner flies tracks only)."""

    current_seq = 1

    def items(self, _mission_type: int) -> tuple:
        return _NO_ITEMS

    def set_current(self, seq: int) -> None:
        self.current_seq = seq

    def set_home(self, lat_e7: int, lon_e7: int, alt_m: float) -> None:
        pass


class Vehicle(AutoPlans, OperatorCommands, FailsafeChecks):
    """Modes, arming, plans and the control step of one RoboBoat."""

    def __init__(self, params: ParamStore, *, model: VehicleModel | None = None,
                 log: ControlLog | None = None, mission: MissionSource | None = None,
                 ideal_actuators: bool = False) -> None:
        self.params = params
        self.model = model or load_vehicle_model()
        self.log = log
        self.mission = mission if mission is not None else _NoMission()
        #: Thesis reproduction: thrusts are commanded directly (no ESC, no PWM).
        self.ideal_actuators = ideal_actuators
        self._sim_alive = False  # set by the owner from the sim link (wall clock)
        self._sim_seen = False  # frames have come at all (the sim link failsafe needs it)
        self.sim_link_lost = False
        self.track: Trajectory | None = None
        self.plan_source: str | None = None  # "mission" | "track": the last upload
        self.frame: SensorFrame | None = None
        self.voltage_v: float | None = None
        self.current_a: np.ndarray | None = None
        self.esc: EscSample | None = None  # the latest ESC telemetry
        self.battery = BatteryMonitor(params)
        self.last_pwm: np.ndarray = _NEUTRAL.copy()
        self.last_output: ControlOutput | None = None
        #: Wall time the owning ground station (SYSID_MYGCS) was last heard: its
        #: HEARTBEAT or MANUAL_CONTROL (the GCS failsafe's input; None: never).
        self.gcs_last_seen_wall_s: float | None = None
        self._now_wall_s = 0.0
        self._events: list[Event] = []
        self._advancing = False  # the vehicle itself moves the mission's current item
        self._reset()
        params.add_listener(self._on_param)

    def _reset(self, ever_armed: bool = False) -> None:
        """Power-on state (also what a reboot returns to; parameters, mission, track
        and the simulator link stay)."""
        self.modes = ModeMachine({Need.POSITION: self._position_problem,
                                  Need.HOME: self._home_problem,
                                  Need.RETURN_PATH: self._return_path_problem,
                                  Need.PLAN: self.plan_problem}, self.prearm_problem)
        self.modes.ever_armed = ever_armed
        self.home: tuple[float, float, float] | None = None
        # Geodetic origin of the local ENU frame the state is expressed in (ArduPilot's
        # EKF origin); home is where the first fix was. They differ when the boat does
        # not start at the frame origin.
        self.origin: tuple[float, float, float] | None = None
        self.state: tuple[float, float, float, float, float, float] | None = None
        self.monitor = EscMonitor()
        self.behaviour: Behaviour | None = None  # the mode's, except AUTO's
        self.auto: Auto | None = None  # AUTO's, kept across modes so it can resume
        self.ctrl: TrackingController | None = None
        self.acro: Acro | None = None
        self.pilot = Pilot()
        self.breadcrumbs = Breadcrumbs(float(self.params["SRTL_ACCURACY"]),
                                       int(self.params["SRTL_POINTS"]))
        self.motor_test: MotorTest | None = None
        #: DO_FENCE_ENABLE's last word (None: never given, or FENCE_ENABLE changed since)
        self.fence_enabled: bool | None = None
        self._reset_failsafes()
        self._auto_pending: str | None = None  # "start" | "resume" at the next armed frame
        self._auto_stale = False  # the plan source changed since self.auto was built
        self._started = True  # the mode's behaviour has planned from a state
        self._mode_request: tuple[Mode, ModeReason] | None = None
        self._answering = ever_armed  # frames are answered once outputs were ever live
        self._esc_usec: int | None = None
        self._estimator: ComplementaryEstimator | None = None
        self.nav: NavEstimator | None = None  # AHRS_EKF_TYPE = 3 (docs/navigation.md)
        self._last_answered_usec: int | None = None

    # ------------------------------------------------------------------ state
    @property
    def mode(self) -> Mode:
        return self.modes.mode

    @property
    def sim_alive(self) -> bool:
        """Frames arrive (the owner sets it from the sim link's wall-clock timeout)."""
        return self._sim_alive

    @sim_alive.setter
    def sim_alive(self, alive: bool) -> None:
        if alive != self._sim_alive:
            self.sim_link_changed(alive)
        self._sim_alive = alive

    @property
    def armed(self) -> bool:
        return self.modes.armed

    @property
    def ever_armed(self) -> bool:
        return self.modes.ever_armed

    @property
    def outputs_live(self) -> bool:
        """The ESCs take pulses (the sim link's armed flag): armed, or a motor test."""
        return self.armed or self.motor_test is not None

    @property
    def sim_time_s(self) -> float:
        return self.frame.t_s if self.frame is not None else 0.0

    @property
    def wall_time_s(self) -> float:
        return self._now_wall_s

    @property
    def run(self) -> Run | None:
        """AUTO's running (or last) plan."""
        return self.auto.run if self.auto is not None else None

    @property
    def home_m(self) -> tuple[float, float]:
        """Home in the local frame."""
        return planar_local_m(self.home[0], self.home[1], self.origin)

    def local_m(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        return planar_local_m(lat_deg, lon_deg, self.origin)

    def vehicle_state(self) -> VehicleState:
        return VehicleState(self.sim_time_s, *self.state)

    def failed_thrusters(self) -> set[int]:
        """Thrusters (0..3) out of the allocation: found dead, or disabled by hand."""
        return set(self.monitor.failed) | settings.disabled_thrusters(self.params)

    def estimator_status(self) -> EstimatorStatus:
        """How far the state the loop flies on can be trusted (EKF_STATUS_REPORT)."""
        if settings.feedback_source(self.params) == settings.AHRS_EKF3:
            return (self.nav.status() if self.nav is not None
                    else EstimatorStatus(int(EkfFlag.UNINITIALIZED)))
        if self.state is None:
            return EstimatorStatus(int(EkfFlag.UNINITIALIZED))
        return EstimatorStatus(int(EKF_HEALTHY))  # truth, or a filter that reports none

    def supply_voltage_v(self) -> float:
        """The measured supply voltage, or the model's nominal one before any report."""
        return self.voltage_v if self.voltage_v is not None else self.model.nominal_supply_v

    def rally_points_m(self) -> list[tuple[float, float]]:
        """The stored rally points (NAV_RALLY_POINT items) in the local frame."""
        return [self.local_m(i.lat_deg, i.lon_deg) for i in self.mission.items(MissionType.RALLY)
                if i.command == Cmd.NAV_RALLY_POINT and (i.x, i.y) != (0, 0)]

    def rtl_target_m(self) -> tuple[float, float]:
        """Home or the nearest rally point, as AP_Rally chooses (planning/rally.py); home
        while there is no position estimate yet."""
        if self.state is None:
            return self.home_m
        return rtl_destination((self.state[0], self.state[1]), self.home_m,
                               self.rally_points_m(), float(self.params["RALLY_LIMIT_KM"]),
                               bool(int(self.params["RALLY_INCL_HOME"])))

    def nav_target_m(self) -> tuple[float, float] | None:
        """The point the active mode is making for (NAV_CONTROLLER_OUTPUT)."""
        b = self._mode_behaviour()
        return b.target_m() if b is not None else None

    def mission_active(self) -> bool:
        """AUTO is flying its plan now (MISSION_CURRENT's ACTIVE)."""
        return (self.armed and self.mode == Mode.AUTO and self.auto is not None
                and self.auto.active and self._auto_pending is None)

    # ------------------------------------------------------------------ settings
    def transit_settings(self) -> TransitSettings:
        return settings.transit_settings(self.params)

    def mission_settings(self) -> MissionSettings:
        return settings.mission_settings(self.params)

    def loiter_settings(self) -> LoiterSettings:
        return settings.loiter_settings(self.params)

    def speed_default(self, rtl: bool = False) -> float:
        return settings.speed_default(self.params, rtl)

    def reach_grace_s(self) -> float:
        return float(self.params["WP_REACH_GRACE_S"])

    # ------------------------------------------------------------------ events
    def take_events(self) -> list[Event]:
        out, self._events = self._events, []
        return out

    def emit(self, event: Event) -> None:
        self._events.append(event)

    def statustext(self, severity: int, text: str) -> None:
        """Tell the operator (queued as an event, and logged with its sim time)."""
        self._events.append(StatusText(self.sim_time_s, severity, text))
        if self.log is not None:
            self.log.statustext(self.sim_time_s, severity, text)

    def _state_changed(self) -> None:
        self._events.append(StateChanged(self.sim_time_s, self.mode, self.armed,
                                         int(self.modes.reason)))

    def _new_controller(self) -> TrackingController:
        return TrackingController(None, settings.gains_from_params(self.params), self.model,
                                  settings.controller_config(self.params, self.ideal_actuators),
                                  failed=self.failed_thrusters())

    def _on_param(self, name: str, _old: object, _new: object) -> None:
        if name == "FENCE_ENABLE":
            self.fence_enabled = None  # the parameter's word overrides DO_FENCE_ENABLE's
        if name in settings.NAV_PARAMS or name == "AHRS_EKF_TYPE":
            self.nav = None  # rebuilt from the new settings at the next frame
        ctrl = self.ctrl
        if name.startswith("SRTL_") and not self.armed:
            self.breadcrumbs = Breadcrumbs(float(self.params["SRTL_ACCURACY"]),
                                           int(self.params["SRTL_POINTS"]))
        if ctrl is None:
            return
        if name.startswith("PID_"):
            ctrl.set_gains(settings.gains_from_params(self.params))
        elif name in settings.CONTROLLER_PARAMS:
            if name.startswith("THR_") and not settings.thrust_limits_valid(self.params):
                return  # the allocator keeps its last valid limits
            ctrl.reconfigure(settings.controller_config(self.params, self.ideal_actuators))
        elif name == "THR_DISABLE":
            ctrl.set_failed(self.failed_thrusters())

    # ------------------------------------------------------------------ guards
    def prearm_problem(self) -> str | None:
        """Why the vehicle may not arm now (None: it may)."""
        if not self.sim_alive:
            return "no simulator link"
        if settings.feedback_source(self.params) == settings.AHRS_EKF3:
            problem = (self.nav.prearm_problem() if self.nav is not None
                       else "EKF3 waiting for a 3-D GPS fix and a heading")
            if problem is not None:
                return problem
        if self.home is None or self.state is None:
            return "no position (waiting for GPS fix and odometry)"
        if self.voltage_v is None:
            return "no ESC telemetry"
        if not settings.thrust_limits_valid(self.params):
            return "THR_MIN_N < 0 < THR_MAX_N violated"
        failed = self.failed_thrusters()
        if len(failed) >= 2:
            return f"thrusters {sorted(i + 1 for i in failed)} unavailable"
        if self.motor_test is not None:
            return "motor test running"
        problem = self.fence_prearm_problem()
        if problem is not None:
            return problem
        if self.mode == Mode.AUTO:
            problem = self.plan_problem()
            if problem is not None:
                return f"AUTO: {problem}"
        return None

    def _position_problem(self) -> str | None:
        return None if self.state is not None and self.home is not None else "no position"

    def _home_problem(self) -> str | None:
        return None if self.home is not None else "no home position"

    def _return_path_problem(self) -> str | None:
        if not self.breadcrumbs.active or not self.breadcrumbs.points:
            return "no return path recorded (SMART_RTL records from arming)"
        return None

    # ------------------------------------------------------------------ arming / modes
    def arm(self, force: bool = False) -> str | None:
        """Arm (force skips the pre-arm checks); returns the refusal's reason or None."""
        if self.armed:
            return None
        why = self.modes.arm(force)
        if why is not None:
            self.statustext(Severity.CRITICAL, f"PreArm: {why}")
            return why
        self._answering = True
        if self.state is not None:
            self.breadcrumbs.reset(self.state[0], self.state[1])
        if self.mode == Mode.AUTO:
            self._auto_pending = self._auto_entry()
        elif self.behaviour is not None and self.state is not None:
            self.behaviour.start(self)  # plan from where the boat is now
        self.statustext(Severity.INFO, "Armed")
        self._state_changed()
        return None

    def disarm(self) -> None:
        if not self.armed:
            return
        self.modes.disarm()
        self._auto_pending = None
        self.ctrl = None
        self.acro = None
        self.statustext(Severity.INFO, "Disarmed")
        self._state_changed()

    def set_mode(self, mode: int, reason: ModeReason = ModeReason.GCS_COMMAND) -> str | None:
        """Change mode; returns the refusal's reason (also said to the operator) or None."""
        if mode == self.mode:
            return None
        previous = self.mode
        why = self.modes.enter(mode, reason)
        if why is not None:
            self.statustext(Severity.WARNING, why)
            return why
        if previous == Mode.AUTO and self.auto is not None:
            self.auto.pause(self)
        self._auto_pending = self._auto_entry() if self.mode == Mode.AUTO else None
        self.behaviour = self._behaviour_for(self.mode)
        self._started = False
        if self.behaviour is not None and self.state is not None:
            self.behaviour.start(self)
            self._started = True
        if self.mode in (Mode.MANUAL, Mode.ACRO):
            self.ctrl = None  # a reference mode after this one starts its loop afresh
        self.acro = None
        self.statustext(Severity.INFO, f"Mode {self.mode.name}")
        self._state_changed()
        return None

    def request_mode(self, mode: Mode, reason: int) -> None:
        """A behaviour asks for a mode change (AUTO's MIS_DONE_BEHAVE), applied after
        the frame."""
        self._mode_request = (mode, ModeReason(reason))

    def _behaviour_for(self, mode: Mode) -> Behaviour | None:
        if mode == Mode.HOLD:
            return Hold()
        if mode == Mode.LOITER:
            return Loiter()
        if mode == Mode.GUIDED:
            return Guided()
        if mode == Mode.RTL:
            return Transit(Mode.RTL, [self.rtl_target_m()], self.speed_default(rtl=True),
                           on_arrival=_reached_destination)
        if mode == Mode.SMART_RTL:
            return Transit(Mode.SMART_RTL, self.breadcrumbs.way_back(),
                           self.speed_default(rtl=True), on_arrival=_reached_destination,
                           on_point=self.breadcrumbs.reached)
        return None

    def _mode_behaviour(self) -> Behaviour | None:
        return self.auto if self.mode == Mode.AUTO else self.behaviour

    @property
    def follower(self):
        """The trajectory the mode flies now (behaviours.base.Follower), or None: what
        the telemetry edge reads the reference track and the LOS point from."""
        b = self._mode_behaviour()
        return getattr(b, "follower", None) if b is not None else None

    def mission_start(self) -> str | None:
        """MISSION_START: AUTO from the current item; returns the refusal's reason or None."""
        problem = self.plan_problem()
        if problem is not None:
            why = f"Mission start refused: {problem}"
            self.statustext(Severity.WARNING, why)
            return why
        if self.mode == Mode.AUTO:
            running = self.auto is not None and self.auto.run is not None \
                and not self.auto.run.complete
            if self.armed and not running and self._auto_pending is None:
                self._auto_pending = "start"
            return None
        return self.set_mode(Mode.AUTO)

    def reboot(self) -> str | None:
        """PREFLIGHT_REBOOT_SHUTDOWN: back to the power-on state, parameters, mission
        and track kept (the simulator link keeps being answered with neutral PWM)."""
        if self.armed:
            return self._refused("Reboot refused: vehicle armed")
        self._reset(ever_armed=self._answering)
        self.modes.reason = ModeReason.REBOOT
        self.statustext(Severity.INFO, "Rebooted: parameters and mission kept")
        self._state_changed()
        return None

    # ------------------------------------------------------------------ control path
    def on_frame(self, frame: SensorFrame) -> np.ndarray | None:
        """One simulator frame; returns the PWM answering it, or None (not answered:
        outputs never live yet, or a re-sent frame already answered). Sim time only."""
        t = frame.t_s
        self.frame = frame
        if self.home is None and frame.gps is not None and frame.gps.fix_type >= 3:
            self._set_home(frame)
        if frame.esc is not None:
            self._on_esc(frame.esc, frame.time_usec, t)
        source = settings.feedback_source(self.params)
        if source == settings.AHRS_EKF3:
            self.state = self._ekf_state(frame)
        elif source == settings.AHRS_COMPLEMENTARY and self.home is not None:
            if self._estimator is None:
                self._estimator = ComplementaryEstimator(self.origin)
            self.state = self._estimator.update(frame)
        else:
            self.state = frame.truth
        self.frame_checks(t)
        if not self._answering or (self._last_answered_usec is not None
                                   and frame.time_usec <= self._last_answered_usec):
            return None
        out = None
        pwm = _NEUTRAL
        if self.motor_test is not None:
            pwm = self._motor_test_pwm(t)
        elif self.armed and self.state is not None:
            self._record_path()
            if self.mode == Mode.MANUAL:
                pwm = self._manual_pwm()
            elif self.mode == Mode.ACRO:
                pwm = self._acro_pwm()
            else:
                out = self._reference_step(t)
                if out is not None and out.pwm_us is not None:
                    pwm = out.pwm_us
        self.last_output = out
        self.last_pwm = np.array(pwm, dtype=float)
        self._last_answered_usec = frame.time_usec
        if self.log is not None:
            self.log.control(t, out, self.last_pwm, self.mode, self.armed)
        if self._mode_request is not None:
            mode, reason = self._mode_request
            self._mode_request = None
            self.set_mode(mode, reason)
        return self.last_pwm

    def _reference_step(self, t_s: float) -> ControlOutput | None:
        if self.mode == Mode.AUTO:
            pending, self._auto_pending = self._auto_pending, None
            if pending == "restart":
                self.set_mission_current(1)
            if pending in ("start", "restart"):
                self._start_auto()
            elif pending == "resume":
                self.auto.resume(self)
        elif not self._started and self.behaviour is not None:
            self.behaviour.start(self)
            self._started = True
        b = self._mode_behaviour()
        if b is None:
            return None
        state = VehicleState(t_s, *self.state)
        ref = b.reference(self, state)
        if self.ctrl is None:
            self.ctrl = self._new_controller()
        if self.mode == Mode.AUTO and self.auto is not None and self.auto.run is not None:
            self.auto.run.ctrl = self.ctrl
        return self.ctrl.track(ref, state, self.supply_voltage_v())

    def _ekf_state(self, frame: SensorFrame):
        """The EKF's estimate (None until it starts); built once home is known, rebuilt
        when one of its parameters changes (settings.NAV_PARAMS)."""
        if self.origin is None:
            return None
        if self.nav is None:
            self.nav = NavEstimator(self.origin, settings.nav_config(self.params))
        state = self.nav.update(frame)
        if self.log is not None:
            self.log.nav(self.nav.log_row(frame.t_s, self.nav.status().flags))
        return state

    def _record_path(self) -> None:
        if self.mode != Mode.SMART_RTL:
            why = self.breadcrumbs.update(self.state[0], self.state[1])
            if why is not None:
                self.statustext(Severity.WARNING, why)

    def _alloc(self):
        return allocation_config(self.model, float(self.params["THR_MAX_N"]),
                                 float(self.params["THR_MIN_N"]))

    def manual_sticks(self) -> Sticks | None:
        """The owning ground station's joystick while it is live, else None."""
        return self.pilot.live(self._now_wall_s)

    def _manual_pwm(self) -> np.ndarray:
        sticks = self.pilot.current(self._now_wall_s)
        tau = manual_wrench(sticks, float(self.params["MAN_FMAX_N"]),
                            float(self.params["MAN_MMAX_NM"]))
        return wrench_pwm(tau, self._alloc(), self.failed_thrusters(), self.supply_voltage_v())[0]

    def _acro_pwm(self) -> np.ndarray:
        p = self.params
        if self.acro is None:
            self.acro = Acro(RateSpeedLoop(settings.gains_from_params(p), self.model,
                                           (float(p["CUR_VX_MPS"]), float(p["CUR_VY_MPS"]))))
        dt = 1.0 / float(p["SCHED_LOOP_RATE"])
        tau = self.acro.wrench(self.pilot.current(self._now_wall_s), self.vehicle_state(),
                               math.radians(float(p["ACRO_TURN_RATE"])),
                               settings.acro_speed_max(p), float(p["WP_ACCEL"]), dt)
        pwm, forces = wrench_pwm(tau, self._alloc(), self.failed_thrusters(),
                                 self.supply_voltage_v())
        self.acro.loop.feedback_saturation(tau, forces.tau_achieved, forces.saturated)
        return pwm

    def _motor_test_pwm(self, t_s: float) -> np.ndarray:
        test = self.motor_test
        k = test.thruster - 1
        if self.current_a is not None:
            test.peak_current_a = max(test.peak_current_a, float(self.current_a[k]))
        if t_s >= test.until_s:
            self.motor_test = None
            self.statustext(Severity.INFO, test.summary())
            return _NEUTRAL
        pwm = _NEUTRAL.copy()
        pwm[k] = test.pwm_us(self.pilot.current(self._now_wall_s).throttle)
        return pwm

    def _on_esc(self, esc: EscSample, time_usec: int, t_s: float) -> None:
        """ESC telemetry measured over the last frame: compare with the PWM applied then."""
        # dt from integer microseconds: exact, so detection times do not depend on rounding
        dt = 0.0 if self._esc_usec is None else max(time_usec - self._esc_usec, 0) / 1e6
        self._esc_usec = time_usec
        self.voltage_v = esc.voltage_v
        self.current_a = esc.current_a
        self.esc = esc
        self.battery.update(esc, time_usec)
        if not self.armed or dt <= 0.0 or self.ideal_actuators:
            return
        new = self.monitor.update(self.last_pwm, esc.current_a, dt)
        for i in new:
            pwm, amps = float(self.last_pwm[i]), float(esc.current_a[i])
            self._events.append(ThrusterFailed(t_s, i + 1, pwm, amps))
            if self.log is not None:
                self.log.event(t_s, "thruster_failed", thruster=i + 1, pwm_us=pwm,
                               current_a=amps)
            self.statustext(Severity.CRITICAL,
                            f"thruster {i + 1} failed: commanded {pwm:.0f} us but draws "
                            f"{amps:.2f} A; excluded from allocation")
            if self.ctrl is not None:
                self.ctrl.set_failed(self.failed_thrusters())
        if new:
            self.thrusters_lost(new)

    def _set_home(self, frame: SensorFrame) -> None:
        g = frame.gps
        self.home = (g.lat_deg, g.lon_deg, g.alt_m)
        if frame.truth is not None:  # the fix is at truth (x, y) of the local frame
            x, y = frame.truth[0], frame.truth[1]
            self.origin = local_enu_to_geodetic(-x, -y, 0.0, self.home)
        else:
            self.origin = self.home
        self.mission.set_home(round(g.lat_deg * 1e7), round(g.lon_deg * 1e7), g.alt_m)
        self.statustext(Severity.INFO, f"Home {g.lat_deg:.7f} {g.lon_deg:.7f}")
        self._events.append(HomeSet(frame.t_s, *self.home))


def _reached_destination(ctx, _missed: bool) -> None:
    ctx.statustext(Severity.INFO, "Reached destination")
