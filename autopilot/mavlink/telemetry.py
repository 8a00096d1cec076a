"""Telemetry messages built from what the vehicle knows now (read only, no side effects).

Positions and velocities come from the state the loop flies on (truth or estimate);
attitude and body rates from the frame. Every time field (time_boot_ms, time_usec) is
read from one `BootClock` (autopilot/mavlink/clock.py): the vehicle's sim time, never
decreasing. Fields follow ArduRover's senders (docs/links.md#streams).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable

import numpy as np

from links.sim import STANDARD_GRAVITY_MPS2 as _G_MPS2

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.core.frames import enu_yaw_to_ned_heading, local_enu_to_geodetic
from autopilot.mavlink.clock import BootClock
from autopilot.planning.mission_executor import TRACK_ITEM_SEQ
from autopilot.vehicle.vehicle import Vehicle
from links.gcs import Mode
from links.sim import NEUTRAL_PWM_US, PWM_HALF_RANGE_US

M = mavlink
# ArduPilot encodes flight_sw_version as major<<24 | minor<<16 | patch<<8 | type.
FLIGHT_SW_VERSION = (4 << 24) | (5 << 16) | (7 << 8) | M.FIRMWARE_VERSION_TYPE_OFFICIAL
_SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_GPS
            | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | M.MAV_SYS_STATUS_PREARM_CHECK)
#: POSITION_TARGET_GLOBAL_INT carries only a position, as ArduPilot's sender.
_POSITION_ONLY = (M.POSITION_TARGET_TYPEMASK_VX_IGNORE | M.POSITION_TARGET_TYPEMASK_VY_IGNORE
                  | M.POSITION_TARGET_TYPEMASK_VZ_IGNORE | M.POSITION_TARGET_TYPEMASK_AX_IGNORE
                  | M.POSITION_TARGET_TYPEMASK_AY_IGNORE | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                  | M.POSITION_TARGET_TYPEMASK_YAW_IGNORE
                  | M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
_UINT16_MAX = 0xFFFF
_CELL_MAX_MV = 0xFFFE  # BATTERY_STATUS: a cell field holds at most this; 0xFFFF = no cell


class Telemetry:
    """Message builders for one vehicle; `build(msg_id)` is what the streams call."""

    def __init__(self, vehicle: Vehicle, *, sysid: int, mission_current_msg: Callable,
                 capabilities: Callable[[], int], comm_errors: Callable[[], int],
                 clock: BootClock | None = None) -> None:
        self.v = vehicle
        self.sysid = sysid
        self._mission_current_msg = mission_current_msg
        self._capabilities = capabilities
        self._comm_errors = comm_errors
        self.clock = clock or BootClock(lambda: vehicle.sim_time_s)
        self._builders: dict[int, Callable] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            M.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position,
            M.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            M.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            M.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
            M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: self.servo_output,
            M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: self.nav_output,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
            M.MAVLINK_MSG_ID_RAW_IMU: self.raw_imu,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            M.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            M.MAVLINK_MSG_ID_RC_CHANNELS: self.rc_channels,
            M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: self.ekf_status,
            M.MAVLINK_MSG_ID_ESC_TELEMETRY_1_TO_4: self.esc_telemetry,
            M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: self.position_target,
            M.MAVLINK_MSG_ID_FENCE_STATUS: self.fence_status,
        }

    @property
    def served(self) -> frozenset[int]:
        return frozenset(self._builders)

    def build(self, msg_id: int):
        """One telemetry message (None when there is nothing to report yet)."""
        builder = self._builders.get(msg_id)
        return builder() if builder is not None else None

    # ------------------------------------------------------------------ identity
    def base_mode(self) -> int:
        bm = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.v.mode in (Mode.MANUAL, Mode.ACRO):  # the pilot's sticks fly these
            bm |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        else:
            bm |= (M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
                   | M.MAV_MODE_FLAG_STABILIZE_ENABLED)
        if self.v.armed:
            bm |= M.MAV_MODE_FLAG_SAFETY_ARMED
        return bm

    def heartbeat(self):
        """system_status CRITICAL while a failsafe stands (ArduRover's
        vehicle_system_status), else ACTIVE armed, STANDBY disarmed."""
        status = M.MAV_STATE_ACTIVE if self.v.armed else M.MAV_STATE_STANDBY
        if self.v.failsafe_active():
            status = M.MAV_STATE_CRITICAL
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_SURFACE_BOAT,
                                           M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                           self.base_mode(), int(self.v.mode), status, 3)

    def autopilot_version(self):
        return M.MAVLink_autopilot_version_message(
            self._capabilities(), FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
            0x5242_4F41_5400_0000 | self.sysid, [0] * 18)

    def home_position(self):
        v = self.v
        if v.home is None:
            return None
        lat, lon, alt = v.home
        return M.MAVLink_home_position_message(
            round(lat * 1e7), round(lon * 1e7), round(alt * 1000), 0.0, 0.0, 0.0,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, self.clock.time_usec())

    def extended_sys_state(self):
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED,
                                                     M.MAV_LANDED_STATE_UNDEFINED)

    # ------------------------------------------------------------------ mission
    def mission_current(self):
        v, run = self.v, self.v.run
        if run is None:
            state = None
        elif run.complete:
            state = M.MISSION_STATE_COMPLETE
        elif v.mission_active():
            state = M.MISSION_STATE_ACTIVE
        else:  # another mode, disarmed, or DO_PAUSE_CONTINUE
            state = M.MISSION_STATE_PAUSED
        if run is not None and run.plan.kind == "track":
            return M.MAVLink_mission_current_message(TRACK_ITEM_SEQ, 1, state, 0)
        if run is None and v.plan_source == "track":
            return M.MAVLink_mission_current_message(TRACK_ITEM_SEQ, 1,
                                                     M.MISSION_STATE_NOT_STARTED, 0)
        return self._mission_current_msg(state)

    # ------------------------------------------------------------------ state
    def _time_boot_ms(self) -> int:
        return self.clock.time_boot_ms()

    def sys_status(self):
        v = self.v
        health = 0
        if v.sim_alive:
            health |= (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                       | M.MAV_SYS_STATUS_SENSOR_3D_MAG)
            if v.home is not None:
                health |= M.MAV_SYS_STATUS_SENSOR_GPS
        if not v.failed_thrusters():
            health |= M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        if v.prearm_problem() is None:
            health |= M.MAV_SYS_STATUS_PREARM_CHECK
        present = _SENSORS
        enabled = _SENSORS
        mv, ca, pct = _UINT16_MAX, -1, -1
        if v.battery.enabled:
            present |= M.MAV_SYS_STATUS_SENSOR_BATTERY
            enabled |= M.MAV_SYS_STATUS_SENSOR_BATTERY
            bat = v.battery.state()
            if bat is not None and v.battery_failsafe.level == 0:  # a failsafed pack is unhealthy
                health |= M.MAV_SYS_STATUS_SENSOR_BATTERY
            if bat is not None:
                mv = min(round(bat.voltage_v * 1000), _UINT16_MAX)
                ca = _clamp_i16(bat.current_a * 100)
                pct = -1 if bat.remaining_pct is None else bat.remaining_pct
        cfg = v.fence_config()
        if cfg is not None and cfg.present:  # AC_Fence's sys_status_present/enabled/failed
            present |= M.MAV_SYS_STATUS_GEOFENCE
            if v.fence_is_enabled() and int(v.params["FENCE_ACTION"]) != 0:
                enabled |= M.MAV_SYS_STATUS_GEOFENCE
            if not v.fence.breaches:
                health |= M.MAV_SYS_STATUS_GEOFENCE
        return M.MAVLink_sys_status_message(
            present, enabled, health, 0, mv, ca, pct, 0,
            min(self._comm_errors(), 0xFFFF), 0, 0, 0, 0, 0, 0, 0)

    def gps_raw(self):
        v = self.v
        g = v.frame.gps if v.frame is not None else None
        if g is None:
            if v.home is None:
                return None
            lat, lon, alt = v.home
            fix = M.GPS_FIX_TYPE_3D_FIX
        else:
            lat, lon, alt, fix = g.lat_deg, g.lon_deg, g.alt_m, g.fix_type
        if v.state is not None and v.origin is not None:
            lat, lon, alt = local_enu_to_geodetic(v.state[0], v.state[1], 0.0, v.origin)
        vel = math.hypot(v.state[3], v.state[4]) if v.state else 0.0
        cog = enu_yaw_to_ned_heading(math.atan2(v.state[4], v.state[3])) if v.state else 0
        return M.MAVLink_gps_raw_int_message(
            self.clock.time_usec(), fix, round(lat * 1e7), round(lon * 1e7),
            round(alt * 1000), 100, 100, round(vel * 100), round(math.degrees(cog) * 100) % 36000,
            12)

    def global_position(self):
        v = self.v
        if v.state is None or v.origin is None:
            return None
        x, y, psi, vx, vy, _ = v.state
        lat, lon, alt = local_enu_to_geodetic(x, y, 0.0, v.origin)
        hdg = round(math.degrees(enu_yaw_to_ned_heading(psi)) * 100) % 36000
        return M.MAVLink_global_position_int_message(
            self._time_boot_ms(), round(lat * 1e7), round(lon * 1e7), round(alt * 1000), 0,
            round(vy * 100), round(vx * 100), 0, hdg)

    def local_position(self):
        if self.v.state is None:
            return None
        x, y, _, vx, vy, _ = self.v.state
        return M.MAVLink_local_position_ned_message(self._time_boot_ms(), y, x, 0.0, vy, vx, 0.0)

    def attitude(self):
        f = self.v.frame
        if f is None:
            return None
        w, x, y, z = f.q_ned_frd
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        p, q, r = f.rates_frd_radps
        return M.MAVLink_attitude_message(self._time_boot_ms(), roll, pitch, yaw, p, q, r)

    def servo_output(self):
        v = self.v
        pwm = [round(p) for p in v.last_pwm] + [0] * 12
        return M.MAVLink_servo_output_raw_message(self.clock.time_usec() & 0xFFFFFFFF, 0, *pwm)

    def nav_output(self):
        """NAV_CONTROLLER_OUTPUT: nav_bearing = psi_d, target_bearing and wp_dist to the
        point the mode makes for, xtrack_error = distance from the reference point."""
        v = self.v
        out, tgt = v.last_output, v.nav_target_m()
        if out is None or tgt is None or v.state is None:
            return None
        x, y = v.state[0], v.state[1]
        bearing = math.degrees(enu_yaw_to_ned_heading(math.atan2(tgt[1] - y, tgt[0] - x)))
        nav = math.degrees(enu_yaw_to_ned_heading(out.ref.psi_rad))
        return M.MAVLink_nav_controller_output_message(
            0.0, 0.0, round(nav) % 360, round(bearing) % 360,
            min(round(math.hypot(tgt[0] - x, tgt[1] - y)), 65535), 0.0, 0.0,
            math.hypot(out.ref.x_m - x, out.ref.y_m - y))

    def battery(self):
        """BATTERY_STATUS as ArduPilot's sender fills it: the pack voltage in the first
        cell field, current, consumed charge and energy, remaining percentage."""
        bat = self.v.battery.state()
        if bat is None:
            return None
        cells, left_mv = [], round(bat.voltage_v * 1000)
        for _ in range(10):
            cells.append(min(left_mv, _CELL_MAX_MV) if left_mv > 0 else _UINT16_MAX)
            left_mv -= _CELL_MAX_MV
        return M.MAVLink_battery_status_message(
            0, M.MAV_BATTERY_FUNCTION_UNKNOWN, M.MAV_BATTERY_TYPE_UNKNOWN,
            _clamp_i16(bat.temperature_degc * 100), cells, _clamp_i16(bat.current_a * 100),
            round(bat.consumed_mah), round(bat.consumed_wh * 36.0),
            -1 if bat.remaining_pct is None else bat.remaining_pct, 0,
            M.MAV_BATTERY_CHARGE_STATE_OK, [0, 0, 0, 0], 0, 0)

    def fence_status(self):
        """FENCE_STATUS while the fence is enabled and present (ArduPilot's sender):
        breached or not, breach count, boundary breach, time of the last breach."""
        v = self.v
        cfg = v.fence_config() if v.fence_is_enabled() else None
        if cfg is None or not cfg.present:
            return None
        breached = v.fence.breaches & cfg.present
        return M.MAVLink_fence_status_message(
            1 if breached else 0, min(v.fence.breach_count, _UINT16_MAX),
            M.FENCE_BREACH_BOUNDARY if breached else M.FENCE_BREACH_NONE,
            round(v.fence.breach_time_s * 1000) & 0xFFFFFFFF, M.FENCE_MITIGATE_NONE)

    # ------------------------------------------------------------------ ground-station surface
    def raw_imu(self):
        """RAW_IMU in ArduPilot's units: milli-g, milli-rad/s, milli-gauss (FRD)."""
        f = self.v.frame
        if f is None:
            return None
        acc = [_clamp_i16(a / _G_MPS2 * 1000.0) for a in f.accel_frd_mps2]
        gyro = [_clamp_i16(w * 1000.0) for w in f.gyro_frd_radps]
        mag = [_clamp_i16(b * 1000.0) for b in f.mag_frd_gauss]
        return M.MAVLink_raw_imu_message(self.clock.time_usec(), *acc, *gyro, *mag, 0, 0)

    def system_time(self):
        return M.MAVLink_system_time_message(self.clock.unix_usec(), self._time_boot_ms())

    def timesync_reply(self, ts1: int):
        """TIMESYNC answering a request (tc1 = 0): our clock in ns, their ts1 back."""
        return M.MAVLink_timesync_message(self.clock.time_ns(), ts1)

    def vfr_hud(self):
        """VFR_HUD: no airspeed sensor, so airspeed is the ground speed (as ArduPilot);
        throttle is the thrusters' mean output in percent of full scale."""
        v = self.v
        if v.state is None or v.origin is None:
            return None
        x, y, psi, vx, vy, _ = v.state
        _, _, alt = local_enu_to_geodetic(x, y, 0.0, v.origin)
        speed = math.hypot(vx, vy)
        heading = round(math.degrees(enu_yaw_to_ned_heading(psi))) % 360
        throttle = round(100.0 * float(np.mean(np.abs(v.last_pwm - NEUTRAL_PWM_US)))
                         / PWM_HALF_RANGE_US)
        return M.MAVLink_vfr_hud_message(speed, speed, heading, min(throttle, 100), alt, 0.0)

    def rc_channels(self):
        """RC_CHANNELS: no receiver; a live joystick (MANUAL_CONTROL) shows as ArduRover's
        overrides would, on its channels: 1 steering, 3 throttle, 4 lateral, 1500 +- 500
        us. Unused channels are UINT16_MAX."""
        chans = [_UINT16_MAX] * 18
        sticks = self.v.manual_sticks()
        count = 0
        if sticks is not None:
            count = 4
            chans[:4] = [round(1500 + 500 * c)
                         for c in (sticks.steer, 0.0, sticks.throttle, sticks.lateral)]
        return M.MAVLink_rc_channels_message(self._time_boot_ms(), count, *chans, 255)

    def ekf_status(self):
        e = self.v.estimator_status()
        return M.MAVLink_ekf_status_report_message(
            e.flags, e.velocity_variance, e.pos_horiz_variance, e.pos_vert_variance,
            e.compass_variance, e.terrain_alt_variance, e.airspeed_variance)

    def esc_telemetry(self):
        """ESC_TELEMETRY_1_TO_4 for thrusters 1..4: rpm, voltage, current, consumed charge
        and temperature as the ESCs reported them."""
        esc = self.v.esc
        if esc is None:
            return None
        return M.MAVLink_esc_telemetry_1_to_4_message(
            [min(max(round(t), 0), 255) for t in esc.temperature_degc],
            [_clamp_u16(esc.voltage_v * 100)] * 4, [_clamp_u16(i * 100) for i in esc.current_a],
            [_clamp_u16(q) for q in esc.consumed_mah], [_clamp_u16(w) for w in esc.rpm],
            [esc.count & 0xFFFF] * 4)

    def position_target(self):
        """POSITION_TARGET_GLOBAL_INT: where AUTO is heading (the current item), as
        ArduRover's desired location; nothing outside a running plan."""
        v, run = self.v, self.v.run
        if run is None or run.complete or v.mode != Mode.AUTO or v.origin is None:
            return None
        tgt = run.progress.target
        lat, lon, alt = local_enu_to_geodetic(tgt.x_m, tgt.y_m, 0.0, v.origin)
        return M.MAVLink_position_target_global_int_message(
            self._time_boot_ms(), M.MAV_FRAME_GLOBAL, _POSITION_ONLY, round(lat * 1e7),
            round(lon * 1e7), alt, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _clamp_i16(x: float) -> int:
    return min(max(round(x), -32767), 32767)


def _clamp_u16(x: float) -> int:
    return min(max(round(x), 0), 0xFFFF)
