"""The parameters as the loop's settings: one place maps parameter names to config.

Why: the vehicle, the controller and the planner take typed settings, never the
parameter store, so a parameter's meaning is decided here once.
"""

from __future__ import annotations

import math

from autopilot.control.controller import ControllerConfig
from autopilot.control.gains import AxisGains, Gains
from autopilot.core.params import ParamStore
from autopilot.navigation.ekf import EkfNoise
from autopilot.navigation.estimator import NavConfig
from autopilot.planning.fence import FenceAreas
from autopilot.planning.mission_executor import MissionSettings
from autopilot.planning.transit import TransitSettings
from autopilot.vehicle.behaviours.station import LoiterSettings
from autopilot.vehicle.failsafe.battery import BatteryLimits
from autopilot.vehicle.failsafe.fence import FenceConfig

#: AHRS_EKF_TYPE values: where the loop's state comes from (ArduPilot's numbers).
AHRS_COMPLEMENTARY = 0
AHRS_EKF3 = 3
AHRS_TRUTH = 10
#: Parameters the estimator is built from (a change restarts it: docs/navigation.md).
NAV_PARAMS = frozenset({
    "EK3_VELNE_M_NSE", "EK3_POSNE_M_NSE", "EK3_VEL_I_GATE", "EK3_POS_I_GATE",
    "EK3_GLITCH_RAD", "EK3_MAG_I_GATE", "EK3_YAW_M_NSE", "EK3_GYRO_P_NSE", "EK3_ACC_P_NSE",
    "EK3_GBIAS_P_NSE", "EK3_ABIAS_P_NSE", "EK3_TAU_OUTPUT", "EK3_SRC1_YAW", "GPS_DELAY_MS",
    "COMPASS_DEC", "COMPASS_OFS_X", "COMPASS_OFS_Y", "COMPASS_OFS_Z", "SCHED_LOOP_RATE"})

#: Parameters that change the running controller's configuration (not its gains).
CONTROLLER_PARAMS = frozenset({"FF_ENABLE", "CUR_VX_MPS", "CUR_VY_MPS", "DOB_ENABLE",
                               "DOB_FILTER_S", "THR_MAX_N", "THR_MIN_N"})


def gains_from_params(params: ParamStore) -> Gains:
    """The PID_* parameters as controller gains."""
    def axis(dof: str) -> AxisGains:
        return AxisGains(float(params[f"PID_{dof}_P"]), float(params[f"PID_{dof}_I"]),
                         float(params[f"PID_{dof}_D"]))
    return Gains(axis("X"), axis("Y"), axis("PSI"))


def controller_config(params: ParamStore, ideal_actuators: bool = False) -> ControllerConfig:
    """ControllerConfig from the parameters (ideal actuators: thrusts out, not PWM)."""
    return ControllerConfig(
        rate_hz=float(params["SCHED_LOOP_RATE"]), ideal_actuators=ideal_actuators,
        feedforward=bool(params["FF_ENABLE"]), f_max_n=float(params["THR_MAX_N"]),
        f_min_n=float(params["THR_MIN_N"]),
        current_estimate_mps=(float(params["CUR_VX_MPS"]), float(params["CUR_VY_MPS"])),
        disturbance_observer=bool(params["DOB_ENABLE"]),
        dob_filter_s=float(params["DOB_FILTER_S"]))


def thrust_limits_valid(params: ParamStore) -> bool:
    """THR_MIN_N < 0 < THR_MAX_N (the allocator needs both directions)."""
    return float(params["THR_MIN_N"]) < 0.0 < float(params["THR_MAX_N"])


def disabled_thrusters(params: ParamStore) -> set[int]:
    """Thrusters (0..3) switched off by hand with THR_DISABLE's bit mask."""
    mask = int(params["THR_DISABLE"])
    return {i for i in range(4) if mask & (1 << i)}


def speed_default(params: ParamStore, rtl: bool = False) -> float:
    """The speed of a leg nobody gave one: RTL_SPEED (RTL, SMART_RTL) if set, else
    WP_SPEED, else CRUISE_SPEED (ArduRover's Mode::get_speed_default)."""
    if rtl and float(params["RTL_SPEED"]) > 0.0:
        return float(params["RTL_SPEED"])
    wp_speed = float(params["WP_SPEED"])
    return wp_speed if wp_speed > 0.0 else float(params["CRUISE_SPEED"])


def mission_settings(params: ParamStore) -> MissionSettings:
    """What shapes a waypoint mission: cruise speed, radius, acceleration, look-ahead,
    the RTL legs' speed."""
    return MissionSettings(speed_default(params), float(params["WP_RADIUS"]),
                           float(params["WP_ACCEL"]), float(params["LOS_TLAT"]),
                           speed_default(params, rtl=True))


def transit_settings(params: ParamStore) -> TransitSettings:
    """What shapes the operator modes' references (WP_ACCEL, WP_RADIUS, LOS_TLAT,
    ATC_STR_RAT_MAX)."""
    return TransitSettings(float(params["WP_ACCEL"]), float(params["WP_RADIUS"]),
                           float(params["LOS_TLAT"]),
                           math.radians(float(params["ATC_STR_RAT_MAX"])))


def loiter_settings(params: ParamStore) -> LoiterSettings:
    """LOIT_RADIUS, LOIT_TYPE, LOIT_SPEED_GAIN with WP_SPEED and WP_RADIUS."""
    return LoiterSettings(float(params["LOIT_RADIUS"]), int(params["LOIT_TYPE"]),
                          float(params["LOIT_SPEED_GAIN"]), speed_default(params),
                          float(params["WP_RADIUS"]))


def acro_speed_max(params: ParamStore) -> float:
    """ACRO's speed at full stick: SPEED_MAX, else CRUISE_SPEED / CRUISE_THROTTLE
    (ArduRover's calc_speed_max; CRUISE_SPEED alone when the throttle is outside 5..100 %)."""
    cruise = float(params["CRUISE_SPEED"])
    throttle = float(params["CRUISE_THROTTLE"]) / 100.0
    if not 0.05 <= throttle <= 1.0:
        return cruise
    if float(params["SPEED_MAX"]) > 0.0:
        return float(params["SPEED_MAX"])
    return min(cruise / throttle, 30.0)


def feedback_source(params: ParamStore) -> int:
    """AHRS_EKF_TYPE: AHRS_EKF3, AHRS_COMPLEMENTARY or AHRS_TRUTH."""
    return int(params["AHRS_EKF_TYPE"])


def nav_config(params: ParamStore) -> NavConfig:
    """The estimator's settings from EK3_*, GPS_DELAY_MS, COMPASS_* and NAV_ARM_*."""
    f = lambda name: float(params[name])  # noqa: E731
    noise = EkfNoise(accel_mps2=f("EK3_ACC_P_NSE"), gyro_radps=f("EK3_GYRO_P_NSE"),
                     gyro_bias_radps2=f("EK3_GBIAS_P_NSE"),
                     accel_bias_mps3=f("EK3_ABIAS_P_NSE"), pos_gate=f("EK3_POS_I_GATE") / 100,
                     vel_gate=f("EK3_VEL_I_GATE") / 100, yaw_gate=f("EK3_MAG_I_GATE") / 100,
                     glitch_radius_m=f("EK3_GLITCH_RAD"))
    return NavConfig(
        noise=noise, gps_pos_noise_m=f("EK3_POSNE_M_NSE"),
        gps_vel_noise_mps=f("EK3_VELNE_M_NSE"), yaw_noise_rad=f("EK3_YAW_M_NSE"),
        yaw_source=int(params["EK3_SRC1_YAW"]), gps_delay_s=f("GPS_DELAY_MS") / 1000.0,
        tau_output_s=f("EK3_TAU_OUTPUT") / 100.0, declination_rad=f("COMPASS_DEC"),
        compass_offsets_gauss=(f("COMPASS_OFS_X") / 1000.0, f("COMPASS_OFS_Y") / 1000.0,
                               f("COMPASS_OFS_Z") / 1000.0),
        loop_rate_hz=f("SCHED_LOOP_RATE"), arm_pos_m=f("NAV_ARM_POS_M"),
        arm_yaw_rad=math.radians(f("NAV_ARM_YAW_DEG")))


def battery_limits(params: ParamStore) -> BatteryLimits:
    """The battery failsafe's BATT_* thresholds and actions."""
    f = lambda name: float(params[name])  # noqa: E731
    return BatteryLimits(f("BATT_CAPACITY"), f("BATT_LOW_VOLT"), f("BATT_CRT_VOLT"),
                         f("BATT_LOW_MAH"), f("BATT_CRT_MAH"), f("BATT_LOW_TIMER"),
                         int(params["BATT_FS_LOW_ACT"]), int(params["BATT_FS_CRT_ACT"]))


def fence_config(params: ParamStore, areas: FenceAreas) -> FenceConfig:
    """FENCE_TYPE, FENCE_RADIUS, FENCE_MARGIN with the uploaded areas."""
    return FenceConfig(int(params["FENCE_TYPE"]), float(params["FENCE_RADIUS"]),
                       float(params["FENCE_MARGIN"]), areas)
