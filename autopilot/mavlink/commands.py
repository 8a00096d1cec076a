"""COMMAND_LONG / COMMAND_INT dispatch: each command answered by exactly one COMMAND_ACK.

Commands are idempotent, as ArduPilot's are: arming an armed vehicle, entering the
current mode, MISSION_START on a running plan are accepted no-ops, so a client's
retry of a lost ACK does no harm. Unknown commands are UNSUPPORTED. A command with a
location carries it as COMMAND_INT x/y (1e-7 deg, in a global frame) or COMMAND_LONG
param5/param6 (deg), as ArduPilot takes both (docs/links.md#commands). A refusal's
reason is also said in a STATUSTEXT (the vehicle queues it).
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING

from links.gcs import FORCE_ARM_MAGIC

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.mavlink.guided import GLOBAL_FRAMES, reposition
from links.gcs import Cmd, Mode

if TYPE_CHECKING:
    from autopilot.mavlink.server import VehicleServer

M = mavlink
#: MAV_CMD_COMPONENT_ARM_DISARM param2 that skips the pre-arm checks (ArduPilot's).
#: PREFLIGHT_REBOOT_SHUTDOWN param1: reboot the autopilot (3: into its bootloader,
#: which for this software is the same restart).
REBOOT_AUTOPILOT = (1.0, 3.0)
#: DO_CHANGE_SPEED param1 (SPEED_TYPE): air and ground speed both mean speed here.
SPEED_TYPES = (0.0, 1.0)
#: MAV_CMD_DO_SET_ROI param1 (MAV_ROI) asking for a fixed location.
ROI_LOCATION = 3.0
#: Commands whose x/y (or param5/6) are a location.
LOCATION_COMMANDS = frozenset({Cmd.DO_REPOSITION, Cmd.DO_SET_HOME, Cmd.DO_SET_ROI_LOCATION,
                               Cmd.DO_SET_ROI})


def ack(command: int, result: int, msg) -> object:
    """COMMAND_ACK for `msg`'s command, addressed to its sender."""
    return M.MAVLink_command_ack_message(command, result, 0, 0, msg.get_srcSystem(),
                                         msg.get_srcComponent())


def location(msg) -> tuple[float, float] | None:
    """A command's location in degrees (None: not given, or COMMAND_INT in a frame
    that is not global)."""
    if msg.get_type() == "COMMAND_INT":
        if int(msg.frame) not in GLOBAL_FRAMES:
            return None
        return msg.x * 1e-7, msg.y * 1e-7
    lat, lon = float(msg.param5), float(msg.param6)
    return (lat, lon) if math.isfinite(lat) and math.isfinite(lon) else None


class CommandHandler:
    """Maps MAV_CMD numbers to the vehicle's and the services' operations."""

    def __init__(self, server: VehicleServer) -> None:
        self.s = server

    def handle(self, msg) -> list:
        """One COMMAND_LONG / COMMAND_INT -> [COMMAND_ACK, *what the command returns]."""
        cmd = int(msg.command)
        p = [float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4)]
        loc = location(msg) if cmd in LOCATION_COMMANDS else None
        result, extra = self.execute(cmd, p, loc)
        return [ack(cmd, result, msg), *extra]

    def execute(self, cmd: int, p: list[float], loc: tuple[float, float] | None = None
                ) -> tuple[int, list]:
        v, s = self.s.vehicle, self.s
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] not in (0.0, 1.0):
                return M.MAV_RESULT_DENIED, []
            if p[0] == 0.0:
                v.disarm()
                return M.MAV_RESULT_ACCEPTED, []
            why = v.arm(force=int(p[1]) == FORCE_ARM_MAGIC)
            return (M.MAV_RESULT_ACCEPTED if why is None else M.MAV_RESULT_FAILED), []
        if cmd == M.MAV_CMD_DO_SET_MODE:
            if not int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return M.MAV_RESULT_DENIED, []
            return _result(v.set_mode(int(p[1]))), []
        if cmd == M.MAV_CMD_MISSION_START:
            if p[0] != 0.0 or p[1] != 0.0:  # first/last item: ArduRover does not take them
                return M.MAV_RESULT_DENIED, []
            return _result(v.mission_start()), []
        if cmd in _VEHICLE_COMMANDS:
            return _VEHICLE_COMMANDS[cmd](v, p, loc), []
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            return s.request_message(int(p[0]))
        if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return M.MAV_RESULT_ACCEPTED, [s.telemetry.autopilot_version()]
        if cmd == M.MAV_CMD_GET_HOME_POSITION:
            return s.request_message(M.MAVLINK_MSG_ID_HOME_POSITION)
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            ok = s.link_streams.set_interval(int(p[0]), p[1])
            return (M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_DENIED), []
        if cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = int(p[0])
            return M.MAV_RESULT_ACCEPTED, [
                M.MAVLink_message_interval_message(msg_id, s.link_streams.interval_us(msg_id))]
        if cmd == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            return s.mission.do_set_mission_current(p[0], p[1])
        return M.MAV_RESULT_UNSUPPORTED, []


def _result(refusal: str | None, refused: int = M.MAV_RESULT_DENIED) -> int:
    return M.MAV_RESULT_ACCEPTED if refusal is None else refused


def _rtl(v, p, loc) -> int:
    return _result(v.set_mode(Mode.RTL), M.MAV_RESULT_FAILED)


def _change_speed(v, p, loc) -> int:
    """param1 speed type (climb/descent DENIED), param2 the speed [m/s]."""
    if p[0] not in SPEED_TYPES:
        return M.MAV_RESULT_DENIED
    return _result(v.change_speed(p[1]), M.MAV_RESULT_FAILED)


def _pause_continue(v, p, loc) -> int:
    if p[0] == 0.0:
        return _result(v.pause(), M.MAV_RESULT_FAILED)
    if p[0] == 1.0:
        return _result(v.resume(), M.MAV_RESULT_FAILED)
    return M.MAV_RESULT_DENIED


def _set_home(v, p, loc) -> int:
    """param1 = 1: the boat's position; 0: the location given."""
    if p[0] == 1.0:
        return _result(v.set_home_here(), M.MAV_RESULT_FAILED)
    if loc is None or not (abs(loc[0]) <= 90 and abs(loc[1]) <= 180) or loc == (0.0, 0.0):
        return M.MAV_RESULT_DENIED
    return _result(v.set_home_geodetic(*loc), M.MAV_RESULT_FAILED)


def _condition_yaw(v, p, loc) -> int:
    if not math.isfinite(p[0]) or p[3] not in (0.0, 1.0):
        return M.MAV_RESULT_DENIED
    return _result(v.condition_yaw(p[0], max(p[1], 0.0), p[2], p[3] == 1.0), M.MAV_RESULT_FAILED)


def _roi(v, p, loc) -> int:
    if loc is None or loc == (0.0, 0.0):
        return _result(v.set_roi(None, None), M.MAV_RESULT_FAILED)
    return _result(v.set_roi(*loc), M.MAV_RESULT_FAILED)


def _roi_mode(v, p, loc) -> int:
    """DO_SET_ROI: param1 MAV_ROI; a fixed location (3) or none (0) is supported."""
    if p[0] == 0.0:
        return _result(v.set_roi(None, None), M.MAV_RESULT_FAILED)
    if p[0] != ROI_LOCATION:
        return M.MAV_RESULT_UNSUPPORTED
    return _roi(v, p, loc)


def _roi_none(v, p, loc) -> int:
    return _result(v.set_roi(None, None), M.MAV_RESULT_FAILED)


def _fence(v, p, loc) -> int:
    return _result(v.fence_enable(int(p[0])) if p[0].is_integer() else "bad value",
                   M.MAV_RESULT_DENIED)


def _motor_test(v, p, loc) -> int:
    return _result(v.start_motor_test(p[0], p[1], p[2], p[3]), M.MAV_RESULT_FAILED)


def _reboot(v, p, loc) -> int:
    if p[0] == 0.0:
        return M.MAV_RESULT_ACCEPTED  # "do nothing for the autopilot"
    if p[0] not in REBOOT_AUTOPILOT:
        return M.MAV_RESULT_UNSUPPORTED  # shutdown: nothing to power off here
    return _result(v.reboot(), M.MAV_RESULT_FAILED)


def _reposition(v, p, loc) -> int:
    if loc is None:
        return M.MAV_RESULT_DENIED
    return reposition(v, loc[0], loc[1], p[0], int(p[1]) if math.isfinite(p[1]) else 0, p[3])


#: The vehicle's own commands (the rest above are services).
_VEHICLE_COMMANDS = {
    Cmd.NAV_RETURN_TO_LAUNCH: _rtl,
    Cmd.DO_CHANGE_SPEED: _change_speed,
    Cmd.DO_PAUSE_CONTINUE: _pause_continue,
    Cmd.DO_SET_HOME: _set_home,
    Cmd.CONDITION_YAW: _condition_yaw,
    Cmd.DO_SET_ROI_LOCATION: _roi,
    Cmd.DO_SET_ROI_NONE: _roi_none,
    Cmd.DO_SET_ROI: _roi_mode,
    Cmd.DO_FENCE_ENABLE: _fence,
    Cmd.DO_MOTOR_TEST: _motor_test,
    Cmd.PREFLIGHT_REBOOT_SHUTDOWN: _reboot,
    Cmd.DO_REPOSITION: _reposition,
}
